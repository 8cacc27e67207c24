"""Rule 2 (an assembly's operations never overlap and follow its DAG) and rule 6
(no operation before its order's earliest start).
"""

from __future__ import annotations

from collections.abc import Iterator

from lmas_kg.planning.checker.context import CheckContext
from lmas_kg.planning.checker.rules import ScheduleViolation, fmt_s


def check_assembly_overlap(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    return ctx.overlaps(ctx.ops_by_assembly, "assembly-overlap")


def check_precedence(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for asm, ops in ctx.ops_by_assembly.items():
        by_type = {op.operation_type: op for op in ops}
        atype = ctx.case.assembly_type(ops[0].assembly.assembly_type)
        for first, then in atype.precedence:
            a, b = by_type.get(first), by_type.get(then)
            if a is not None and b is not None and ctx.before(b.start, a.end):
                yield ScheduleViolation(
                    "precedence",
                    asm,
                    f"{b.record.id} starts at {fmt_s(b.start)}, before "
                    f"{a.record.id} ends at {fmt_s(a.end)}",
                )


def check_order_release(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        order = ctx.orders[op.assembly.order]
        if ctx.before(op.start, order.earliest_start_s):
            yield ScheduleViolation(
                "order-release",
                op.record.id,
                f"starts at {fmt_s(op.start)}, order "
                f"{order.id} starts at {fmt_s(order.earliest_start_s)}",
            )
