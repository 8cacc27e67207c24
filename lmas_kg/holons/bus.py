"""A small message bus (cosmicpython style): events are dispatched to handlers by type.

Handlers may publish further events while one is being handled; those are queued and
handled in order after it, so a cascade of reactions never recurses.
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Handler = Callable[[Any], None]


@dataclass(frozen=True)
class Event:
    """Base of everything the bus carries."""


@dataclass(frozen=True)
class StateChanged(Event):
    """A holon's state changed (written to the graph by `transitions.TransitionWriter`)."""

    holon: str
    kind: str  # order | station | equipment | sub-assembly | part
    from_state: str
    to_state: str
    at_s: float


@dataclass(frozen=True)
class PlannedTimeReached(Event):
    """The clock reached a planned time of a holon's local schedule."""

    what: str  # operation | move | transport | formation | dissolve
    subject: str  # the IRI of the planned activity or station


@dataclass(frozen=True)
class SimulationStarted(Event):
    at_s: float


@dataclass(frozen=True)
class MoveArrived(Event):
    unit: str
    move: str  # IRI of the planned move


@dataclass(frozen=True)
class SetupDone(Event):
    station: str


@dataclass(frozen=True)
class ProcessingDone(Event):
    operation: str


@dataclass(frozen=True)
class TransportDone(Event):
    transport: str


@dataclass(frozen=True)
class EmptyTravelDone(Event):
    transporter: str
    cell: str


class MessageBus:
    def __init__(self) -> None:
        self._handlers: dict[type[Event], list[Handler]] = defaultdict(list)
        self._queue: deque[Event] = deque()
        self._busy = False

    def subscribe(self, event_type: type[Event], handler: Handler, *, first: bool = False) -> None:
        """Handle `event_type` with `handler`, after those subscribed before (`first`: before
        them, e.g. to hold a station before the rules react to its operation's end)."""
        if first:
            self._handlers[event_type].insert(0, handler)
        else:
            self._handlers[event_type].append(handler)

    def publish(self, event: Event) -> None:
        self._queue.append(event)
        if self._busy:
            return
        self._busy = True
        try:
            while self._queue:
                current = self._queue.popleft()
                for handler in self._handlers.get(type(current), ()):
                    handler(current)
        finally:
            self._busy = False
            self._queue.clear()
