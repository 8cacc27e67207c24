"""A planning job's history (thesis R30-R32): what it planned, the model's size, what the
search reported, the solution and the progress curve, kept with the job's record.

The curve holds every progress report as (elapsed_s, incumbent_s, bound_s, gap, phase),
a report that changes none of incumbent, bound and phase left out, and ends with the
solution itself (so its last incumbent is the job's makespan). It is kept to at most
`MAX_POINTS` points, thinned evenly (the first and the last always stay).
"""

from __future__ import annotations

import re
import threading
from typing import Any

from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.progress import Progress
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.errors import NotFound
from lmas_kg.service.jobs import Job

MAX_POINTS = 300
_RESTARTS = re.compile(r"restarts: (\d+) runs|(\d+) more restarts")
_SLOTS = re.compile(r"(\d+) slots")

Point = dict[str, Any]


def thin(points: list[Point], max_points: int = MAX_POINTS) -> list[Point]:
    """At most `max_points` of `points`, evenly spaced, the first and the last kept."""
    if len(points) <= max_points:
        return list(points)
    last = len(points) - 1
    picks = sorted({round(i * last / (max_points - 1)) for i in range(max_points)})
    return [points[i] for i in picks]


class ProgressCurve:
    """The progress reports of one planning run, deduplicated and bounded; `add` may be
    called from the solver's threads while `points` is read."""

    def __init__(self, max_points: int = MAX_POINTS) -> None:
        self._max = max_points
        self._points: list[Point] = []
        self._lock = threading.Lock()

    def add(self, point: Point) -> bool:
        """Keep `point` unless it repeats the last one but for the time; whether it was kept."""
        with self._lock:
            if self._points and _same(self._points[-1], point):
                return False
            self._points.append(point)
            if len(self._points) > 2 * self._max:
                self._points = thin(self._points, self._max)
            return True

    def points(self) -> list[Point]:
        with self._lock:
            return thin(self._points, self._max)


def _same(a: Point, b: Point) -> bool:
    return all(a[k] == b[k] for k in ("incumbent_s", "bound_s", "phase"))


def curve_point(p: Progress) -> Point:
    gap = p.gap
    return {
        "elapsed_s": round(p.elapsed_s, 3),
        "incumbent_s": p.incumbent_s,
        "bound_s": p.bound_s,
        "gap": None if gap is None else round(gap, 6),
        "phase": p.phase,
    }


class PlanningRecord:
    """One planning run's history as it grows: input and model at the start, the curve
    while it runs, the search's figures and the solution at the end."""

    def __init__(self, case: Case, *, time_limit_s: float, threads: int) -> None:
        self._input = {
            "case": case.name,
            "orders": [o.id for o in case.orders.orders],
            "time_limit_s": time_limit_s,
            "threads": threads,
        }
        self._model = model_figures(case)
        self._solution: dict[str, Any] | None = None
        self._curve = ProgressCurve()

    def progress(self, p: Progress) -> bool:
        """Add a progress report; whether the curve changed."""
        return self._curve.add(curve_point(p))

    def finish(self, schedule: Schedule) -> None:
        self._solution = solution(schedule)
        self._model.update(search_figures(schedule))
        last = self._curve.points()[-1:]
        if schedule.makespan_s is not None:
            elapsed = max([schedule.solve_time_s, *(p["elapsed_s"] for p in last)])
            self._curve.add(
                {
                    "elapsed_s": round(elapsed, 3),
                    "incumbent_s": schedule.makespan_s,
                    "bound_s": schedule.lower_bound_s,
                    "gap": schedule.gap,
                    "phase": "done",
                }
            )

    def to_json(self) -> dict[str, Any]:
        return {
            "input": dict(self._input),
            "model": dict(self._model),
            "solution": None if self._solution is None else dict(self._solution),
            "curve": self._curve.points(),
        }


def model_figures(case: Case) -> dict[str, Any]:
    """The size of what is planned, from the case."""
    assemblies = case.assemblies()
    transporters = {e.id for e in case.equipment_types if e.is_transporter}
    return {
        "operations": sum(len(case.assembly_type(a.assembly_type).operations) for a in assemblies),
        "assemblies": len(assemblies),
        "station_kinds": len(case.station_types),
        "units": sum(1 for u in case.equipment if u.equipment_type not in transporters),
        "transporters": sum(1 for u in case.equipment if u.equipment_type in transporters),
    }


def search_figures(schedule: Schedule) -> dict[str, Any]:
    """What the search reported: its engine, the restarts and the CP model's slots as its
    notes give them (None when it did not say: the small cases' exact model makes no
    restarts), when it found its first and its best schedule, and each bound's value. The
    CP model's variables and constraints are not reported by the search (None)."""
    search = schedule.extra.get("search") or {}
    notes = [str(n) for n in search.get("notes") or []]
    restarts = [int(a or b) for n in notes for a, b in _RESTARTS.findall(n)]
    slots = [int(s) for n in notes for s in _SLOTS.findall(n)]
    return {
        "engine": " ".join(
            v for v in (schedule.solver.get("name"), schedule.solver.get("version")) if v
        ),
        "restarts": sum(restarts) if restarts else None,
        "slots": max(slots) if slots else None,
        "variables": None,
        "constraints": None,
        "first_solution_s": search.get("first_solution_s"),
        "best_solution_s": search.get("best_solution_s"),
        "bounds": search.get("bounds"),
        "notes": notes,
    }


def solution(schedule: Schedule) -> dict[str, Any]:
    """A plan's figures, as a job's `result` and its history's `solution` both give them (a
    job is in force when its figures are the plan graph's)."""
    return {
        "status": schedule.status,
        "makespan_s": schedule.makespan_s,
        "lower_bound_s": schedule.lower_bound_s,
        "gap": schedule.gap,
        "solve_time_s": schedule.solve_time_s,
    }


# -- reading it back --------------------------------------------------------------------


def history_view(job: Job) -> dict[str, Any]:
    """Job `job`'s history as GET /jobs/{id}/history answers it (input, model and solution
    are None and the curve empty until it is planned)."""
    history = job.history or {}
    return {
        "job": job.id,
        "status": job.status,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
        "input": history.get("input"),
        "model": history.get("model"),
        "solution": history.get("solution"),
        "curve": history.get("curve", []),
    }


def history_in_force(store: KnowledgeStore, jobs: list[Job]) -> dict[str, Any]:
    """The history of the job whose plan is in force."""
    from lmas_kg.planning.plan_graph import read_schedule

    job = job_in_force(jobs, read_schedule(store))
    if job is None:
        raise NotFound(
            "planning-history",
            "No planning job's plan is in force: nothing is planned yet, or the plan in "
            "force was loaded or re-planned after a failure.",
        )
    return history_view(job)


def job_in_force(jobs: list[Job], plan: Schedule | None) -> Job | None:
    """The newest done job whose solution is `plan`'s (status, makespan, lower bound, gap
    and solve time as the plan graph holds them): a loaded schedule or a re-plan of the
    switch mechanism has its own, so no job claims it."""
    if plan is None:
        return None
    wanted = solution(plan)
    matching = [
        j
        for j in jobs
        if j.status == "done" and all((j.result or {}).get(k) == v for k, v in wanted.items())
    ]
    return max(matching, key=lambda j: j.created_at, default=None)
