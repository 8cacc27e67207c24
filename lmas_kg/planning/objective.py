"""The planner's objectives and what each order's plan means for its due date.

`makespan`: the latest operation end. `weighted_tardiness`: Σ over orders of priority ×
max(0, completion − latest_finish_s), completion being the latest end of the order's
operations; ties are broken by the makespan (lexicographic). An order without
`latest_finish_s` contributes 0; one without `priority` weighs `DEFAULT_PRIORITY`.

The engines compare plans with `solution_key` (ticks) and `schedule_key` (seconds): the
makespan alone under `makespan` (so that path compares exactly as before), (weighted
tardiness, makespan) under `weighted_tardiness`. A live re-plan with a stability weight
adds `weight x changes` to the makespan figure: `changes` counts the operations of the
plan in force (`PlanningState.reference`) on another cell or starting more than
`CHANGE_SHIFT_S` away.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, TypeVar

from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.problem import PlanningProblem, ticks
from lmas_kg.planning.schedule import OrderOutcome, Schedule

if TYPE_CHECKING:
    from lmas_kg.planning.instance import Instance, Solution

MAKESPAN = "makespan"
WEIGHTED_TARDINESS = "weighted_tardiness"
OBJECTIVES = (MAKESPAN, WEIGHTED_TARDINESS)
DEFAULT_PRIORITY = 1
CHANGE_SHIFT_S = 60.0  # a start moved by more than this is a change (planners: "nervous")
N = TypeVar("N", int, float)


def weight(problem: PlanningProblem, order: str) -> int:
    """An order's tardiness weight: its priority (default 1), never below 0."""
    return max(0, problem.order_priority.get(order, DEFAULT_PRIORITY))


def due_s(problem: PlanningProblem, order: str) -> float | None:
    return problem.order_windows.get(order, (0.0, None))[1]


def weighted_tardiness_s(problem: PlanningProblem, completion: Mapping[str, float]) -> float:
    """Σ priority × tardiness (seconds) for the orders' completion times."""
    total = 0.0
    for order, done in completion.items():
        due = due_s(problem, order)
        if due is not None:
            total += weight(problem, order) * max(0.0, done - due)
    return total


def completion_by_order(ends: Iterable[tuple[str, N]]) -> dict[str, N]:
    """The latest end per order from (order, end) pairs (seconds, or ticks)."""
    out: dict[str, N] = {}
    for order, end in ends:
        out[order] = max(out.get(order, end), end)
    return out


def schedule_key(problem: PlanningProblem, schedule: Schedule) -> tuple[float, ...]:
    """What a realised plan is judged by (smaller is better)."""
    ms = schedule.makespan_s
    assert ms is not None, "a search result's schedule holds every operation"
    if problem.weighs_changes:
        ms += problem.state.stability_weight_s * changes(problem, schedule)
    if problem.objective == MAKESPAN:
        return (ms,)
    done = completion_by_order((o.order, o.end_s) for o in schedule.operations)
    return (round(weighted_tardiness_s(problem, done), 6), ms)


def changes(problem: PlanningProblem, schedule: Schedule) -> int:
    """How many operations of the plan in force `schedule` moves (see module doc)."""
    cell_of = {s.id: as_cell(s.cell) for s in schedule.stations}
    ops = {o.id: o for o in schedule.operations}
    return sum(
        1
        for op_id, (start, cell) in problem.state.reference.items()
        if op_id in ops
        and (
            cell_of.get(ops[op_id].station) != cell
            or abs(ops[op_id].start_s - start) > CHANGE_SHIFT_S
        )
    )


def solution_key(inst: Instance, sol: Solution) -> tuple[int, ...]:
    """What a plan in ticks is judged by (smaller is better)."""
    prob = inst.problem
    makespan = sol.makespan
    if prob.weighs_changes:
        makespan += ticks(prob.state.stability_weight_s) * solution_changes(inst, sol)
    if prob.objective == MAKESPAN:
        return (makespan,)
    total = 0
    for order, end in completion_ticks(inst, sol).items():
        due = due_s(prob, order)
        if due is not None:
            total += weight(prob, order) * max(0, end - ticks(due, up=False))
    return (total, makespan)


def solution_changes(inst: Instance, sol: Solution) -> int:
    """`changes` for a plan in ticks."""
    shift = ticks(CHANGE_SHIFT_S, up=False)
    moved = 0
    for op_id, (start, cell) in inst.problem.state.reference.items():
        i = sol.op_station.get(op_id)
        if i is None:
            continue
        far = abs(sol.op_start[op_id] - ticks(start, up=False)) > shift
        moved += int(far or sol.stations[i].cell != cell)
    return moved


def completion_ticks(inst: Instance, sol: Solution) -> dict[str, int]:
    """Each order's completion in ticks under a plan in ticks (orders it places)."""
    return completion_by_order(
        (op.order, sol.op_start[op.id] + sol.op_p(inst, op.id))
        for op in inst.problem.operations
        if op.id in sol.op_start
    )


def improves(a: tuple[float, ...], b: tuple[float, ...], eps: float = 1e-9) -> bool:
    """Is key `a` strictly better than `b` (lexicographic, `eps` tolerance per figure)?"""
    for x, y in zip(a, b, strict=True):
        if x < y - eps:
            return True
        if x > y + eps:
            return False
    return False


def order_outcomes(problem: PlanningProblem, schedule: Schedule) -> list[OrderOutcome]:
    """Every order's planned completion, due date, lateness, tardiness and priority."""
    done = completion_by_order((o.order, o.end_s) for o in schedule.operations)
    out: list[OrderOutcome] = []
    for order in problem.order_windows:
        if order not in done:
            continue
        due = due_s(problem, order)
        late = None if due is None else round(done[order] - due, 3)
        out.append(
            OrderOutcome(
                order=order,
                planned_completion_s=round(done[order], 3),
                latest_finish_s=due,
                lateness_s=late,
                tardiness_s=0.0 if late is None else max(0.0, late),
                priority=problem.order_priority.get(order, DEFAULT_PRIORITY),
            )
        )
    return out


def tardiness_lower_bound_s(
    problem: PlanningProblem, earliest_completion: Mapping[str, float]
) -> float:
    """A valid bound on the weighted tardiness: each order finishes no earlier than its
    assemblies' earliest completions (`earliest_completion`, by assembly)."""
    by_order = completion_by_order(
        (a.order, earliest_completion[a.id])
        for a in problem.assemblies
        if a.id in earliest_completion
    )
    return weighted_tardiness_s(problem, by_order)


def urgency_by_assembly(problem: PlanningProblem) -> dict[str, int]:
    """The list schedulers' priority rule under `weighted_tardiness` (weighted earliest
    due date): assemblies ranked by due date / weight, the most urgent highest; those
    without a due date or with weight 0 lowest (0)."""
    ranked = sorted(
        (
            (due / weight(problem, a.order), a.id)
            for a in problem.assemblies
            if (due := due_s(problem, a.order)) is not None and weight(problem, a.order) > 0
        ),
    )
    n = len(ranked)
    out = {a.id: 0 for a in problem.assemblies}
    out.update({aid: n - i for i, (_, aid) in enumerate(ranked)})
    return out
