"""The physical side's own account of what happened on the floor, shared by every adapter
behind the holons' device port (`context.PhysicalWorld`): the built-in simulation
(`lmas_kg.simulation.physics.World`) and the VDA 5050 fleet (`lmas_kg.devices`).

Where each thing is, what runs or is held, when each station, move, transport and empty
trip started and ended: the run record's `executed` schedule and the disruption layer read
it, whichever adapter filled it. The adapters differ only in how an activity's end comes
about (a timer on the simulated clock, or a vehicle's report).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from lmas_kg.holons.bus import Event, ProcessingDone
from lmas_kg.holons.context import LocalSchedules
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.query_files import local_id

Span = tuple[float, float | None]  # an activity's start and end (None while under way)


def cell_of(cell_iri: str) -> tuple[int, int]:
    r, c = local_id(cell_iri).split("_")
    return int(r), int(c)


@dataclass
class EmptyTrip:
    """A transporter's trip with nothing on board, to the pick-up of its next transport."""

    unit: str  # IRI
    from_cell: tuple[int, int]
    to_cell: tuple[int, int]
    start: float
    end: float | None = None  # None while under way


@dataclass
class StationRecord:
    members: list[str] = field(default_factory=list)
    setup_start: float | None = None
    ready: float | None = None
    dissolve: float | None = None
    # the operator's resetups after the formation: (start, ready again; None while setting up)
    resetups: list[Span] = field(default_factory=list)


class FloorAccount(ABC):
    """The bookkeeping of a physical world; subclasses say how activities end."""

    def __init__(self, case: Case) -> None:
        self.case = case
        self._local: LocalSchedules | None = None  # set by bind()
        self._publish: Callable[[Event], None] | None = None
        # told of a unit failure the physical side saw itself (a vehicle's FATAL error, its
        # connection lost): (unit IRI, why); the disruption layer's switch mechanism holon
        # listens. The simulation's failures are injected by that layer instead.
        self.on_failure: Callable[[str, str], None] | None = None
        # op -> (what ends it: a timer or None, its expected end)
        self.running: dict[str, tuple[Any, float]] = {}
        self.held: dict[str, float] = {}  # op -> remaining processing time while paused
        self.in_motion: set[str] = set()  # units and sub-assemblies on the way
        self.stations: dict[str, StationRecord] = {}
        self.moves: dict[str, Span] = {}
        self.transports: dict[str, Span] = {}
        self.empty_trips: list[EmptyTrip] = []
        self.setting_up: set[str] = set()
        self._speed = {e.id: e.speed_m_s for e in case.equipment_types}
        self._type = {u.id: u.equipment_type for u in case.equipment}
        # unit or sub-assembly IRI -> cell IRI
        self.where: dict[str, str] = {
            ns.instance_iri("equipment", u.id): ns.cell_iri(*u.location) for u in case.equipment
        }

    def add_units(self, case: Case) -> None:
        """Units of `case` the world does not know yet (added during the run): at their
        initial cells from now on."""
        self.case = case
        self._speed |= {e.id: e.speed_m_s for e in case.equipment_types}
        for u in case.equipment:
            if u.id not in self._type:
                self._type[u.id] = u.equipment_type
                self.where[ns.instance_iri("equipment", u.id)] = ns.cell_iri(*u.location)

    def bind(self, local: LocalSchedules, publish: Callable[[Event], None]) -> None:
        self._local = local
        self._publish = publish

    @property
    def local(self) -> LocalSchedules:
        """The holons' local schedules: what each activity commanded is."""
        if self._local is None:
            raise RuntimeError("the world is not bound to the holons yet (bind)")
        return self._local

    @property
    def publish(self) -> Callable[[Event], None]:
        """How the world reports on the holons' bus."""
        if self._publish is None:
            raise RuntimeError("the world is not bound to the holons yet (bind)")
        return self._publish

    def speed_of(self, unit: str) -> float:
        """The unit's travel speed in m/s (1 when its type gives none)."""
        return self._speed.get(self._type.get(local_id(unit), ""), 1.0) or 1.0

    # -- what both adapters record alike ---------------------------------------

    def dissolve(self, station: str) -> None:
        self.stations.setdefault(station, StationRecord()).dissolve = self.now

    def arrived(self, move: str) -> None:
        m = self.local.moves[move]
        now = self.now
        start = self.moves.get(move, (now, None))[0]
        self.moves[move] = (start, now)
        self.in_motion.discard(m.unit)
        self.where[m.unit] = m.to_cell
        self.stations.setdefault(m.station, StationRecord()).members.append(m.unit)

    def _processed(self, op: str) -> None:
        """An operation ended: it leaves `running` and the holons hear it."""
        self.running.pop(op, None)
        self.publish(ProcessingDone(op))

    # -- what each adapter does its own way ------------------------------------

    @property
    @abstractmethod
    def now(self) -> float: ...
    @abstractmethod
    def process(self, op: str) -> None: ...
    @abstractmethod
    def hold(self, op: str) -> bool: ...
    @abstractmethod
    def release(self, op: str) -> bool: ...
    @abstractmethod
    def setup(self, station: str) -> None: ...
    @abstractmethod
    def resetup(self, station: str) -> None: ...
    @abstractmethod
    def stop_setup(self, station: str) -> bool: ...
    @abstractmethod
    def move(self, move: str) -> None: ...
    @abstractmethod
    def halt_unit(self, unit: str) -> None: ...
    @abstractmethod
    def transport(self, transport: str) -> None: ...
    @abstractmethod
    def travel_empty(self, unit: str, from_cell: str | None, to_cell: str) -> None: ...
