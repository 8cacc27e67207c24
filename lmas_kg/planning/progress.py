"""Progress of a planning run (R33): elapsed time, incumbent makespan, bound, gap.

An engine calls a `ProgressCallback` whenever it finds a better schedule or proves a
better bound; the CLI prints a live line from it, the API shows it in its job view.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Progress:
    elapsed_s: float
    incumbent_s: float | None  # best makespan found so far (seconds)
    bound_s: float | None  # best proven lower bound (seconds)
    phase: str = "search"  # greedy | restarts | search | exact-travel | done
    solutions: int = 0
    incumbent_by: str | None = None  # the engine that found the incumbent (its phase)
    bound_by: str | None = None  # the bound that holds (e.g. assignment-lp, exact-cpsat)

    @property
    def gap(self) -> float | None:
        if self.incumbent_s is None or self.bound_s is None or self.incumbent_s <= 0:
            return None
        return max(0.0, (self.incumbent_s - self.bound_s) / self.incumbent_s)


ProgressCallback = Callable[[Progress], None]


@dataclass
class ProgressTracker:
    """Keeps the best incumbent/bound seen, timestamps them, forwards to a callback."""

    callback: ProgressCallback | None = None
    started: float = field(default_factory=time.monotonic)
    incumbent_s: float | None = None
    bound_s: float | None = None
    solutions: int = 0
    first_solution_s: float | None = None
    best_solution_s: float | None = None
    phase: str = "search"
    incumbent_by: str | None = None
    bound_by: str | None = None

    def elapsed(self) -> float:
        return time.monotonic() - self.started

    def solution(self, makespan_s: float, phase: str | None = None) -> None:
        if phase:
            self.phase = phase
        self.solutions += 1
        now = self.elapsed()
        if self.first_solution_s is None:
            self.first_solution_s = now
        if self.incumbent_s is None or makespan_s < self.incumbent_s - 1e-9:
            self.incumbent_s = makespan_s
            self.best_solution_s = now
            self.incumbent_by = self.phase
        self._emit()

    def bound(self, bound_s: float, phase: str | None = None, by: str | None = None) -> None:
        """A proven lower bound; `by` names it (default: the phase)."""
        if phase:
            self.phase = phase
        if self.bound_s is None or bound_s > self.bound_s + 1e-9:
            self.bound_s = bound_s
            self.bound_by = by or self.phase
            self._emit()

    def set_phase(self, phase: str) -> None:
        self.phase = phase
        self._emit()

    def snapshot(self) -> Progress:
        return Progress(
            self.elapsed(),
            self.incumbent_s,
            self.bound_s,
            self.phase,
            self.solutions,
            self.incumbent_by,
            self.bound_by,
        )

    def _emit(self) -> None:
        if self.callback is not None:
            self.callback(self.snapshot())
