"""The scheduler holon's entry point: a case (and optionally a state) in, a Schedule out.

`plan` builds the planning problem, says in domain terms why it cannot be planned when
that is known up front, computes the lower bounds, runs the CP-SAT search
(`lmas_kg.planning.cpsat`) and answers with the schedule JSON of planning.md.

Objective (`objective`, default the case's `optimization.objective`): `makespan` or
`weighted_tardiness` (planning/objective.py). `lower_bound_s` and `gap` always concern the
makespan; `objective_value` and `objective_bound` the objective (under `makespan` the
makespan and `lower_bound_s`).

Status:
- `optimal`: the makespan equals the proven lower bound (under `weighted_tardiness`: the
  weighted tardiness equals its bound too);
- `feasible`: a valid schedule, not proven optimal (the gap says how far it may be);
- `timeout`: the time limit passed before any schedule was found;
- `infeasible`: no schedule can exist; `reasons` (an extra field) says why.
"""

from __future__ import annotations

import logging
import time

from lmas_kg.knowledge.case import Case
from lmas_kg.planning import bounds, cpsat
from lmas_kg.planning import objective as goal
from lmas_kg.planning.problem import PlanningProblem, PlanningState, seconds
from lmas_kg.planning.progress import ProgressCallback, ProgressTracker
from lmas_kg.planning.schedule import Schedule

log = logging.getLogger(__name__)

SOLVER_NAME = "ortools-cpsat"


def lower_bound_s(
    problem: PlanningProblem, time_limit_s: float = 10.0, incumbent_s: float | None = None
) -> tuple[float, dict[str, float]]:
    """The best proven lower bound (seconds) and each source's value.

    Sources: the chain/work bound of `cpsat.chain_bound_s`, and every part of
    `bounds.lower_bound` (Pyomo + HiGHS: chain, work, equipment-limited, scarce
    equipment, the assignment LP, station sharing up to the incumbent's makespan).
    """
    found: dict[str, float] = {"cpsat-chain": cpsat.chain_bound_s(problem)}
    try:
        report = bounds.lower_bound(problem, time_limit_s=time_limit_s, ceiling_s=incumbent_s)
        found.update({k: float(v) for k, v in report.parts.items()})
    except Exception as exc:  # a bound is an extra; never let it sink a plan
        log.warning("bounds.lower_bound failed: %s", exc)
    return max(found.values()), found


def plan(
    case: Case,
    *,
    time_limit_s: float,
    threads: int = 2,
    state: PlanningState | None = None,
    progress: ProgressCallback | None = None,
    seed: int = 0,
    objective: str | None = None,
    bounds: bool = True,
) -> Schedule:
    """Plan `case` (from `state`, default from scratch) within `time_limit_s` seconds, for
    `objective` (default: the case's `optimization.objective`). Without `bounds` no lower
    bound is computed (a live re-plan's time is the factory's: `lower_bound_s`, `gap` and
    `objective_bound` are then null, and the status at best `feasible`)."""
    t0 = time.monotonic()
    tracker = ProgressTracker(progress)
    solver = {"name": SOLVER_NAME, "version": cpsat.solver_version()}
    problem = PlanningProblem.from_case(case, state, objective=objective)
    if problem.objective not in goal.OBJECTIVES:
        raise ValueError(f"unknown objective {problem.objective!r}: one of {goal.OBJECTIVES}")
    reasons = problem.infeasibility_reasons()
    if reasons:
        return Schedule(
            case=case.name,
            status="infeasible",
            objective=problem.objective,
            makespan_s=None,
            lower_bound_s=None,
            gap=None,
            solve_time_s=round(time.monotonic() - t0, 3),
            solver=solver,
            extra={"reasons": reasons},
        )
    found: dict[str, tuple[float, dict[str, float]]] = {}  # "bounds": (value, sources)

    def bounds_now() -> None:
        if not bounds:
            found["bounds"] = (0.0, {})
            return
        lb_, sources_ = lower_bound_s(
            problem,
            time_limit_s=max(1.0, min(15.0, 0.2 * time_limit_s)),
            incumbent_s=tracker.incumbent_s,
        )
        found["bounds"] = (lb_, sources_)
        tracker.bound(lb_, "bounds", by=max(sources_, key=sources_.__getitem__))

    budget = max(0.5, time_limit_s - (time.monotonic() - t0))
    result = cpsat.search(
        problem,
        time_limit_s=budget,
        threads=threads,
        tracker=tracker,
        seed=seed,
        after_first=bounds_now,
    )
    if "bounds" not in found:
        bounds_now()
    lb, sources = float(found["bounds"][0]), dict(found["bounds"][1])
    if result.bound_ticks:
        # the exact model's own bound (small cases, whole-tick durations): a true bound
        sources["exact-cpsat"] = seconds(result.bound_ticks)
        lb = max(lb, sources["exact-cpsat"])
    elapsed = round(time.monotonic() - t0, 3)
    if result.schedule is None:
        status = "infeasible" if result.status == "infeasible" else "timeout"
        return Schedule(
            case=case.name,
            status=status,
            objective=problem.objective,
            makespan_s=None,
            lower_bound_s=round(lb, 3),
            gap=None,
            solve_time_s=elapsed,
            solver=solver,
            extra={"reasons": result.log or ["no schedule found within the time limit"]},
        )
    sched = result.schedule
    makespan = sched.makespan_s
    assert makespan is not None, "a search result's schedule holds every operation"
    lb = min(lb, makespan)  # a bound above a valid schedule would be a bug in a bound
    gap = 0.0 if makespan <= 0 else max(0.0, (makespan - lb) / makespan)
    proven = _report_objective(problem, sched, lb)
    sched.status = "optimal" if gap <= 1e-9 and proven else "feasible"
    sched.lower_bound_s = round(lb, 3)
    sched.gap = round(gap, 6)
    if not sources:  # planned without bounds: nothing is known below the plan
        sched.lower_bound_s = sched.gap = None
        if problem.objective == goal.MAKESPAN:
            sched.objective_bound = None
    sched.solve_time_s = elapsed
    sched.solver = solver
    sched.extra = {
        "search": {
            "first_solution_s": _r(result.first_solution_s),
            "best_solution_s": _r(result.best_solution_s),
            "bounds": {k: round(v, 3) for k, v in sources.items()},
            "notes": result.log,
        }
    }
    tracker.bound(lb, "done", by=max(sources, key=sources.__getitem__) if sources else None)
    return sched


def _report_objective(problem: PlanningProblem, sched: Schedule, makespan_lb_s: float) -> bool:
    """Set the objective, its value and proven bound, and every order's outcome; say
    whether the objective's part of optimality is proven (under `makespan` the gap says
    it all).

    Under `weighted_tardiness` the bound is `objective.tardiness_lower_bound_s` over the
    chain bounds of the assemblies (`cpsat.earliest_completions_s`)."""
    sched.objective = problem.objective
    sched.orders = goal.order_outcomes(problem, sched)
    if problem.objective == goal.MAKESPAN:
        sched.objective_value = sched.makespan_s
        sched.objective_bound = round(makespan_lb_s, 3)
        return not problem.weighs_changes  # a calmer plan may be longer on purpose
    value = goal.schedule_key(problem, sched)[0]
    bound = min(value, goal.tardiness_lower_bound_s(problem, cpsat.earliest_completions_s(problem)))
    sched.objective_value = round(value, 3)
    sched.objective_bound = round(bound, 3)
    return value <= bound + 1e-6


def _r(x: float | None) -> float | None:
    return None if x is None else round(x, 3)
