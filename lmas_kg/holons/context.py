"""What every rule module shares: the store, the bus, the clock, the physical world, the
transition writer and the local schedules the broker handed out.

The local schedules are each holon's part of the plan in the graph's terms (IRIs of the
activity, its station, its holons): `LocalOperation`, `LocalStation`, `LocalMove`,
`LocalTransport`, unlike the schedule JSON's `lmas_kg.planning.schedule` entries (ids).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from lmas_kg.holons.bus import Event, MessageBus
from lmas_kg.holons.sparql import render
from lmas_kg.holons.transitions import Effect, TransitionWriter
from lmas_kg.knowledge.store import KnowledgeStore, Row


class PendingCall(Protocol):
    """A call the clock will make (lmas_kg.simulation.clock.Timer)."""

    @property
    def fn(self) -> Callable[..., Any]: ...
    @property
    def args(self) -> tuple[Any, ...]: ...


class Clock(Protocol):
    """The time the holons live in (lmas_kg.simulation.clock.Clock): the current time, a
    call at a later one, and cancelling pending calls."""

    now: float

    def at(self, t: float, fn: Callable[..., Any], *args: Any) -> Any: ...
    def cancel_where(self, matches: Callable[[PendingCall], bool]) -> int: ...


class PhysicalWorld(Protocol):
    """The physical side the holons command (lmas_kg.simulation.physics.World)."""

    @property
    def where(self) -> Mapping[str, str]: ...  # unit or sub-assembly IRI -> cell IRI
    @property
    def running(self) -> Mapping[str, object]: ...  # operations being processed
    @property
    def held(self) -> Mapping[str, float]: ...  # paused operations -> processing time left

    def process(self, op: str) -> None: ...
    def setup(self, station: str) -> None: ...
    def resetup(self, station: str) -> None: ...
    def dissolve(self, station: str) -> None: ...
    def move(self, move: str) -> None: ...
    def arrived(self, move: str) -> None: ...
    def transport(self, transport: str) -> None: ...
    def travel_empty(self, unit: str, from_cell: str | None, to_cell: str) -> None: ...
    def hold(self, op: str) -> bool: ...
    def release(self, op: str) -> bool: ...


@dataclass
class LocalOperation:
    iri: str
    id: str
    station: str
    station_holon: str
    cell: str
    assembly: str
    sub: str
    sub_holon: str
    order: str
    order_holon: str
    start: float
    end: float


@dataclass
class LocalStation:
    iri: str
    id: str
    holon: str
    cell: str
    setup_start: float
    ready: float
    dissolve: float
    members: list[str] = field(default_factory=list)  # unit IRIs
    member_holons: list[str] = field(default_factory=list)
    moves: list[str] = field(default_factory=list)
    ops: list[str] = field(default_factory=list)


@dataclass
class LocalMove:
    iri: str
    unit: str
    unit_holon: str
    station: str
    from_cell: str
    to_cell: str
    start: float
    end: float


@dataclass
class LocalTransport:
    iri: str
    unit: str
    unit_holon: str
    sub: str
    sub_holon: str
    assembly: str
    from_cell: str
    to_cell: str
    start: float
    end: float


@dataclass
class LocalSchedules:
    """The broker's distribution of the plan: each holon's own part of it (figure 39)."""

    ops: dict[str, LocalOperation] = field(default_factory=dict)
    stations: dict[str, LocalStation] = field(default_factory=dict)
    moves: dict[str, LocalMove] = field(default_factory=dict)
    transports: dict[str, LocalTransport] = field(default_factory=dict)
    assembly_ops: dict[str, list[str]] = field(default_factory=dict)
    unit_moves: dict[str, list[str]] = field(default_factory=dict)
    unit_transports: dict[str, list[str]] = field(default_factory=dict)
    sub_transports: dict[str, list[str]] = field(default_factory=dict)
    unit_holon: dict[str, str] = field(default_factory=dict)
    holon_unit: dict[str, str] = field(default_factory=dict)
    station_of_holon: dict[str, str] = field(default_factory=dict)
    assembly_of_holon: dict[str, str] = field(default_factory=dict)  # order holon -> assembly
    sub_of_holon: dict[str, str] = field(default_factory=dict)
    assembly_of_sub: dict[str, str] = field(default_factory=dict)


class HolonSystem:
    def __init__(self, store: KnowledgeStore, clock: Clock, world: PhysicalWorld) -> None:
        self.store = store
        self.clock = clock
        self.world = world
        self.bus = MessageBus()
        self.writer = TransitionWriter(store, self.bus, lambda: clock.now)
        self.local = LocalSchedules()
        self.started: set[str] = set()  # activities whose start was written
        self.waiting_arrivals: dict[str, list[str]] = {}  # cell -> moves waiting to enter it
        self.queries = 0
        self.running = False  # the simulation is RUNNING (after its start event)
        self.participants: dict[str, list[tuple[str, str]]] = {}  # op -> (holon, role)
        # stations where no new operation may start: a failure is pending on them (SA21:
        # the running operation finishes, nothing else starts) - see lmas_kg.disruption
        self.held_stations: set[str] = set()
        # station holons an operator command holds: "pause" (PAUSED) or "replan" (IN_REPLAN)
        # - lmas_kg.holons.hms; only the operator releases them
        self.operator_holds: dict[str, str] = {}

    @property
    def now(self) -> float:
        return self.clock.now

    def select(self, name: str, **params: str) -> list[Row]:
        self.queries += 1
        return self.store.select(render(name, **params))

    def ask(self, name: str, **params: str) -> bool:
        self.queries += 1
        return self.store.ask(render(name, **params))

    def update(self, name: str, **params: str) -> None:
        self.store.update(render(name, **params))

    def fire(
        self,
        holon: str,
        kind: str,
        to: str,
        cause: str,
        *,
        expected: str | None = None,
        effects: tuple[Effect, ...] | list[Effect] = (),
    ) -> str:
        return self.writer.fire(holon, kind, to, cause, expected=expected, effects=effects)

    def subscribe(self, event_type: type[Event], handler: Callable[[Any], None]) -> None:
        self.bus.subscribe(event_type, handler)
