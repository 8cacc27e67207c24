"""What every rule reads: the case and the schedule, indexed once, with the tolerance.

When one fault would make several rules fire, the derived ones are skipped: a duplicate
or unknown operation is left out of every other rule (`CheckContext.ops` holds each known
operation's first record only), an operation on an unknown station out of the station
rules, two overlapping operations of an assembly out of the transport window rule,
overlapping transports out of the empty-travel rule.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import combinations, pairwise

from lmas_kg.knowledge.case import (
    AssemblyInstance,
    Case,
    Cell,
    CustomerOrder,
    EquipmentType,
    EquipmentUnit,
    StationType,
)
from lmas_kg.planning.checker.rules import ScheduleViolation
from lmas_kg.planning.geometry import travel_s
from lmas_kg.planning.schedule import PlannedMove, PlannedOperation, PlannedStation, Schedule


@dataclass
class ScheduledOp:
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
class Leg:
    """A change of cell between two consecutive operations of an assembly."""

    before: ScheduledOp
    after: ScheduledOp

    @property
    def from_cell(self) -> Cell:
        assert self.before.station is not None
        return self.before.station.cell

    @property
    def to_cell(self) -> Cell:
        assert self.after.station is not None
        return self.after.station.cell


@dataclass
class CheckContext:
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
    ops: list[ScheduledOp] = field(init=False)
    moves: dict[tuple[str, str], PlannedMove] = field(init=False)
    # the operations grouped once, each group in time order (start, then end)
    ops_by_assembly: dict[str, list[ScheduledOp]] = field(init=False)
    ops_by_station: dict[str, list[ScheduledOp]] = field(init=False)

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
            self.ops.append(ScheduledOp(rec, inst, op_type, self.stations.get(rec.station)))
        self.moves = {}
        for mv in schedule.equipment_moves:
            station = self.stations.get(mv.station)
            if station is not None and mv.equipment in station.equipment:
                self.moves.setdefault((mv.station, mv.equipment), mv)
        self.ops_by_assembly = _in_time_order(self.ops, lambda op: op.assembly.id)
        self.ops_by_station = _in_time_order(
            self.ops, lambda op: None if op.station is None else op.station.id
        )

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

    def overlaps(
        self, groups: dict[str, list[ScheduledOp]], rule: str
    ) -> Iterator[ScheduleViolation]:
        """`rule` broken by every two operations of one group (an assembly's, a station's)
        whose intervals overlap."""
        for key, ops in groups.items():
            for a, b in combinations(ops, 2):
                if self.overlap(a.start, a.end, b.start, b.end):
                    yield ScheduleViolation(
                        rule,
                        key,
                        f"{a.record.id} [{a.start:g}, {a.end:g}] "
                        f"overlaps {b.record.id} [{b.start:g}, {b.end:g}]",
                    )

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
        return travel_s(a, b, speed_m_s, self.case.shop_floor.cell_size_m)

    def unit_speed(self, unit: EquipmentUnit) -> float | None:
        et = self.equipment_types.get(unit.equipment_type)
        return None if et is None else et.speed_m_s

    def legs(self) -> tuple[list[Leg], set[int]]:
        """The needed transports, and the ids of legs whose two operations overlap."""
        legs: list[Leg] = []
        overlapping: set[int] = set()
        for ops in self.ops_by_assembly.values():
            for a, b in pairwise(ops):
                if a.station is None or b.station is None or a.station.cell == b.station.cell:
                    continue
                legs.append(Leg(a, b))
                if self.before(b.start, a.end):
                    overlapping.add(len(legs) - 1)
        return legs, overlapping


Check = Callable[[CheckContext], Iterator[ScheduleViolation]]


def _in_time_order(
    ops: list[ScheduledOp], key: Callable[[ScheduledOp], str | None]
) -> dict[str, list[ScheduledOp]]:
    """The operations grouped by `key` (None: in no group), each group by start, then end."""
    out: dict[str, list[ScheduledOp]] = defaultdict(list)
    for op in ops:
        group = key(op)
        if group is not None:
            out[group].append(op)
    for group_ops in out.values():
        group_ops.sort(key=lambda o: (o.start, o.end))
    return dict(out)
