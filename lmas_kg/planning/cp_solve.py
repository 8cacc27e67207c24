"""Running CP-SAT: parameters, progress reports, and a watchdog that stops a stalled search."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from ortools.sat.python import cp_model

from lmas_kg.planning.problem import seconds
from lmas_kg.planning.progress import ProgressTracker


class _Callback(cp_model.CpSolverSolutionCallback):
    """Reports each solution to the tracker and remembers when the objective last improved."""

    def __init__(
        self, tracker: ProgressTracker | None, reported: cp_model.IntVar | None = None
    ) -> None:
        super().__init__()
        self.tracker = tracker
        self.reported = reported  # reported instead of the objective (None: the objective)
        self.times: list[tuple[float, int]] = []
        self.last_improvement: float | None = None

    def on_solution_callback(self) -> None:
        obj = int(self.objective_value)
        if not self.times or obj < self.times[-1][1]:
            self.last_improvement = time.monotonic()
        self.times.append((self.wall_time, obj))
        if self.tracker is not None:
            shown = obj if self.reported is None else int(self.value(self.reported))
            self.tracker.solution(seconds(shown))


@dataclass
class CpRun:
    """A finished solve: the solver (to read values from), its status and wall time."""

    solver: cp_model.CpSolver
    status: str  # OPTIMAL | FEASIBLE | INFEASIBLE | UNKNOWN | MODEL_INVALID
    wall_s: float

    @property
    def has_solution(self) -> bool:
        return self.status in ("OPTIMAL", "FEASIBLE")


def run_cp_sat(
    model: cp_model.CpModel,
    time_limit_s: float,
    threads: int,
    tracker: ProgressTracker | None = None,
    *,
    log: bool = False,
    seed: int = 0,
    stall_s: float | None = None,
    reported: cp_model.IntVar | None = None,
) -> CpRun:
    """Solve `model`; with `stall_s`, stop when no better solution came for that long
    (twice that before the first one). Progress shows `reported`'s value (a makespan in
    ticks) when given, else the objective's."""
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.1, time_limit_s)
    solver.parameters.num_workers = threads
    solver.parameters.random_seed = seed
    solver.parameters.log_search_progress = log
    cb = _Callback(tracker, reported)
    t0 = time.monotonic()
    done = threading.Event()
    watch = None
    if stall_s is not None:
        limit_s = stall_s

        def watchdog() -> None:
            while not done.wait(0.25):
                last = cb.last_improvement
                idle = time.monotonic() - (last or t0)
                if idle > (limit_s if last is not None else 2 * limit_s):
                    solver.stop_search()
                    return

        watch = threading.Thread(target=watchdog, daemon=True)
        watch.start()
    status = solver.solve(model, cb)
    if watch is not None:
        done.set()
        watch.join()
    return CpRun(solver, solver.status_name(status), time.monotonic() - t0)
