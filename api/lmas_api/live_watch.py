"""One watcher of the live version per app, for every push stream at once.

A stream that looked for a change itself every few milliseconds would cost the server a
wake-up per stream each time: fifty open pages, two thousand a second. The watcher looks
once per `POLL_S` (while any stream waits) and wakes the waiting streams when the version
moves, or when the server is stopping.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable

from fastapi import FastAPI

POLL_S = 0.025  # how often the watcher reads the live version
_MAKING = threading.Lock()


class LiveWatch:
    """Wakes its waiters when `version()` changes or `closing` is set."""

    def __init__(self, version: Callable[[], str], closing: threading.Event) -> None:
        self._version = version
        self._closing = closing
        self._moved = asyncio.Event()  # set at the next change, then replaced
        self._waiters = 0
        self._task: asyncio.Task[None] | None = None

    def next_change(self) -> asyncio.Event:
        """The event set at the next change from now: take it, then check the state, then
        wait for it (`wait`): a change after the check cannot be missed."""
        return self._moved

    async def wait(self, change: asyncio.Event, timeout_s: float) -> None:
        """Until `change` is set or `timeout_s` seconds have gone."""
        self._waiters += 1
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._watch())
        try:
            await asyncio.wait_for(change.wait(), timeout_s)
        except TimeoutError:
            pass
        finally:
            self._waiters -= 1

    async def _watch(self) -> None:
        seen = self._version()
        while self._waiters:
            await asyncio.sleep(POLL_S)
            now = self._version()
            if now != seen or self._closing.is_set():
                seen = now
                moved, self._moved = self._moved, asyncio.Event()
                moved.set()
        self._task = None


def live_watch(app: FastAPI, version: Callable[[], str], closing: threading.Event) -> LiveWatch:
    """The app's watcher (made on first use)."""
    with _MAKING:
        watch: LiveWatch | None = getattr(app.state, "live_watch", None)
        if watch is None:
            watch = app.state.live_watch = LiveWatch(version, closing)
        return watch
