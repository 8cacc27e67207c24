"""An exact MILP of the planning problem (Pyomo + HiGHS), for SMALL cases.

It is the same problem as the CP-SAT search solves, written as a big-M disjunctive
model; HiGHS can prove optimality on cases of roughly ten operations, three station
types, a handful of cells and units. It is warm-started (a MIP start through Pyomo's
`appsi_highs` interface) from a given schedule, whose makespan also caps the horizon, and
it starts from the lower bound of `bounds.lower_bound`.

The model is `milp_model.MilpModel` (the groups of docs/planning.md, "The exact MILP").
The solution's decisions (assignment, cells, units, all orders) are re-timed to their
earliest times exactly, so the returned schedule passes `check_schedule` without
depending on solver tolerances.
"""

from __future__ import annotations

import math
import time

from pyomo.contrib.appsi.base import TerminationCondition
from pyomo.contrib.appsi.solvers import Highs

from lmas_kg.planning.bounds import lower_bound
from lmas_kg.planning.milp_model import MilpModel
from lmas_kg.planning.milp_retime import solver_info
from lmas_kg.planning.problem import PlanningProblem
from lmas_kg.planning.schedule import Schedule


class MilpTooLarge(ValueError):
    """The problem is beyond what the exact MILP is meant for."""


def solve_milp(
    problem: PlanningProblem,
    *,
    time_limit_s: float = 60.0,
    warm_start: Schedule | None = None,
    max_operations: int = 16,
) -> Schedule:
    """Solve the problem exactly on a small case.

    Status `optimal` when HiGHS proves it, `feasible` when the time ran out with a
    schedule (the warm start's, if nothing better was found), `timeout` without one,
    `infeasible` when proven so. `lower_bound_s` is the better of `bounds.lower_bound`
    and HiGHS's dual bound.
    """
    if not problem.state.is_empty:
        raise MilpTooLarge("the exact MILP plans from scratch only (no frozen state)")
    if len(problem.operations) > max_operations:
        raise MilpTooLarge(
            f"{len(problem.operations)} operations: the exact MILP is for small cases "
            f"(at most {max_operations}); use the CP-SAT planner"
        )
    started = time.monotonic()
    bound = lower_bound(problem).value
    model = MilpModel(problem, horizon=_horizon(problem, warm_start), floor=bound)
    started_from = warm_start is not None and model.set_start(warm_start)
    solver = Highs()
    solver.config.time_limit = max(1.0, time_limit_s - (time.monotonic() - started))
    solver.config.mip_gap = 0.0
    solver.config.load_solution = False
    solver.config.warmstart = started_from
    solver.highs_options = {"threads": 1, "output_flag": False, "mip_abs_gap": 1e-4}
    res = solver.solve(model.m)
    elapsed = time.monotonic() - started
    best_bound = res.best_objective_bound
    if best_bound is not None and math.isfinite(best_bound):
        bound = max(bound, best_bound)
    if res.best_feasible_objective is None:
        if warm_start is not None:
            return _answer(warm_start, "feasible", bound, elapsed)
        status = "infeasible" if res.termination_condition in _INFEASIBLE else "timeout"
        return Schedule(
            case=problem.name, status=status, makespan_s=None, lower_bound_s=bound,
            gap=None, solve_time_s=elapsed, solver=solver_info(),
        )  # fmt: skip
    res.solution_loader.load_vars()
    schedule = model.extract()
    makespan = _makespan_s(schedule)
    optimal = res.termination_condition == TerminationCondition.optimal
    if warm_start is not None and (warm_start.makespan_s or math.inf) < makespan:
        schedule, makespan = warm_start, _makespan_s(warm_start)
    if optimal:
        bound = max(bound, min(makespan, res.best_feasible_objective))
    return _answer(schedule, "optimal" if optimal else "feasible", bound, elapsed)


def _makespan_s(schedule: Schedule) -> float:
    assert schedule.makespan_s is not None, "a schedule with operations has a makespan"
    return schedule.makespan_s


_INFEASIBLE = (
    TerminationCondition.infeasible,
    TerminationCondition.infeasibleOrUnbounded,
)


def _answer(schedule: Schedule, status: str, bound: float, elapsed: float) -> Schedule:
    ms = schedule.makespan_s or 0.0
    bound = min(bound, ms) if status == "optimal" else bound
    return Schedule(
        case=schedule.case,
        status=status,
        makespan_s=ms,
        lower_bound_s=bound,
        gap=max(0.0, (ms - bound) / ms) if ms > 0 else 0.0,
        solve_time_s=round(elapsed, 3),
        solver=solver_info(),
        objective="makespan",
        stations=schedule.stations,
        operations=schedule.operations,
        transports=schedule.transports,
        equipment_moves=schedule.equipment_moves,
    )


def _horizon(problem: PlanningProblem, warm_start: Schedule | None) -> float:
    """An upper bound on the optimal makespan: the warm start's, or a serial schedule's."""
    if warm_start is not None and warm_start.makespan_s:
        return float(warm_start.makespan_s) + 1e-3
    cells = [*problem.allowed_cells, problem.resource_area]
    cells += [u.cell for u in (*problem.units, *problem.transporters)]
    diameter = max(problem.distance_m(a, b) for a in cells for b in cells)
    slow_unit = min((u.speed_m_s for u in problem.units), default=1.0)
    slow_t = min((t.speed_m_s for t in problem.transporters), default=1.0)
    setup = max((k.setup_s for k in problem.station_kinds), default=0.0)
    per_op = setup + diameter / slow_unit + 2 * diameter / slow_t
    release = max((o.release_s for o in problem.operations), default=0.0)
    work = sum(max((p for _, p in problem.options(o)), default=0.0) for o in problem.operations)
    return (
        release
        + work
        + per_op * len(problem.operations)
        + max((u.release_s for u in problem.units), default=0.0)
    )
