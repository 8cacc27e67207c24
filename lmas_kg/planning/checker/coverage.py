"""Rule 1 (coverage, capability, duration) and the schedule's own consistency:
the makespan it reports, operation fields, references to stations.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator

from lmas_kg.planning.checker.context import CheckContext
from lmas_kg.planning.checker.rules import ScheduleViolation, fmt_s


def check_makespan(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    reported = ctx.schedule.makespan_s
    actual = max((op.end_s for op in ctx.schedule.operations), default=0.0)
    if reported is None or ctx.differ(reported, actual):
        yield ScheduleViolation(
            "makespan",
            ctx.schedule.case,
            f"makespan_s is {reported}, the latest operation ends at {fmt_s(actual)}",
        )


def check_coverage(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    counts = Counter(rec.id for rec in ctx.schedule.operations)
    for op_id in ctx.expected:
        if counts[op_id] == 0:
            yield ScheduleViolation("coverage-missing", op_id, "the operation is not scheduled")
        elif counts[op_id] > 1:
            yield ScheduleViolation("coverage-duplicate", op_id, f"scheduled {counts[op_id]} times")
    for op_id in counts:
        if op_id not in ctx.expected:
            yield ScheduleViolation(
                "unknown-operation", op_id, "no such operation in the case's orders"
            )


def check_operation_fields(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        rec = op.record
        want = (op.assembly.id, op.assembly.order, op.operation_type)
        got = (rec.assembly, rec.order, rec.operation_type)
        if want != got:
            yield ScheduleViolation(
                "operation-fields", rec.id, f"assembly/order/type are {got}, the id means {want}"
            )


def check_references(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    ids = Counter(st.id for st in ctx.schedule.stations)
    for st_id, n in ids.items():
        if n > 1:
            yield ScheduleViolation("station-duplicate", st_id, f"{n} stations have this id")
    for st in ctx.stations.values():
        if st.station_type not in ctx.station_types:
            yield ScheduleViolation(
                "unknown-station-type", st.id, f"no station type {st.station_type!r}"
            )
    for op in ctx.ops:
        if op.station is None:
            yield ScheduleViolation(
                "unknown-station", op.record.id, f"no station {op.record.station!r}"
            )
    for mv in ctx.schedule.equipment_moves:
        if mv.station not in ctx.stations:
            yield ScheduleViolation(
                "unknown-station", mv.equipment, f"moves to no station {mv.station!r}"
            )


def check_capability(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        stype = ctx.station_type(op.station)
        if stype is not None and stype.processing_time(op.operation_type) is None:
            yield ScheduleViolation(
                "capability",
                op.record.id,
                f"station {op.record.station} of type {stype.id} cannot do {op.operation_type}",
            )


def check_duration(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        stype = ctx.station_type(op.station)
        if stype is None:
            continue
        p = stype.processing_time(op.operation_type)
        if p is not None and ctx.differ(op.end - op.start, p):
            yield ScheduleViolation(
                "duration",
                op.record.id,
                f"lasts {fmt_s(op.end - op.start)}, {stype.id} takes {fmt_s(p)}",
            )
