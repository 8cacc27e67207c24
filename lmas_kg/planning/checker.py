"""The validity rules of a schedule (../shared/spec/planning.md, rules 1-6), one function each.

`check_schedule(case, schedule)` reads only the case and the schedule: it knows nothing of
how a planner works, so every engine (CP-SAT, the MILP, a person editing JSON) is held to
the same rules. Each violation carries a stable rule id (`RULES` lists them all), a subject
(the operation, station, unit or transport concerned) and a sentence a person understands.

Interpretations the rules leave open, decided here once:

* Equipment moves. Every unit of every station has exactly one move record to that
  station, also when it is already at the station's cell (then a zero-length move,
  `from_cell == to_cell`, `start == end`). The move must start at the unit's previous
  place (its `location`, or the cell of its previous station), leave no earlier than the
  unit is released (0, or its previous station's dissolve time) and last exactly
  `manhattan * cell_size_m / speed_m_s`; waiting before leaving is allowed.
* A unit is *in* a station from its arrival there to the station's dissolve time; two such
  intervals of one unit that overlap are a double booking (and then its move chain is not
  checked further, since "previous station" is ambiguous).
* A station's setup starts exactly when its last unit arrives (`setup_start_s` equals the
  latest move end), and `ready_s = setup_start_s + setup_time_s`. Its lifetime, for the
  one-station-per-cell rule, is `[first arrival, dissolve]`; lifetimes that only touch do
  not overlap.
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
* An *abandoned* station (`"abandoned": {"at_s", "failed_units"}`, written by a
  re-plan when a unit failed while the station was still forming) was never ready: it lists
  the units that reached its cell, holds no operation (`station-abandoned`), and its
  setup start, ready and dissolve times are all when the last of them was there. It is
  exempt from the equipment-count and setup rules; the cell, move and unit rules hold.
* Spare equipment types are not used in a plan (a spare in a station counts as the type it
  replaces for the equipment-count rule, and is reported as `spare-used`), unless
  `allow_spares=True` (plans made after a failure).
* When one fault would make several rules fire, the derived ones are skipped: a duplicate
  or unknown operation is left out of every other rule, an operation on an unknown station
  out of the station rules, two overlapping operations of an assembly out of the transport
  window rule, overlapping transports out of the empty-travel rule.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import combinations, pairwise
from pathlib import Path

from lmas_kg.knowledge.case import (
    AssemblyInstance,
    Case,
    Cell,
    CustomerOrder,
    EquipmentType,
    EquipmentUnit,
    StationType,
    read_json_files,
)
from lmas_kg.planning.schedule import (
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)

RULES: dict[str, str] = {
    "no-schedule": "the answer holds no schedule (status infeasible, no operations)",
    "makespan": "makespan_s equals the latest operation end",
    "coverage-missing": "every operation of every assembly instance is scheduled (rule 1)",
    "coverage-duplicate": "no operation is scheduled twice (rule 1)",
    "unknown-operation": "every scheduled operation exists in the case",
    "operation-fields": "an operation's assembly, order and type match its id",
    "unknown-station": "operations and moves name a station of the schedule",
    "station-duplicate": "station ids are unique",
    "unknown-station-type": "a station's type exists in the case",
    "capability": "an operation's station type offers its operation type (rule 1)",
    "duration": "end - start equals the capability's processing time (rule 1)",
    "assembly-overlap": "the operations of one assembly do not overlap in time (rule 2)",
    "precedence": "an assembly's operations respect its type's precedence DAG (rule 2)",
    "order-release": "no operation starts before its order's earliest_start_s (rule 6)",
    "unit-unknown": "stations and transports name equipment units of the case",
    "spare-used": "spare equipment types are not used in a plan",
    "station-equipment": "a station's units match its type's equipment list exactly (rule 3)",
    "move-missing": "every unit of a station has a move record to it (rule 3/4)",
    "move-extra": "a move record belongs to a unit of its station, once (rule 4)",
    "station-setup-start": "setup starts when the station's last unit has arrived (rule 3)",
    "station-ready": "ready_s = setup_start_s + setup_time_s (rule 3)",
    "station-window": "a station's operations start no earlier than it is ready (rule 3)",
    "station-dissolve": "a station dissolves at or after its last operation's end (rule 3)",
    "station-abandoned": "a station abandoned while forming holds no operations",
    "station-overlap": "the operations of one station do not overlap (rule 3, SA11)",
    "cell-allowed": "a station stands on an allowed station cell (inputs: station_cells)",
    "cell-shared": "stations with overlapping lifetimes never share a cell (rule 3, SA09)",
    "unit-double-booked": "a unit is in at most one station at a time (rule 4)",
    "unit-path": "a unit moves from its previous place to its station's cell (rule 4)",
    "unit-travel": "a move takes manhattan * cell_size / speed (rule 4)",
    "unit-release": "a unit leaves no earlier than it is released (rule 4)",
    "transport-missing": "a change of cell between consecutive operations is transported (5)",
    "transport-extra": "every transport carries a needed change of cell (rule 5)",
    "transport-cells": "a transport goes from the first station's cell to the next's (rule 5)",
    "transport-duration": "a transport takes distance / transporter speed (rule 5)",
    "transport-window": "a transport lies between the two operations' end and start (rule 5)",
    "transport-chain": "each leg of a chain leaves from the previous one's cell, after it (5)",
    "transporter-kind": "only transporter equipment carries sub-assemblies (rule 5, SA07)",
    "transporter-overlap": "a transporter carries one sub-assembly at a time (rule 5)",
    "transporter-empty-travel": "a transporter travels empty to each pick-up (rule 5)",
}


@dataclass(frozen=True)
class ScheduleViolation:
    rule: str
    subject: str
    message: str

    def __str__(self) -> str:
        return f"[{self.rule}] {self.subject}: {self.message}"


def check_schedule(
    case: Case, schedule: Schedule, *, tolerance_s: float = 0.01, allow_spares: bool = False
) -> list[ScheduleViolation]:
    """Every violation of the validity rules by `schedule` for `case` (empty: valid)."""
    if schedule.status == "infeasible" and not schedule.operations:
        return [ScheduleViolation("no-schedule", schedule.case, "the schedule is infeasible")]
    ctx = _Context(case, schedule, tolerance_s, allow_spares)
    found: list[ScheduleViolation] = []
    for rule_check in _CHECKS:
        found.extend(rule_check(ctx))
    return found


# --------------------------------------------------------------------------- context


@dataclass
class _Op:
    """A scheduled operation that exists in the case, its first record only."""

    record: PlannedOperation
    assembly: AssemblyInstance
    operation_type: str
    station: PlannedStation | None  # None: unknown station

    @property
    def start(self) -> float:
        return self.record.start_s

    @property
    def end(self) -> float:
        return self.record.end_s


@dataclass
class _Leg:
    """A change of cell between two consecutive operations of an assembly."""

    before: _Op
    after: _Op

    @property
    def from_cell(self) -> Cell:
        assert self.before.station is not None
        return self.before.station.cell

    @property
    def to_cell(self) -> Cell:
        assert self.after.station is not None
        return self.after.station.cell


@dataclass
class _Context:
    case: Case
    schedule: Schedule
    tol: float
    allow_spares: bool
    station_types: dict[str, StationType] = field(init=False)
    equipment_types: dict[str, EquipmentType] = field(init=False)
    units: dict[str, EquipmentUnit] = field(init=False)
    orders: dict[str, CustomerOrder] = field(init=False)
    expected: dict[str, tuple[AssemblyInstance, str]] = field(init=False)
    stations: dict[str, PlannedStation] = field(init=False)
    ops: list[_Op] = field(init=False)
    moves: dict[tuple[str, str], PlannedMove] = field(init=False)

    def __post_init__(self) -> None:
        case, schedule = self.case, self.schedule
        self.station_types = {s.id: s for s in case.station_types}
        self.equipment_types = {e.id: e for e in case.equipment_types}
        self.units = {u.id: u for u in case.equipment}
        self.orders = {o.id: o for o in case.orders.orders}
        self.expected = {}
        for inst in case.assemblies():
            for spec in case.assembly_type(inst.assembly_type).operations:
                op_id = inst.operation_id(spec.operation_type)
                self.expected[op_id] = (inst, spec.operation_type)
        self.stations = {}
        for st in schedule.stations:
            self.stations.setdefault(st.id, st)
        self.ops = []
        seen: set[str] = set()
        for rec in schedule.operations:
            if rec.id in seen or rec.id not in self.expected:
                continue
            seen.add(rec.id)
            inst, op_type = self.expected[rec.id]
            self.ops.append(_Op(rec, inst, op_type, self.stations.get(rec.station)))
        self.moves = {}
        for mv in schedule.equipment_moves:
            station = self.stations.get(mv.station)
            if station is not None and mv.equipment in station.equipment:
                self.moves.setdefault((mv.station, mv.equipment), mv)

    # helpers ---------------------------------------------------------------

    def before(self, a: float, b: float) -> bool:
        """a < b beyond the tolerance."""
        return a < b - self.tol

    def differ(self, a: float, b: float) -> bool:
        return abs(a - b) > self.tol

    def overlap(self, a0: float, a1: float, b0: float, b1: float) -> bool:
        """The intervals [a0, a1] and [b0, b1] share more than a point."""
        return self.before(a0, b1) and self.before(b0, a1)

    def station_type(self, station: PlannedStation | None) -> StationType | None:
        return None if station is None else self.station_types.get(station.station_type)

    def ops_by_assembly(self) -> dict[str, list[_Op]]:
        out: dict[str, list[_Op]] = defaultdict(list)
        for op in self.ops:
            out[op.assembly.id].append(op)
        for ops in out.values():
            ops.sort(key=lambda o: (o.start, o.end))
        return out

    def ops_by_station(self) -> dict[str, list[_Op]]:
        out: dict[str, list[_Op]] = defaultdict(list)
        for op in self.ops:
            if op.station is not None:
                out[op.station.id].append(op)
        for ops in out.values():
            ops.sort(key=lambda o: (o.start, o.end))
        return out

    def formed(self) -> list[PlannedStation]:
        """The stations that were (or are to be) set up: all but abandoned ones."""
        return [st for st in self.stations.values() if "abandoned" not in st.extra]

    def arrivals(self, station: PlannedStation) -> list[float]:
        return [
            self.moves[(station.id, u)].end_s
            for u in dict.fromkeys(station.equipment)
            if (station.id, u) in self.moves
        ]

    def first_arrival(self, station: PlannedStation) -> float:
        return min(self.arrivals(station), default=station.setup_start_s)

    def travel_s(self, a: Cell, b: Cell, speed_m_s: float) -> float:
        return self.case.shop_floor.distance_m(a, b) / speed_m_s

    def unit_speed(self, unit: EquipmentUnit) -> float | None:
        et = self.equipment_types.get(unit.equipment_type)
        return None if et is None else et.speed_m_s

    def is_spare(self, unit: EquipmentUnit) -> bool:
        et = self.equipment_types.get(unit.equipment_type)
        return et is not None and et.spare_for is not None

    def legs(self) -> tuple[list[_Leg], set[int]]:
        """The needed transports, and the ids of legs whose two operations overlap."""
        legs: list[_Leg] = []
        overlapping: set[int] = set()
        for ops in self.ops_by_assembly().values():
            for a, b in pairwise(ops):
                if a.station is None or b.station is None or a.station.cell == b.station.cell:
                    continue
                legs.append(_Leg(a, b))
                if self.before(b.start, a.end):
                    overlapping.add(len(legs) - 1)
        return legs, overlapping


Check = Callable[[_Context], Iterator[ScheduleViolation]]


def _v(rule: str, subject: str, message: str) -> ScheduleViolation:
    return ScheduleViolation(rule, subject, message)


def _t(x: float) -> str:
    return f"{x:g} s"


# --------------------------------------------------------------- header and rule 1


def check_makespan(ctx: _Context) -> Iterator[ScheduleViolation]:
    reported = ctx.schedule.makespan_s
    actual = max((op.end_s for op in ctx.schedule.operations), default=0.0)
    if reported is None or ctx.differ(reported, actual):
        yield _v(
            "makespan",
            ctx.schedule.case,
            f"makespan_s is {reported}, the latest operation ends at {_t(actual)}",
        )


def check_coverage(ctx: _Context) -> Iterator[ScheduleViolation]:
    counts = Counter(rec.id for rec in ctx.schedule.operations)
    for op_id in ctx.expected:
        if counts[op_id] == 0:
            yield _v("coverage-missing", op_id, "the operation is not scheduled")
        elif counts[op_id] > 1:
            yield _v("coverage-duplicate", op_id, f"scheduled {counts[op_id]} times")
    for op_id in counts:
        if op_id not in ctx.expected:
            yield _v("unknown-operation", op_id, "no such operation in the case's orders")


def check_operation_fields(ctx: _Context) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        rec = op.record
        want = (op.assembly.id, op.assembly.order, op.operation_type)
        got = (rec.assembly, rec.order, rec.operation_type)
        if want != got:
            yield _v(
                "operation-fields", rec.id, f"assembly/order/type are {got}, the id means {want}"
            )


def check_references(ctx: _Context) -> Iterator[ScheduleViolation]:
    ids = Counter(st.id for st in ctx.schedule.stations)
    for st_id, n in ids.items():
        if n > 1:
            yield _v("station-duplicate", st_id, f"{n} stations have this id")
    for st in ctx.stations.values():
        if st.station_type not in ctx.station_types:
            yield _v("unknown-station-type", st.id, f"no station type {st.station_type!r}")
    for op in ctx.ops:
        if op.station is None:
            yield _v("unknown-station", op.record.id, f"no station {op.record.station!r}")
    for mv in ctx.schedule.equipment_moves:
        if mv.station not in ctx.stations:
            yield _v("unknown-station", mv.equipment, f"moves to no station {mv.station!r}")


def check_capability(ctx: _Context) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        stype = ctx.station_type(op.station)
        if stype is not None and stype.processing_time(op.operation_type) is None:
            yield _v(
                "capability",
                op.record.id,
                f"station {op.record.station} of type {stype.id} cannot do {op.operation_type}",
            )


def check_duration(ctx: _Context) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        stype = ctx.station_type(op.station)
        p = None if stype is None else stype.processing_time(op.operation_type)
        if p is not None and ctx.differ(op.end - op.start, p):
            yield _v(
                "duration", op.record.id, f"lasts {_t(op.end - op.start)}, {stype.id} takes {_t(p)}"
            )


# -------------------------------------------------------------- rules 2 and 6


def check_assembly_overlap(ctx: _Context) -> Iterator[ScheduleViolation]:
    for asm, ops in ctx.ops_by_assembly().items():
        for a, b in combinations(ops, 2):
            if ctx.overlap(a.start, a.end, b.start, b.end):
                yield _v(
                    "assembly-overlap",
                    asm,
                    f"{a.record.id} [{a.start:g}, {a.end:g}] "
                    f"overlaps {b.record.id} [{b.start:g}, {b.end:g}]",
                )


def check_precedence(ctx: _Context) -> Iterator[ScheduleViolation]:
    for asm, ops in ctx.ops_by_assembly().items():
        by_type = {op.operation_type: op for op in ops}
        atype = ctx.case.assembly_type(ops[0].assembly.assembly_type)
        for first, then in atype.precedence:
            a, b = by_type.get(first), by_type.get(then)
            if a is not None and b is not None and ctx.before(b.start, a.end):
                yield _v(
                    "precedence",
                    asm,
                    f"{b.record.id} starts at {_t(b.start)}, before "
                    f"{a.record.id} ends at {_t(a.end)}",
                )


def check_order_release(ctx: _Context) -> Iterator[ScheduleViolation]:
    for op in ctx.ops:
        order = ctx.orders[op.assembly.order]
        if ctx.before(op.start, order.earliest_start_s):
            yield _v(
                "order-release",
                op.record.id,
                f"starts at {_t(op.start)}, order "
                f"{order.id} starts at {_t(order.earliest_start_s)}",
            )


# -------------------------------------------------------------------- rule 3


def check_station_equipment(ctx: _Context) -> Iterator[ScheduleViolation]:
    for st in ctx.formed():
        counted: Counter[str] = Counter()
        complete = True
        for unit_id in st.equipment:
            unit = ctx.units.get(unit_id)
            if unit is None:
                complete = False
                yield _v("unit-unknown", st.id, f"no equipment unit {unit_id!r}")
                continue
            etype = ctx.equipment_types.get(unit.equipment_type)
            if etype is not None and etype.spare_for is not None:
                if not ctx.allow_spares:
                    yield _v("spare-used", st.id, f"{unit_id} is a spare ({etype.id})")
                counted[etype.spare_for] += 1
            else:
                counted[unit.equipment_type] += 1
        stype = ctx.station_type(st)
        if stype is None or not complete:
            continue
        doubles = [u for u, n in Counter(st.equipment).items() if n > 1]
        want = Counter({r.equipment_type: r.count for r in stype.equipment})
        if doubles:
            yield _v("station-equipment", st.id, f"lists {', '.join(doubles)} twice")
        elif counted != want:
            yield _v(
                "station-equipment",
                st.id,
                f"has {dict(sorted(counted.items()))}, "
                f"{stype.id} needs {dict(sorted(want.items()))}",
            )


def check_station_moves(ctx: _Context) -> Iterator[ScheduleViolation]:
    for st in ctx.stations.values():
        for unit_id in dict.fromkeys(st.equipment):
            if unit_id in ctx.units and (st.id, unit_id) not in ctx.moves:
                yield _v("move-missing", st.id, f"no move of {unit_id} to the station")
    seen: set[tuple[str, str]] = set()
    for mv in ctx.schedule.equipment_moves:
        station = ctx.stations.get(mv.station)
        if station is None:
            continue
        if mv.equipment not in station.equipment:
            yield _v("move-extra", mv.equipment, f"moves to {mv.station}, not one of its units")
        elif (mv.station, mv.equipment) in seen:
            yield _v("move-extra", mv.equipment, f"moves to {mv.station} more than once")
        seen.add((mv.station, mv.equipment))


def check_station_setup_start(ctx: _Context) -> Iterator[ScheduleViolation]:
    for st in ctx.formed():
        arrivals = ctx.arrivals(st)
        if arrivals and ctx.differ(st.setup_start_s, max(arrivals)):
            yield _v(
                "station-setup-start",
                st.id,
                f"setup starts at {_t(st.setup_start_s)}, "
                f"its last unit arrives at {_t(max(arrivals))}",
            )


def check_station_ready(ctx: _Context) -> Iterator[ScheduleViolation]:
    for st in ctx.formed():
        stype = ctx.station_type(st)
        if stype is not None and ctx.differ(st.ready_s, st.setup_start_s + stype.setup_time_s):
            yield _v(
                "station-ready",
                st.id,
                f"ready at {_t(st.ready_s)}, setup starts at "
                f"{_t(st.setup_start_s)} and takes {_t(stype.setup_time_s)}",
            )


def check_station_window(ctx: _Context) -> Iterator[ScheduleViolation]:
    for st_id, ops in ctx.ops_by_station().items():
        st = ctx.stations[st_id]
        for op in ops:
            if ctx.before(op.start, st.ready_s):
                yield _v(
                    "station-window",
                    op.record.id,
                    f"starts at {_t(op.start)}, station {st_id} is ready at {_t(st.ready_s)}",
                )


def check_station_abandoned(ctx: _Context) -> Iterator[ScheduleViolation]:
    by_station = ctx.ops_by_station()
    for st in ctx.stations.values():
        if "abandoned" in st.extra and by_station.get(st.id):
            ops = ", ".join(op.record.id for op in by_station[st.id])
            yield _v("station-abandoned", st.id, f"abandoned while forming, yet holds {ops}")


def check_station_dissolve(ctx: _Context) -> Iterator[ScheduleViolation]:
    by_station = ctx.ops_by_station()
    for st in ctx.stations.values():
        last = max((op.end for op in by_station.get(st.id, [])), default=st.ready_s)
        last = max(last, st.ready_s)
        if ctx.before(st.dissolve_s, last):
            yield _v(
                "station-dissolve",
                st.id,
                f"dissolves at {_t(st.dissolve_s)}, before "
                f"{_t(last)} (its last operation's end or its ready time)",
            )


def check_station_overlap(ctx: _Context) -> Iterator[ScheduleViolation]:
    for st_id, ops in ctx.ops_by_station().items():
        for a, b in combinations(ops, 2):
            if ctx.overlap(a.start, a.end, b.start, b.end):
                yield _v(
                    "station-overlap",
                    st_id,
                    f"{a.record.id} [{a.start:g}, {a.end:g}] "
                    f"overlaps {b.record.id} [{b.start:g}, {b.end:g}]",
                )


def check_cell_allowed(ctx: _Context) -> Iterator[ScheduleViolation]:
    allowed = set(ctx.case.shop_floor.allowed_station_cells())
    for st in ctx.stations.values():
        if tuple(st.cell) not in allowed:
            yield _v("cell-allowed", st.id, f"cell {list(st.cell)} is not a station cell")


def check_cell_shared(ctx: _Context) -> Iterator[ScheduleViolation]:
    by_cell: dict[Cell, list[PlannedStation]] = defaultdict(list)
    for st in ctx.stations.values():
        by_cell[tuple(st.cell)].append(st)
    for cell, stations in by_cell.items():
        for a, b in combinations(stations, 2):
            a0, b0 = ctx.first_arrival(a), ctx.first_arrival(b)
            if ctx.overlap(a0, a.dissolve_s, b0, b.dissolve_s):
                yield _v(
                    "cell-shared",
                    f"{a.id}/{b.id}",
                    f"both at {list(cell)}: "
                    f"[{a0:g}, {a.dissolve_s:g}] and [{b0:g}, {b.dissolve_s:g}]",
                )


# -------------------------------------------------------------------- rule 4


def check_units(ctx: _Context) -> Iterator[ScheduleViolation]:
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
                yield _v("unit-double-booked", unit_id, f"in {a_id} and {b_id} at once")
            continue
        yield from _unit_chain(ctx, unit, visits)


def _unit_chain(
    ctx: _Context, unit: EquipmentUnit, visits: list[tuple[PlannedStation, PlannedMove]]
) -> Iterator[ScheduleViolation]:
    place, released, previous = unit.location, 0.0, "its location"
    speed = ctx.unit_speed(unit)
    for st, mv in visits:
        cell = tuple(st.cell)
        if tuple(mv.from_cell) != place or tuple(mv.to_cell) != cell:
            yield _v(
                "unit-path",
                unit.id,
                f"moves {list(mv.from_cell)} -> {list(mv.to_cell)} "
                f"to {st.id}; it is at {list(place)} ({previous}), {st.id} at "
                f"{list(cell)}",
            )
        if speed is not None:
            need = ctx.travel_s(place, cell, speed)
            if ctx.differ(mv.end_s - mv.start_s, need):
                yield _v(
                    "unit-travel",
                    unit.id,
                    f"moves to {st.id} in {_t(mv.end_s - mv.start_s)}, the trip takes {_t(need)}",
                )
        if ctx.before(mv.start_s, released):
            yield _v(
                "unit-release",
                unit.id,
                f"leaves for {st.id} at {_t(mv.start_s)}, released at {_t(released)} ({previous})",
            )
        place, released, previous = cell, st.dissolve_s, f"{st.id} dissolves"


# -------------------------------------------------------------------- rule 5


def _match_transports(ctx: _Context, legs: list[_Leg]) -> tuple[dict[int, int], list[int]]:
    """Pair needed legs with transports of the same assembly: {leg: transport}, unpaired."""
    by_asm: dict[str, list[int]] = defaultdict(list)
    for i, tr in enumerate(ctx.schedule.transports):
        by_asm[tr.assembly].append(i)
    used: set[int] = set()
    pairs: dict[int, int] = {}
    for li, leg in enumerate(legs):
        lo, hi = leg.before.end, leg.after.start

        def score(ti: int, leg: _Leg = leg, lo: float = lo, hi: float = hi) -> tuple:
            tr = ctx.schedule.transports[ti]
            cells = (tuple(tr.from_cell), tuple(tr.to_cell)) == (leg.from_cell, leg.to_cell)
            inside = not ctx.before(tr.start_s, lo) and not ctx.before(hi, tr.end_s)
            return (not cells, not inside, abs(tr.start_s - lo))

        free = [ti for ti in by_asm.get(leg.before.assembly.id, []) if ti not in used]
        if free:
            best = min(free, key=score)
            pairs[li] = best
            used.add(best)
    unpaired = [i for i in range(len(ctx.schedule.transports)) if i not in used]
    return pairs, unpaired


def _transporter(ctx: _Context, tr: PlannedTransport) -> EquipmentUnit | None:
    """The transport's unit if it exists and is a transporter."""
    unit = ctx.units.get(tr.transporter)
    etype = None if unit is None else ctx.equipment_types.get(unit.equipment_type)
    return unit if etype is not None and etype.is_transporter else None


def _transport_name(tr: PlannedTransport) -> str:
    return f"{tr.assembly} {list(tr.from_cell)}->{list(tr.to_cell)} at {tr.start_s:g}"


def _gaps(ctx: _Context) -> list[tuple[_Op, _Op]]:
    """Every pair of consecutive operations of an assembly, both on known stations."""
    out = []
    for ops in ctx.ops_by_assembly().values():
        for a, b in pairwise(ops):
            if a.station is not None and b.station is not None:
                out.append((a, b))
    return out


def _chains(
    ctx: _Context, legs: list[_Leg], pairs: dict[int, int], unpaired: list[int]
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
    ctx: _Context, before: _Op, after: _Op, chain: list[int], window: bool
) -> Iterator[ScheduleViolation]:
    """The rules of one chain of legs from `before`'s cell to `after`'s (module doc)."""
    transports = ctx.schedule.transports
    assert before.station is not None and after.station is not None
    src, dst = before.station.cell, after.station.cell
    first, last = transports[chain[0]], transports[chain[-1]]
    if tuple(first.from_cell) != src:
        yield _v(
            "transport-cells",
            _transport_name(first),
            f"the first leg must leave from {list(src)}, where {before.record.id} is",
        )
    for prev_i, next_i in pairwise(chain):
        p, n = transports[prev_i], transports[next_i]
        if tuple(n.from_cell) != tuple(p.to_cell):
            yield _v(
                "transport-chain",
                _transport_name(n),
                f"does not continue from {list(p.to_cell)}, where {_transport_name(p)} "
                "left the sub-assembly",
            )
        if ctx.before(n.start_s, p.end_s):
            yield _v(
                "transport-chain",
                _transport_name(n),
                f"starts at {_t(n.start_s)}, before {_transport_name(p)} ends at {_t(p.end_s)}",
            )
    if tuple(last.to_cell) != dst:
        yield _v(
            "transport-cells",
            _transport_name(last),
            f"the last leg must end at {list(dst)}, where {after.record.id} is",
        )
    for ti in chain:
        tr = transports[ti]
        if window and (ctx.before(tr.start_s, before.end) or ctx.before(after.start, tr.end_s)):
            yield _v(
                "transport-window",
                _transport_name(tr),
                f"[{tr.start_s:g}, {tr.end_s:g}] is not within "
                f"[{before.end:g}, {after.start:g}] between "
                f"{before.record.id} and {after.record.id}",
            )
        unit = _transporter(ctx, tr)
        if unit is not None:
            need = ctx.travel_s(tuple(tr.from_cell), tuple(tr.to_cell), ctx.unit_speed(unit) or 1.0)
            if ctx.differ(tr.end_s - tr.start_s, need):
                yield _v(
                    "transport-duration",
                    _transport_name(tr),
                    f"takes {_t(tr.end_s - tr.start_s)}, {unit.id} needs {_t(need)}",
                )


def check_transports(ctx: _Context) -> Iterator[ScheduleViolation]:
    legs, overlapping = ctx.legs()
    pairs, unpaired = _match_transports(ctx, legs)
    leg_chains, trips, unpaired = _chains(ctx, legs, pairs, unpaired)
    for li, leg in enumerate(legs):
        if li not in pairs:
            yield _v(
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
        if (tuple(tr.from_cell), tuple(tr.to_cell)) != (leg.from_cell, leg.to_cell):
            yield _v(
                "transport-cells",
                name,
                f"the assembly goes {list(leg.from_cell)} -> {list(leg.to_cell)}",
            )
        if li not in overlapping and (
            ctx.before(tr.start_s, leg.before.end) or ctx.before(leg.after.start, tr.end_s)
        ):
            yield _v(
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
                yield _v(
                    "transport-duration",
                    name,
                    f"takes {_t(tr.end_s - tr.start_s)}, {unit.id} needs {_t(need)}",
                )
    if trips:
        ops = {op.record.id: op for op in ctx.ops}
        for (before_id, after_id), chain in trips.items():
            yield from _check_chain(ctx, ops[before_id], ops[after_id], chain, True)
    for ti in unpaired:
        tr = ctx.schedule.transports[ti]
        yield _v("transport-extra", _transport_name(tr), "no change of cell needs it")


def check_transporter_kind(ctx: _Context) -> Iterator[ScheduleViolation]:
    for tr in ctx.schedule.transports:
        unit = ctx.units.get(tr.transporter)
        if unit is None:
            yield _v("unit-unknown", _transport_name(tr), f"no unit {tr.transporter!r}")
        elif _transporter(ctx, tr) is None:
            yield _v(
                "transporter-kind",
                _transport_name(tr),
                f"{unit.id} ({unit.equipment_type}) is not a transporter",
            )


def check_transporters(ctx: _Context) -> Iterator[ScheduleViolation]:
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
                yield _v(
                    "transporter-overlap",
                    unit_id,
                    f"carries {_transport_name(a)} and {_transport_name(b)} at once",
                )
        place, free_at, previous = unit.location, 0.0, "its starting cell"
        for i, tr in enumerate(trips):
            need = free_at + ctx.travel_s(place, tuple(tr.from_cell), speed)
            if i not in clashing and (i - 1) not in clashing and ctx.before(tr.start_s, need):
                yield _v(
                    "transporter-empty-travel",
                    unit_id,
                    f"picks up "
                    f"{_transport_name(tr)}, but can reach {list(tr.from_cell)} from "
                    f"{list(place)} ({previous}) only at {_t(need)}",
                )
            place, free_at, previous = tuple(tr.to_cell), tr.end_s, "its last drop-off"


_CHECKS: tuple[Check, ...] = (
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


# ----------------------------------------------------------------------- CLI piece


def run_check_schedule(case_dir: Path, schedule_path: Path) -> int:
    """`lmas check-schedule CASE_DIR SCHEDULE.json`: print the verdict, 0 if valid else 1."""
    case_dir, schedule_path = Path(case_dir), Path(schedule_path)
    problems = _input_violations(case_dir)
    if problems:
        print(f"✗ the case in {case_dir} is not valid input:")
        for line in problems:
            print(f"  {line}")
        return 1
    try:
        case = Case.from_json_files(read_json_files(case_dir), name=case_dir.name)
        schedule = Schedule.read(schedule_path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"✗ cannot read the case or the schedule: {exc}")
        return 1
    violations = check_schedule(case, schedule)
    if not violations:
        print(f"✓ valid: {len(schedule.operations)} operations, makespan {schedule.makespan_s:g} s")
        return 0
    for v in violations:
        print(str(v))
    print(f"✗ {len(violations)} violation(s)")
    return 1


def _input_violations(case_dir: Path) -> list[str]:
    """The input validation's findings, when that module is available (empty: valid)."""
    try:
        from lmas_kg.knowledge.validation import validate_case_dir
    except ImportError:
        return []
    try:
        result = validate_case_dir(case_dir)
    except Exception as exc:  # an InvalidInput-like exception carries its violations
        items = getattr(exc, "violations", None)
        if items is None:
            raise
        return [str(item) for item in items]
    if result is None or getattr(result, "conforms", None) is True:
        return []
    items = getattr(result, "violations", result)
    return [str(item) for item in items]
