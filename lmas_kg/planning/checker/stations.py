"""Rule 3: a station's equipment, setup, ready and dissolve times, its operations' window
and overlap, and its cell.

* A station's setup starts exactly when its last unit arrives (`setup_start_s` equals the
  latest move end), and `ready_s = setup_start_s + setup_time_s`. Its lifetime, for the
  one-station-per-cell rule, is `[first arrival, dissolve]`; lifetimes that only touch do
  not overlap.
* An *abandoned* station (`"abandoned": {"at_s", "failed_units"}`, written by a
  re-plan when a unit failed while the station was still forming) was never ready: it lists
  the units that reached its cell, holds no operation (`station-abandoned`), and its
  setup start, ready and dissolve times are all when the last of them was there. It is
  exempt from the equipment-count and setup rules; the cell, move and unit rules hold.
* Spare equipment types are not used in a plan (a spare in a station counts as the type it
  replaces for the equipment-count rule, and is reported as `spare-used`), unless
  `allow_spares=True` (plans made after a failure).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterator
from itertools import combinations

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.checker.context import CheckContext
from lmas_kg.planning.checker.rules import ScheduleViolation, fmt_s
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.schedule import PlannedStation


def check_station_equipment(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for st in ctx.formed():
        counted: Counter[str] = Counter()
        complete = True
        for unit_id in st.equipment:
            unit = ctx.units.get(unit_id)
            if unit is None:
                complete = False
                yield ScheduleViolation("unit-unknown", st.id, f"no equipment unit {unit_id!r}")
                continue
            etype = ctx.equipment_types.get(unit.equipment_type)
            if etype is not None and etype.spare_for is not None:
                if not ctx.allow_spares:
                    yield ScheduleViolation(
                        "spare-used", st.id, f"{unit_id} is a spare ({etype.id})"
                    )
                counted[etype.spare_for] += 1
            else:
                counted[unit.equipment_type] += 1
        stype = ctx.station_type(st)
        if stype is None or not complete:
            continue
        doubles = [u for u, n in Counter(st.equipment).items() if n > 1]
        want = Counter({r.equipment_type: r.count for r in stype.equipment})
        if doubles:
            yield ScheduleViolation("station-equipment", st.id, f"lists {', '.join(doubles)} twice")
        elif counted != want:
            yield ScheduleViolation(
                "station-equipment",
                st.id,
                f"has {dict(sorted(counted.items()))}, "
                f"{stype.id} needs {dict(sorted(want.items()))}",
            )


def check_station_moves(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for st in ctx.stations.values():
        for unit_id in dict.fromkeys(st.equipment):
            if unit_id in ctx.units and (st.id, unit_id) not in ctx.moves:
                yield ScheduleViolation(
                    "move-missing", st.id, f"no move of {unit_id} to the station"
                )
    seen: set[tuple[str, str]] = set()
    for mv in ctx.schedule.equipment_moves:
        station = ctx.stations.get(mv.station)
        if station is None:
            continue
        if mv.equipment not in station.equipment:
            yield ScheduleViolation(
                "move-extra", mv.equipment, f"moves to {mv.station}, not one of its units"
            )
        elif (mv.station, mv.equipment) in seen:
            yield ScheduleViolation(
                "move-extra", mv.equipment, f"moves to {mv.station} more than once"
            )
        seen.add((mv.station, mv.equipment))


def check_station_setup_start(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for st in ctx.formed():
        arrivals = ctx.arrivals(st)
        if arrivals and ctx.differ(st.setup_start_s, max(arrivals)):
            yield ScheduleViolation(
                "station-setup-start",
                st.id,
                f"setup starts at {fmt_s(st.setup_start_s)}, "
                f"its last unit arrives at {fmt_s(max(arrivals))}",
            )


def check_station_ready(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for st in ctx.formed():
        stype = ctx.station_type(st)
        if stype is not None and ctx.differ(st.ready_s, st.setup_start_s + stype.setup_time_s):
            yield ScheduleViolation(
                "station-ready",
                st.id,
                f"ready at {fmt_s(st.ready_s)}, setup starts at "
                f"{fmt_s(st.setup_start_s)} and takes {fmt_s(stype.setup_time_s)}",
            )


def check_station_window(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    for st_id, ops in ctx.ops_by_station.items():
        st = ctx.stations[st_id]
        for op in ops:
            if ctx.before(op.start, st.ready_s):
                yield ScheduleViolation(
                    "station-window",
                    op.record.id,
                    f"starts at {fmt_s(op.start)}, station {st_id} is ready at {fmt_s(st.ready_s)}",
                )


def check_station_abandoned(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    by_station = ctx.ops_by_station
    for st in ctx.stations.values():
        if "abandoned" in st.extra and by_station.get(st.id):
            ops = ", ".join(op.record.id for op in by_station[st.id])
            yield ScheduleViolation(
                "station-abandoned", st.id, f"abandoned while forming, yet holds {ops}"
            )


def check_station_dissolve(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    by_station = ctx.ops_by_station
    for st in ctx.stations.values():
        last = max((op.end for op in by_station.get(st.id, [])), default=st.ready_s)
        last = max(last, st.ready_s)
        if ctx.before(st.dissolve_s, last):
            yield ScheduleViolation(
                "station-dissolve",
                st.id,
                f"dissolves at {fmt_s(st.dissolve_s)}, before "
                f"{fmt_s(last)} (its last operation's end or its ready time)",
            )


def check_station_overlap(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    return ctx.overlaps(ctx.ops_by_station, "station-overlap")


def check_cell_allowed(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    allowed = set(ctx.case.shop_floor.allowed_station_cells())
    for st in ctx.stations.values():
        if as_cell(st.cell) not in allowed:
            yield ScheduleViolation(
                "cell-allowed", st.id, f"cell {list(st.cell)} is not a station cell"
            )


def check_cell_shared(ctx: CheckContext) -> Iterator[ScheduleViolation]:
    by_cell: dict[Cell, list[PlannedStation]] = defaultdict(list)
    for st in ctx.stations.values():
        by_cell[as_cell(st.cell)].append(st)
    for cell, stations in by_cell.items():
        for a, b in combinations(stations, 2):
            a0, b0 = ctx.first_arrival(a), ctx.first_arrival(b)
            if ctx.overlap(a0, a.dissolve_s, b0, b.dissolve_s):
                yield ScheduleViolation(
                    "cell-shared",
                    f"{a.id}/{b.id}",
                    f"both at {list(cell)}: "
                    f"[{a0:g}, {a.dissolve_s:g}] and [{b0:g}, {b.dissolve_s:g}]",
                )
