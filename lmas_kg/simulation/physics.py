"""The physical side of the shop floor: motion, setups, processing, transport.

The holons command activities; the world lets the simulated time pass (the planned
duration, or a noisy one) and reports completion on the bus. It also keeps its own
account of what physically happened (where each thing is, what runs, when each activity
started and ended): the run record's `executed` schedule, and the simulation's view the
graph's snapshot is compared with.
"""

from __future__ import annotations

from lmas_kg.holons.bus import (
    EmptyTravelDone,
    MoveArrived,
    SetupDone,
    TransportDone,
)
from lmas_kg.holons.floor_account import EmptyTrip, FloorAccount, Span, StationRecord, cell_of
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.query_files import local_id
from lmas_kg.simulation.clock import Clock
from lmas_kg.simulation.noise import NoiseModel

__all__ = ["SNAP_S", "EmptyTrip", "Span", "StationRecord", "World", "cell_of"]

SNAP_S = 1e-6


class World(FloorAccount):
    def __init__(self, clock: Clock, case: Case, noise: NoiseModel | None = None) -> None:
        super().__init__(case)
        self.clock = clock
        self.noise = noise

    @property
    def now(self) -> float:
        return self.clock.now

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

    def resetup(self, station: str) -> None:
        """The station sets up again (the operator's resetup): its setup time again. The
        formation's setup start and ready time stay; the resetup is recorded apart."""
        st = self.local.stations[station]
        rec = self.stations.setdefault(station, StationRecord())
        rec.resetups.append((self.clock.now, None))
        self.setting_up.add(station)
        end = self._end("setup", st.id, st.setup_start, st.ready)
        self.clock.at(end, self._resetup_done, station)

    def _resetup_done(self, station: str) -> None:
        self.setting_up.discard(station)
        rec = self.stations[station]
        rec.resetups[-1] = (rec.resetups[-1][0], self.clock.now)
        self.publish(SetupDone(station))

    def stop_setup(self, station: str) -> bool:
        """Stop the setup running at `station` (one of its units failed); False if none
        runs there."""
        if station not in self.setting_up:
            return False
        done = (self._setup_done, self._resetup_done)
        self.clock.cancel_where(lambda t: t.fn in done and t.args == (station,))
        self.setting_up.discard(station)
        return True

    def move(self, move: str) -> None:
        m = self.local.moves[move]
        self.moves[move] = (self.clock.now, None)
        self.where.pop(m.unit, None)
        self.in_motion.add(m.unit)
        end = self._end("move", local_id(move), m.start, m.end)
        self.clock.at(end, self.publish, MoveArrived(m.unit, move))

    def halt_unit(self, unit: str) -> None:
        """Unit `unit` breaks down on its way: its moves under way never arrive."""
        local = self.local
        arrivals = [
            (MoveArrived(unit, move),)
            for move, (_, end) in self.moves.items()
            if end is None and move in local.moves and local.moves[move].unit == unit
        ]
        publish = self.publish
        self.clock.cancel_where(lambda t: t.fn == publish and t.args in arrivals)
        self.in_motion.discard(unit)

    def transport(self, transport: str) -> None:
        t = self.local.transports[transport]
        self.transports[transport] = (self.clock.now, None)
        for thing in (t.unit, t.sub):
            self.where.pop(thing, None)
            self.in_motion.add(thing)
        end = self._end("transport", local_id(transport), t.start, t.end)
        self.clock.at(end, self._transported, transport)

    def _transported(self, transport: str) -> None:
        t = self.local.transports[transport]
        self.transports[transport] = (self.transports[transport][0], self.clock.now)
        for thing in (t.unit, t.sub):
            self.in_motion.discard(thing)
            self.where[thing] = t.to_cell
        self.publish(TransportDone(transport))

    def travel_empty(self, unit: str, from_cell: str | None, to_cell: str) -> None:
        speed = self.speed_of(unit)
        a, b = cell_of(from_cell) if from_cell else cell_of(to_cell), cell_of(to_cell)
        travel = self.case.shop_floor.distance_m(a, b) / speed
        self.where.pop(unit, None)
        self.in_motion.add(unit)
        self.empty_trips.append(EmptyTrip(unit, a, b, self.clock.now))
        self.clock.after(travel, self._travelled, unit, to_cell)

    def _travelled(self, unit: str, cell: str) -> None:
        trip = next(t for t in reversed(self.empty_trips) if t.unit == unit and t.end is None)
        trip.end = self.clock.now
        self.in_motion.discard(unit)
        self.where[unit] = cell
        self.publish(EmptyTravelDone(unit, cell))
