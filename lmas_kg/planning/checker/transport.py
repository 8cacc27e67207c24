"""Rule 5: every change of cell is carried, by a transporter, in time and one load at a time.

* A transport is needed exactly when two operations of an assembly that follow each other
  in time are on stations at different cells. Its duration is checked against the distance
  between those cells. A transporter's empty travel is checked along its recorded cells.
* A change of cell may also be carried by a *chain of legs* (a detour, e.g. a sub-assembly
  already carried to a station that then failed, and carried on from there after a
  re-plan): the transports of the assembly that start within `[first end, next start]`,
  in time order. The first leg leaves from the first operation's cell, each next leg from
  the previous leg's `to_cell` and no earlier than its end (else `transport-chain`), the
  last ends at the next operation's cell (else `transport-cells`); every leg lies in the
  window (`transport-window`), takes its own distance / speed (`transport-duration`), and
  obeys the transporter rules as any transport. Waiting between legs is allowed. A single
  direct transport stays the normal case. Two consecutive operations in one cell need no
  transport, but a round trip (at least two legs, A -> B -> A) is accepted as a chain that
  ends at the right cell; a lone transport there is `transport-extra`, as is any transport
  outside every window.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from itertools import combinations, pairwise

from lmas_kg.knowledge.case import EquipmentUnit
from lmas_kg.planning.checker.context import CheckContext, Leg, ScheduledOp
from lmas_kg.planning.checker.rules import ScheduleViolation, fmt_s
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.schedule import PlannedTransport


def _match_transports(ctx: CheckContext, legs: list[Leg]) -> tuple[dict[int, int], list[int]]:
    """Pair needed legs with transports of the same assembly: {leg: transport}, unpaired."""
    by_asm: dict[str, list[int]] = defaultdict(list)
    for i, tr in enumerate(ctx.schedule.transports):
        by_asm[tr.assembly].append(i)
    used: set[int] = set()
    pairs: dict[int, int] = {}
    for li, leg in enumerate(legs):
        lo, hi = leg.before.end, leg.after.start

        def score(
            ti: int, leg: Leg = leg, lo: float = lo, hi: float = hi
        ) -> tuple[bool, bool, float]:
            tr = ctx.schedule.transports[ti]
            cells = (as_cell(tr.from_cell), as_cell(tr.to_cell)) == (leg.from_cell, leg.to_cell)
            inside = not ctx.before(tr.start_s, lo) and not ctx.before(hi, tr.end_s)
            return (not cells, not inside, abs(tr.start_s - lo))

        free = [ti for ti in by_asm.get(leg.before.assembly.id, []) if ti not in used]
        if free:
            best = min(free, key=score)
            pairs[li] = best
            used.add(best)
    unpaired = [i for i in range(len(ctx.schedule.transports)) if i not in used]
    return pairs, unpaired


def _transporter(ctx: CheckContext, tr: PlannedTransport) -> EquipmentUnit | None:
    """The transport's unit if it exists and is a transporter."""
    unit = ctx.units.get(tr.transporter)
    etype = None if unit is None else ctx.equipment_types.get(unit.equipment_type)
    return unit if etype is not None and etype.is_transporter else None


def _transport_name(tr: PlannedTransport) -> str:
    return f"{tr.assembly} {list(tr.from_cell)}->{list(tr.to_cell)} at {tr.start_s:g}"


def _gaps(ctx: CheckContext) -> list[tuple[ScheduledOp, ScheduledOp]]:
    """Every pair of consecutive operations of an assembly, both on known stations."""
    out = []
    for ops in ctx.ops_by_assembly.values():
        for a, b in pairwise(ops):
            if a.station is not None and b.station is not None:
                out.append((a, b))
    return out


def _chains(
    ctx: CheckContext, legs: list[Leg], pairs: dict[int, int], unpaired: list[int]
) -> tuple[dict[int, list[int]], dict[tuple[str, str], list[int]], list[int]]:
    """Extend the matching to chains of legs (see the module doc).

    Each transport left unpaired goes to the first gap between two consecutive operations
    of its assembly whose window `[first end, next start]` holds its start. A needed leg
    with such extra transports becomes a chain (its paired transport and the extras, in time
    order); a same-cell gap with at least two transports becomes a round-trip chain; a lone
    transport in a same-cell gap stays extra. Returns {leg: chain}, {(before, after) op id
    of a same-cell gap: chain} and the transports still unpaired.
    """
    transports = ctx.schedule.transports
    leg_of = {(leg.before.record.id, leg.after.record.id): li for li, leg in enumerate(legs)}
    extras: dict[tuple[str, str], list[int]] = defaultdict(list)
    left: list[int] = []
    gaps = _gaps(ctx)
    for ti in unpaired:
        tr = transports[ti]
        home = next(
            (
                (a.record.id, b.record.id)
                for a, b in gaps
                if a.assembly.id == tr.assembly
                and not ctx.before(tr.start_s, a.end)
                and not ctx.before(b.start, tr.start_s)
            ),
            None,
        )
        if home is None:
            left.append(ti)
        else:
            extras[home].append(ti)
    leg_chains: dict[int, list[int]] = {}
    trips: dict[tuple[str, str], list[int]] = {}
    for key, tis in extras.items():
        li = leg_of.get(key)
        if li is not None and li in pairs:
            leg_chains[li] = [pairs[li], *tis]
        elif li is None and len(tis) >= 2:
            trips[key] = tis
        else:
            left.extend(tis)
    order = lambda ti: (transports[ti].start_s, transports[ti].end_s)  # noqa: E731
    for chain in [*leg_chains.values(), *trips.values()]:
        chain.sort(key=order)
    return leg_chains, trips, sorted(left)


def _check_chain(
    ctx: CheckContext, before: ScheduledOp, after: ScheduledOp, chain: list[int], window: bool
) -> Iterator[ScheduleViolation]:
    """The rules of one chain of legs from `before`'s cell to `after`'s (module doc)."""
    transports = ctx.schedule.transports
    assert before.station is not None and after.station is not None
    src, dst = before.station.cell, after.station.cell
    first, last = transports[chain[0]], transports[chain[-1]]
    if as_cell(first.from_cell) != src:
        yield ScheduleViolation(
            "transport-cells",
            _transport_name(first),
            f"the first leg must leave from {list(src)}, where {before.record.id} is",
        )
    for prev_i, next_i in pairwise(chain):
        p, n = transports[prev_i], transports[next_i]
        if as_cell(n.from_cell) != as_cell(p.to_cell):
            yield ScheduleViolation(
                "transport-chain",
                _transport_name(n),
                f"does not continue from {list(p.to_cell)}, where {_transport_name(p)} "
                "left the sub-assembly",
            )
        if ctx.before(n.start_s, p.end_s):
            yield ScheduleViolation(
                "transport-chain",
                _transport_name(n),
                f"starts at {fmt_s(n.start_s)}, "
                f"before {_transport_name(p)} ends at {fmt_s(p.end_s)}",
            )
    if as_cell(last.to_cell) != dst:
        yield ScheduleViolation(
            "transport-cells",
            _transport_name(last),
            f"the last leg must end at {list(dst)}, where {after.record.id} is",
        )
    for ti in chain:
        tr = transports[ti]
        if window and (ctx.before(tr.start_s, before.end) or ctx.before(after.start, tr.end_s)):
            yield ScheduleViolation(
                "transport-window",
                _transport_name(tr),
                f"[{tr.start_s:g}, {tr.end_s:g}] is not within "
                f"[{before.end:g}, {after.start:g}] between "
                f"{before.record.id} and {after.record.id}",
            )
        unit = _transporter(ctx, tr)
        if unit is not None:
            need = ctx.travel_s(
                as_cell(tr.from_cell), as_cell(tr.to_cell), ctx.unit_speed(unit) or 1.0
            )
            if ctx.differ(tr.end_s - tr.start_s, need):
                yield ScheduleViolation(
                    "transport-duration",
                    _transport_name(tr),
                    f"takes {fmt_s(tr.end_s - tr.start_s)}, {unit.id} needs {fmt_s(need)}",
                )


def check_transports(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    legs, overlapping = ctx.legs()
    pairs, unpaired = _match_transports(ctx, legs)
    leg_chains, trips, unpaired = _chains(ctx, legs, pairs, unpaired)
    for li, leg in enumerate(legs):
        if li not in pairs:
            yield ScheduleViolation(
                "transport-missing",
                leg.before.assembly.id,
                f"{leg.before.record.id} at "
                f"{list(leg.from_cell)} -> {leg.after.record.id} at {list(leg.to_cell)} "
                "has no transport",
            )
            continue
        if li in leg_chains:
            yield from _check_chain(
                ctx, leg.before, leg.after, leg_chains[li], li not in overlapping
            )
            continue
        tr = ctx.schedule.transports[pairs[li]]
        name = _transport_name(tr)
        if (as_cell(tr.from_cell), as_cell(tr.to_cell)) != (leg.from_cell, leg.to_cell):
            yield ScheduleViolation(
                "transport-cells",
                name,
                f"the assembly goes {list(leg.from_cell)} -> {list(leg.to_cell)}",
            )
        if li not in overlapping and (
            ctx.before(tr.start_s, leg.before.end) or ctx.before(leg.after.start, tr.end_s)
        ):
            yield ScheduleViolation(
                "transport-window",
                name,
                f"[{tr.start_s:g}, {tr.end_s:g}] is not within "
                f"[{leg.before.end:g}, {leg.after.start:g}] between "
                f"{leg.before.record.id} and {leg.after.record.id}",
            )
        unit = _transporter(ctx, tr)
        if unit is not None:
            need = ctx.travel_s(leg.from_cell, leg.to_cell, ctx.unit_speed(unit) or 1.0)
            if ctx.differ(tr.end_s - tr.start_s, need):
                yield ScheduleViolation(
                    "transport-duration",
                    name,
                    f"takes {fmt_s(tr.end_s - tr.start_s)}, {unit.id} needs {fmt_s(need)}",
                )
    if trips:
        ops = {op.record.id: op for op in ctx.ops}
        for (before_id, after_id), chain in trips.items():
            yield from _check_chain(ctx, ops[before_id], ops[after_id], chain, True)
    for ti in unpaired:
        tr = ctx.schedule.transports[ti]
        yield ScheduleViolation(
            "transport-extra", _transport_name(tr), "no change of cell needs it"
        )


def check_transporter_kind(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for tr in ctx.schedule.transports:
        unit = ctx.units.get(tr.transporter)
        if unit is None:
            yield ScheduleViolation(
                "unit-unknown", _transport_name(tr), f"no unit {tr.transporter!r}"
            )
        elif _transporter(ctx, tr) is None:
            yield ScheduleViolation(
                "transporter-kind",
                _transport_name(tr),
                f"{unit.id} ({unit.equipment_type}) is not a transporter",
            )


def check_transporters(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    by_unit: dict[str, list[PlannedTransport]] = defaultdict(list)
    for tr in ctx.schedule.transports:
        if _transporter(ctx, tr) is not None:
            by_unit[tr.transporter].append(tr)
    for unit_id, trips in by_unit.items():
        unit = ctx.units[unit_id]
        speed = ctx.unit_speed(unit) or 1.0
        trips.sort(key=lambda t: (t.start_s, t.end_s))
        clashing: set[int] = set()
        for (i, a), (j, b) in combinations(enumerate(trips), 2):
            if ctx.overlap(a.start_s, a.end_s, b.start_s, b.end_s):
                clashing.update((i, j))
                yield ScheduleViolation(
                    "transporter-overlap",
                    unit_id,
                    f"carries {_transport_name(a)} and {_transport_name(b)} at once",
                )
        place, free_at, previous = unit.location, 0.0, "its starting cell"
        for i, tr in enumerate(trips):
            need = free_at + ctx.travel_s(place, as_cell(tr.from_cell), speed)
            if i not in clashing and (i - 1) not in clashing and ctx.before(tr.start_s, need):
                yield ScheduleViolation(
                    "transporter-empty-travel",
                    unit_id,
                    f"picks up "
                    f"{_transport_name(tr)}, but can reach {list(tr.from_cell)} from "
                    f"{list(place)} ({previous}) only at {fmt_s(need)}",
                )
            place, free_at, previous = as_cell(tr.to_cell), tr.end_s, "its last drop-off"
