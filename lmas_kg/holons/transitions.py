"""The single place that writes a state transition of a holon.

One SPARQL update per transition (`queries/holons/transition.rq`): it moves
`hol:hasState` and inserts the `hol:StateTransitionEvent`, guarded by the ontology's
`hol:allowsTransitionTo`, so an illegal transition changes nothing; the writer then reads
the event back and raises `IllegalTransition` if it is not there. A rule may attach
effects (further parameterised updates, e.g. the executed start of an operation) that run
in the same request, are guarded by the event's existence, and so apply only with it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import pyoxigraph as ox

from lmas_kg.holons.bus import MessageBus, StateChanged
from lmas_kg.holons.sparql import render
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.query_files import bound, dbl, integer, iri, text
from lmas_kg.knowledge.store import KnowledgeStore

#: holon kind -> the prefix of its states' local names in HOLLONTO
STATE_PREFIX = {
    "order": "Order",
    "station": "Station",
    "equipment": "Equipment",
    "sub-assembly": "SubAssembly",
    "part": "Part",
}

Effect = tuple[str, dict[str, str]]
_FROM_STATE = ns.HOL + "fromState"


def state_iri(kind: str, name: str) -> str:
    """`state_iri("station", "IDLE")` is `hol:Station_IDLE`."""
    return f"{ns.HOL}{STATE_PREFIX[kind]}_{name}"


def state_name(state: str) -> str:
    """`hol:Station_IDLE` -> `IDLE`."""
    return state.rsplit("#", 1)[-1].split("_", 1)[1]


class IllegalTransition(RuntimeError):
    """The ontology's state model does not allow the transition; nothing was written."""


class TransitionWriter:
    def __init__(self, store: KnowledgeStore, bus: MessageBus, now: Callable[[], float]):
        self.store = store
        self.bus = bus
        self.now = now
        self.count = 0
        self.current: dict[str, str] = {}  # holon -> state, as this writer last wrote it
        # sequence number -> wall time its write was applied (the store's `changed_at`), for
        # a live view's push latency
        self.committed_at: dict[int, float] = {}

    def _applied_from(self, event: str) -> list[str]:
        """The from-state of `event` if it was written: one triple-pattern lookup
        (`$event hol:fromState ?from` in the execution graph), not a query per transition."""
        objects = self.store.objects(event, _FROM_STATE, ns.EXECUTION_GRAPH)
        return [o.value for o in objects if isinstance(o, ox.NamedNode)]

    def fire(
        self,
        holon: str,
        kind: str,
        to: str,
        cause: str,
        *,
        expected: str | None = None,
        effects: Iterable[Effect] = (),
    ) -> str:
        """Move `holon` to state `to` (a state name, e.g. "IDLE"); return the event IRI."""
        seq = self.count + 1
        event = ns.instance_iri("event", str(seq))
        t = dbl(self.now())
        params = {
            "holon": iri(holon),
            "to": iri(state_iri(kind, to)),
            "event": iri(event),
            "t": t,
            "cause": text(cause),
            "seq": integer(seq),
        }
        if expected is not None:
            params["from"] = iri(state_iri(kind, expected))
        parts = [render("transition", **params)]
        for name, extra in effects:
            parts.append(render(name, event=iri(event), t=t, **extra))
        self.store.update("\n;\n".join(parts))
        committed_at = self.store.changed_at
        rows = self._applied_from(event)
        if not rows:
            current = self.store.select(render("holon_state", holon=iri(holon)))
            have = bound(current[0], "state") if current else "no state"
            raise IllegalTransition(
                f"{holon}: {have} -> {state_iri(kind, to)} is not allowed"
                + (f" (expected {expected})" if expected else "")
            )
        self.committed_at[seq] = committed_at
        self.count = seq
        from_state = rows[0]
        to_state = state_iri(kind, to)
        self.current[holon] = to_state
        self.bus.publish(StateChanged(holon, kind, from_state, to_state, self.now()))
        return event
