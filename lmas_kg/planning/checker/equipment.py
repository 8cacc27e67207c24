"""Rule 4: a unit is in one station at a time and moves from place to place in time.

* Equipment moves. Every unit of every station has exactly one move record to that
  station, also when it is already at the station's cell (then a zero-length move,
  `from_cell == to_cell`, `start == end`). The move must start at the unit's previous
  place (its `location`, or the cell of its previous station), leave no earlier than the
  unit is released (0, or its previous station's dissolve time) and last exactly
  `manhattan * cell_size_m / speed_m_s`; waiting before leaving is allowed.
* A unit is *in* a station from its arrival there to the station's dissolve time; two such
  intervals of one unit that overlap are a double booking (and then its move chain is not
  checked further, since "previous station" is ambiguous).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from itertools import combinations

from lmas_kg.knowledge.case import EquipmentUnit
from lmas_kg.planning.checker.context import CheckContext
from lmas_kg.planning.checker.rules import ScheduleViolation, fmt_s
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.schedule import PlannedMove, PlannedStation


def check_units(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    """Per unit: no double booking; then its moves chain from its location (rule 4)."""
    stays: dict[str, list[tuple[PlannedStation, PlannedMove]]] = defaultdict(list)
    for (st_id, unit_id), mv in ctx.moves.items():
        if unit_id in ctx.units:
            stays[unit_id].append((ctx.stations[st_id], mv))
    for unit_id, visits in stays.items():
        unit = ctx.units[unit_id]
        visits.sort(key=lambda v: (v[1].end_s, v[0].dissolve_s))
        doubles = [
            (a.id, b.id)
            for (a, ma), (b, mb) in combinations(visits, 2)
            if ctx.overlap(ma.end_s, a.dissolve_s, mb.end_s, b.dissolve_s)
        ]
        if doubles:
            for a_id, b_id in doubles:
                yield ScheduleViolation(
                    "unit-double-booked", unit_id, f"in {a_id} and {b_id} at once"
                )
            continue
        yield from _unit_chain(ctx, unit, visits)


def _unit_chain(
    ctx: CheckContext, unit: EquipmentUnit, visits: list[tuple[PlannedStation, PlannedMove]]
) -> Iterator[ScheduleViolation]:
    place, released, previous = unit.location, 0.0, "its location"
    speed = ctx.unit_speed(unit)
    for st, mv in visits:
        cell = as_cell(st.cell)
        if as_cell(mv.from_cell) != place or as_cell(mv.to_cell) != cell:
            yield ScheduleViolation(
                "unit-path",
                unit.id,
                f"moves {list(mv.from_cell)} -> {list(mv.to_cell)} "
                f"to {st.id}; it is at {list(place)} ({previous}), {st.id} at "
                f"{list(cell)}",
            )
        if speed is not None:
            need = ctx.travel_s(place, cell, speed)
            if ctx.differ(mv.end_s - mv.start_s, need):
                yield ScheduleViolation(
                    "unit-travel",
                    unit.id,
                    f"moves to {st.id} in {fmt_s(mv.end_s - mv.start_s)}, "
                    f"the trip takes {fmt_s(need)}",
                )
        if ctx.before(mv.start_s, released):
            yield ScheduleViolation(
                "unit-release",
                unit.id,
                f"leaves for {st.id} at {fmt_s(mv.start_s)}, "
                f"released at {fmt_s(released)} ({previous})",
            )
        place, released, previous = cell, st.dissolve_s, f"{st.id} dissolves"
