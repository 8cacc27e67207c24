"""A discrete-event clock: a heap of timed callbacks and a simulated `now`.

Two modes: as fast as possible (`speed=None`), or paced at `speed` simulated seconds per
wall second. `pause()` (from a callback or another thread) stops `run()` after the current
event; `run()` again resumes. `reset()` empties it; `advance_to(t)` runs every event up to
`t` as fast as possible and leaves the clock at `t` (set time, R41).
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Callable
from typing import Any


class Timer:
    __slots__ = ("args", "at", "cancelled", "fn")

    def __init__(self, at: float, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self.at = at
        self.fn = fn
        self.args = args
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class Clock:
    def __init__(self, speed: float | None = None) -> None:
        self.speed = speed
        self.now = 0.0
        self._heap: list[tuple[float, int, Timer]] = []
        self._seq = itertools.count()
        self._pause = threading.Event()

    # -- scheduling ------------------------------------------------------------

    def at(self, t: float, fn: Callable[..., Any], *args: Any) -> Timer:
        """Call `fn(*args)` when the clock reaches `t` (now, if `t` is in the past)."""
        timer = Timer(max(t, self.now), fn, args)
        heapq.heappush(self._heap, (timer.at, next(self._seq), timer))
        return timer

    def after(self, delay: float, fn: Callable[..., Any], *args: Any) -> Timer:
        return self.at(self.now + max(0.0, delay), fn, *args)

    def cancel_where(self, matches: Callable[[Timer], bool]) -> int:
        """Cancel every pending call for which `matches(timer)` holds; return how many."""
        n = 0
        for _, _, timer in self._heap:
            if not timer.cancelled and matches(timer):
                timer.cancel()
                n += 1
        return n

    def next_time(self) -> float | None:
        while self._heap and self._heap[0][2].cancelled:
            heapq.heappop(self._heap)
        return self._heap[0][0] if self._heap else None

    # -- running ---------------------------------------------------------------

    def step(self) -> bool:
        """Run the next event; False when there is none."""
        if self.next_time() is None:
            return False
        at, _, timer = heapq.heappop(self._heap)
        self.now = at
        timer.fn(*timer.args)
        return True

    def run(self, until: float | None = None) -> None:
        """Run events (up to `until`) until none is left or `pause()` is called."""
        self._pause.clear()
        wall0, sim0 = time.perf_counter(), self.now
        while not self._pause.is_set():
            nxt = self.next_time()
            if nxt is None or (until is not None and nxt > until):
                if until is not None and not self._pause.is_set():
                    self._wait_until(until, wall0, sim0)
                    self.now = max(self.now, until)
                return
            self._wait_until(nxt, wall0, sim0)
            if self._pause.is_set():
                return
            self.step()

    def _wait_until(self, t: float, wall0: float, sim0: float) -> None:
        if self.speed is None or self.speed <= 0:
            return
        delay = wall0 + (t - sim0) / self.speed - time.perf_counter()
        if delay > 0:
            self._pause.wait(delay)

    def pause(self) -> None:
        self._pause.set()

    def advance_to(self, t: float) -> None:
        """Run everything up to `t` as fast as possible, then stand at `t`."""
        speed, self.speed = self.speed, None
        try:
            self.run(until=t)
        finally:
            self.speed = speed

    def reset(self) -> None:
        self._heap.clear()
        self.now = 0.0
        self._pause.clear()
