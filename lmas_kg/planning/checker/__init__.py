"""The validity rules of a schedule (docs/planning.md, rules 1-6), one function each.

`check_schedule(case, schedule)` reads only the case and the schedule: it knows nothing of
how a planner works, so every engine (CP-SAT, the MILP, a person editing JSON) is held to
the same rules. Each violation carries a stable rule id (`RULES` lists them all), a subject
(the operation, station, unit or transport concerned) and a sentence a person understands.

The rules are grouped as docs/planning.md numbers them: `coverage` (rule 1 and the
schedule's own consistency), `assembly_order` (rules 2 and 6), `stations` (rule 3),
`equipment` (rule 4), `transport` (rule 5). Each group's module says how it reads the
points the rules leave open; `context` says which derived violations are skipped.
"""

from __future__ import annotations

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.checker.assembly_order import (
    check_assembly_overlap,
    check_order_release,
    check_precedence,
)
from lmas_kg.planning.checker.context import Check, CheckContext
from lmas_kg.planning.checker.coverage import (
    check_capability,
    check_coverage,
    check_duration,
    check_makespan,
    check_operation_fields,
    check_references,
)
from lmas_kg.planning.checker.equipment import check_units
from lmas_kg.planning.checker.rules import RULES, ScheduleViolation
from lmas_kg.planning.checker.stations import (
    check_cell_allowed,
    check_cell_shared,
    check_station_abandoned,
    check_station_dissolve,
    check_station_equipment,
    check_station_moves,
    check_station_overlap,
    check_station_ready,
    check_station_setup_start,
    check_station_window,
)
from lmas_kg.planning.checker.transport import (
    check_transporter_kind,
    check_transporters,
    check_transports,
)
from lmas_kg.planning.schedule import Schedule

__all__ = [
    "CHECKS",
    "RULES",
    "Check",
    "CheckContext",
    "ScheduleViolation",
    "check_assembly_overlap",
    "check_capability",
    "check_cell_allowed",
    "check_cell_shared",
    "check_coverage",
    "check_duration",
    "check_makespan",
    "check_operation_fields",
    "check_order_release",
    "check_precedence",
    "check_references",
    "check_schedule",
    "check_station_abandoned",
    "check_station_dissolve",
    "check_station_equipment",
    "check_station_moves",
    "check_station_overlap",
    "check_station_ready",
    "check_station_setup_start",
    "check_station_window",
    "check_transporter_kind",
    "check_transporters",
    "check_transports",
    "check_units",
]

#: Every rule check, in the order its violations are reported.
CHECKS: tuple[Check, ...] = (
    check_makespan,
    check_coverage,
    check_operation_fields,
    check_references,
    check_capability,
    check_duration,
    check_assembly_overlap,
    check_precedence,
    check_order_release,
    check_station_equipment,
    check_station_moves,
    check_station_setup_start,
    check_station_ready,
    check_station_window,
    check_station_abandoned,
    check_station_dissolve,
    check_station_overlap,
    check_cell_allowed,
    check_cell_shared,
    check_units,
    check_transports,
    check_transporter_kind,
    check_transporters,
)


def check_schedule(
    case: Case, schedule: Schedule, *, tolerance_s: float = 0.01, allow_spares: bool = False
) -> list[ScheduleViolation]:
    """Every violation of the validity rules by `schedule` for `case` (empty: valid)."""
    if schedule.status == "infeasible" and not schedule.operations:
        return [ScheduleViolation("no-schedule", schedule.case, "the schedule is infeasible")]
    ctx = CheckContext(case, schedule, tolerance_s, allow_spares)
    found: list[ScheduleViolation] = []
    for rule_check in CHECKS:
        found.extend(rule_check(ctx))
    return found
