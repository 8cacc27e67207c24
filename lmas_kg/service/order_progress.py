"""How far each order is (thesis R24/R25): its operations done, its planned and projected
completion against its due date, from the plan in force and the execution so far.

The projection is deliberately simple (docs/service.md, "Orders"): with every operation
done it is the executed completion; before that it is the latest of

- the planned completion pushed by the largest start delay seen so far (an operation that
  started late delays what follows it by as much, at least),
- now plus the longest remaining planned processing of an unfinished operation (nothing
  ends before it could), and
- the latest executed end of a finished operation.

It does not propagate delays through the plan's precedences, so it can be optimistic when
delays cascade; it never lies about what has already happened.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Any

from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.query_files import bound, number, value
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.queries import render


@dataclass(frozen=True)
class OperationTimes:
    """One planned operation's planned and executed times (None: not yet)."""

    planned_start_s: float
    planned_end_s: float
    start_s: float | None
    end_s: float | None

    def remaining_s(self, now_s: float) -> float:
        """Planned processing still to come at `now_s` (0 once done)."""
        if self.end_s is not None:
            return 0.0
        duration = self.planned_end_s - self.planned_start_s
        if self.start_s is None:
            return duration
        return max(0.0, duration - (now_s - self.start_s))


def orders_progress(
    store: KnowledgeStore, simulation: Simulation, case: Case
) -> dict[str, dict[str, Any]]:
    """Every order's progress by order id, from one query over the plan in force and the
    execution graph, read while the simulation stands still. "Now" is the execution's event
    clock (a paced run's wall-clock estimate between events is not part of it), so equal
    execution states give equal answers."""
    with simulation.exclusive() as ex:
        rows = store.select(render("order_operations"))
        now_s = 0.0 if ex is None else ex.now
    by_order: dict[str, list[OperationTimes]] = defaultdict(list)
    for r in rows:
        start, end = value(r.get("start")), value(r.get("end"))
        by_order[bound(r, "order")].append(
            OperationTimes(
                number(r, "plannedStart"),
                number(r, "plannedEnd"),
                None if start is None else float(start),
                None if end is None else float(end),
            )
        )
    return {
        o.id: progress_of(by_order.get(o.id, []), now_s, o.latest_finish_s)
        for o in case.orders.orders
    }


def progress_of(
    operations: list[OperationTimes], now_s: float, latest_finish_s: float | None
) -> dict[str, Any]:
    """One order's progress: `operations` are its planned operations (none: not planned)."""
    if not operations:
        return {
            "operations": None,
            "operations_done": None,
            "planned_completion_s": None,
            "projected_completion_s": None,
            "latest_finish_s": latest_finish_s,
            "lateness_s": None,
            "tardiness_s": None,
        }
    done = [o.end_s for o in operations if o.end_s is not None]
    planned = max(o.planned_end_s for o in operations)
    projected = max(done) if len(done) == len(operations) else _projected(operations, now_s)
    lateness = None if latest_finish_s is None else projected - latest_finish_s
    return {
        "operations": len(operations),
        "operations_done": len(done),
        "planned_completion_s": _r(planned),
        "projected_completion_s": _r(projected),
        "latest_finish_s": latest_finish_s,
        "lateness_s": None if lateness is None else _r(lateness),
        "tardiness_s": None if lateness is None else _r(max(0.0, lateness)),
    }


def _projected(operations: list[OperationTimes], now_s: float) -> float:
    """The completion of an order with unfinished operations (the module docstring)."""
    delay = max(
        [0.0] + [o.start_s - o.planned_start_s for o in operations if o.start_s is not None]
    )
    planned = max(o.planned_end_s for o in operations)
    remaining = max(o.remaining_s(now_s) for o in operations if o.end_s is None)
    ended = [o.end_s for o in operations if o.end_s is not None]
    return max([planned + delay, now_s + remaining, *ended])


def _r(seconds: float) -> float:
    """Seconds as the run record writes them: to the microsecond."""
    return round(seconds, 6)
