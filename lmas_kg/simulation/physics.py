"""The physical side of the shop floor: motion, setups, processing, transport.

The holons command activities; the world lets the simulated time pass (the planned
duration, or a noisy one) and reports completion on the bus. It also keeps its own
account of what physically happened (where each thing is, what runs, when each activity
started and ended): the run record's `executed` schedule, and the simulation's view the
graph's snapshot is compared with.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lmas_kg.holons.bus import (
    EmptyTravelDone,
    MoveArrived,
    ProcessingDone,
    SetupDone,
    TransportDone,
)
from lmas_kg.holons.context import LocalSchedules
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.simulation.clock import Clock, Timer
from lmas_kg.simulation.noise import NoiseModel

SNAP_S = 1e-6


def cell_of(cell_iri: str) -> tuple[int, int]:
    r, c = cell_iri.rsplit("/", 1)[-1].split("_")
    return int(r), int(c)


@dataclass
class StationRecord:
    members: list[str] = field(default_factory=list)
    first_arrival: float | None = None
    setup_start: float | None = None
    ready: float | None = None
    dissolve: float | None = None


class World:
    def __init__(self, clock: Clock, case: Case, noise: NoiseModel | None = None) -> None:
        self.clock = clock
        self.case = case
        self.noise = noise
        self.publish = None  # set by bind()
        self.local: LocalSchedules | None = None
        self.where: dict[str, str] = {}  # unit or sub-assembly IRI -> cell IRI
        self.running: dict[str, tuple[Timer, float]] = {}  # op -> (completion timer, end)
        self.held: dict[str, float] = {}  # op -> remaining processing time while paused
        self.in_motion: set[str] = set()  # units and sub-assemblies on the way
        self.stations: dict[str, StationRecord] = {}
        self.moves: dict[str, list] = {}  # move -> [start, end or None while under way]
        self.transports: dict[str, list] = {}
        self.setting_up: set[str] = set()
        self._speed = {e.id: e.speed_m_s for e in case.equipment_types}
        self._type = {u.id: u.equipment_type for u in case.equipment}
        self.where = {
            ns.instance_iri("equipment", u.id): ns.cell_iri(*u.location) for u in case.equipment
        }

    def bind(self, local: LocalSchedules, publish) -> None:
        self.local = local
        self.publish = publish

    # -- durations -------------------------------------------------------------

    def _end(self, kind: str, key: str, planned_start: float, planned_end: float) -> float:
        now = self.clock.now
        nominal = max(0.0, planned_end - planned_start)
        d = nominal if self.noise is None else self.noise.duration(kind, key, nominal)
        end = now + d
        return planned_end if abs(end - planned_end) < SNAP_S else end

    # -- activities the holons start -------------------------------------------

    def process(self, op: str) -> None:
        o = self.local.ops[op]
        self.where[o.sub] = o.cell  # an assembly is started at its first station
        end = self._end("processing", o.id, o.start, o.end)
        self.running[op] = (self.clock.at(end, self._processed, op), end)

    def _processed(self, op: str) -> None:
        self.running.pop(op, None)
        self.publish(ProcessingDone(op))

    def hold(self, op: str) -> bool:
        """Suspend a running operation (pause); False if it is not running."""
        if op not in self.running:
            return False
        timer, end = self.running.pop(op)
        timer.cancel()
        self.held[op] = max(0.0, end - self.clock.now)
        return True

    def release(self, op: str) -> bool:
        if op not in self.held:
            return False
        end = self.clock.now + self.held.pop(op)
        self.running[op] = (self.clock.at(end, self._processed, op), end)
        return True

    def setup(self, station: str) -> None:
        st = self.local.stations[station]
        rec = self.stations.setdefault(station, StationRecord())
        rec.setup_start = self.clock.now
        self.setting_up.add(station)
        end = self._end("setup", st.id, st.setup_start, st.ready)
        self.clock.at(end, self._setup_done, station)

    def _setup_done(self, station: str) -> None:
        self.setting_up.discard(station)
        self.stations[station].ready = self.clock.now
        self.publish(SetupDone(station))

    def dissolve(self, station: str) -> None:
        self.stations.setdefault(station, StationRecord()).dissolve = self.clock.now

    def move(self, move: str) -> None:
        m = self.local.moves[move]
        self.moves[move] = [self.clock.now, None]
        self.where.pop(m.unit, None)
        self.in_motion.add(m.unit)
        end = self._end("move", move.rsplit("/", 1)[-1], m.start, m.end)
        self.clock.at(end, self.publish, MoveArrived(m.unit, move))

    def arrived(self, move: str) -> None:
        m = self.local.moves[move]
        now = self.clock.now
        self.moves.setdefault(move, [now, now])[1] = now
        self.in_motion.discard(m.unit)
        self.where[m.unit] = m.to_cell
        rec = self.stations.setdefault(m.station, StationRecord())
        rec.members.append(m.unit)
        if rec.first_arrival is None:
            rec.first_arrival = now

    def transport(self, transport: str) -> None:
        t = self.local.transports[transport]
        self.transports[transport] = [self.clock.now, None]
        for thing in (t.unit, t.sub):
            self.where.pop(thing, None)
            self.in_motion.add(thing)
        end = self._end("transport", transport.rsplit("/", 1)[-1], t.start, t.end)
        self.clock.at(end, self._transported, transport)

    def _transported(self, transport: str) -> None:
        t = self.local.transports[transport]
        self.transports[transport][1] = self.clock.now
        for thing in (t.unit, t.sub):
            self.in_motion.discard(thing)
            self.where[thing] = t.to_cell
        self.publish(TransportDone(transport))

    def travel_empty(self, unit: str, from_cell: str | None, to_cell: str) -> None:
        uid = unit.rsplit("/", 1)[-1]
        speed = self._speed.get(self._type.get(uid, ""), 1.0) or 1.0
        a, b = cell_of(from_cell) if from_cell else cell_of(to_cell), cell_of(to_cell)
        travel = self.case.shop_floor.distance_m(a, b) / speed
        self.where.pop(unit, None)
        self.in_motion.add(unit)
        self.clock.after(travel, self._travelled, unit, to_cell)

    def _travelled(self, unit: str, cell: str) -> None:
        self.in_motion.discard(unit)
        self.where[unit] = cell
        self.publish(EmptyTravelDone(unit, cell))
