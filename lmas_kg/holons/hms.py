"""HMS holon: the snapshot of every holon's state and data, from the graph alone (R48),
and the operator services on order holons (R35, thesis figure 45): pause, unpause,
replan and update_schedule."""

from __future__ import annotations

from dataclasses import dataclass

from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.sparql import render
from lmas_kg.holons.transitions import state_iri, state_name
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.query_files import bound, iri, value
from lmas_kg.knowledge.store import KnowledgeStore


@dataclass(frozen=True)
class HolonView:
    holon: str
    kind: str  # the HOLLONTO class's local name, e.g. "StationHolon"
    id: str
    controls: str | None
    state: str | None  # e.g. "IDLE"
    location: str | None  # cell IRI of the controlled thing, when known
    since_s: float | None  # time of its last transition


def snapshot(store: KnowledgeStore) -> dict[str, HolonView]:
    """Every holon of the execution graph by IRI, read with one SPARQL query."""
    out: dict[str, HolonView] = {}
    for r in store.select(render("snapshot")):
        holon = bound(r, "holon")
        state = value(r.get("state"))
        since = value(r.get("since"))
        out[holon] = HolonView(
            holon=holon,
            kind=bound(r, "class").rsplit("#", 1)[-1],
            id=bound(r, "id"),
            controls=value(r.get("controls")),
            state=None if state is None else state_name(state),
            location=value(r.get("location")),
            since_s=None if since is None else float(since),
        )
    return out


# -- services (R35) -------------------------------------------------------------


@dataclass(frozen=True)
class OrderCommand:
    """An operator service of an order holon: the state it moves the holon to and the one
    it expects it in (None: any state the state model lets go to `to`)."""

    to: str
    expected: str | None


#: the order holons' services, as `pause`, `unpause` and `replan` fire them
ORDER_COMMANDS = {
    "pause": OrderCommand("PAUSED", expected="IN_PROCESS"),
    "unpause": OrderCommand("IN_PROCESS", expected="PAUSED"),
    "replan": OrderCommand("IN_REPLAN", expected=None),
}


def allowed_commands(store: KnowledgeStore, state: str | None) -> list[str]:
    """The services an order holon in `state` (a state name) accepts now: the guard of
    `transition.rq` asked ahead (the expected state, and `hol:allowsTransitionTo` in the
    ontology graph)."""
    if state is None:
        return []
    query = render("allowed_transitions", **{"from": iri(state_iri("order", state))})
    allowed = {state_name(bound(r, "to")) for r in store.select(query)}
    return [
        name
        for name, command in ORDER_COMMANDS.items()
        if command.to in allowed and command.expected in (None, state)
    ]


def _fire_command(system: HolonSystem, holon: str, name: str, cause: str) -> None:
    command = ORDER_COMMANDS[name]
    system.fire(holon, "order", command.to, cause, expected=command.expected)


def _order_holon(system: HolonSystem, order_id: str) -> tuple[str, str]:
    order = ns.instance_iri("order", order_id)
    for holon, o in system.local.order_of_holon.items():
        if o == order:
            return holon, order
    raise KeyError(f"no order holon for {order_id!r}")


def _running_ops(system: HolonSystem, order: str) -> list[str]:
    return [op for op in list(system.world.running) if system.local.ops[op].order == order]


def _subs(system: HolonSystem, order: str) -> list[str]:
    local = system.local
    return [
        local.ops[local.assembly_ops[a][0]].sub_holon for a in local.order_assemblies.get(order, [])
    ]


def pause(system: HolonSystem, order_id: str) -> None:
    """pause(): the order holds; its running operations are suspended (station PAUSED), its
    waiting sub-assemblies PAUSED; nothing new starts until `unpause`."""
    holon, order = _order_holon(system, order_id)
    _fire_command(system, holon, "pause", "pause(): operator")
    for op in _running_ops(system, order):
        o = system.local.ops[op]
        system.fire(o.station_holon, "station", "PAUSED", f"pause(): {o.id}", expected="IN_PROCESS")
        system.world.hold(op)
    idle = state_iri("sub-assembly", "IDLE")
    for sub in _subs(system, order):
        if system.writer.current.get(sub) == idle:
            system.fire(sub, "sub-assembly", "PAUSED", "pause(): operator", expected="IDLE")


def unpause(system: HolonSystem, order_id: str) -> None:
    holon, order = _order_holon(system, order_id)
    paused = state_iri("sub-assembly", "PAUSED")
    for sub in _subs(system, order):
        if system.writer.current.get(sub) == paused:
            system.fire(sub, "sub-assembly", "IDLE", "unpause(): operator", expected="PAUSED")
    for op in list(system.world.held):
        o = system.local.ops[op]
        if o.order == order:
            system.fire(o.station_holon, "station", "IN_PROCESS", f"unpause(): {o.id}")
            system.world.release(op)
    _fire_command(system, holon, "unpause", "unpause(): operator")


def replan(system: HolonSystem, order_id: str) -> None:
    """replan(): the order waits for an updated schedule (IN_REPLAN); running operations
    finish, nothing new starts."""
    holon, _ = _order_holon(system, order_id)
    _fire_command(system, holon, "replan", "replan(): operator")


def update_schedule(system: HolonSystem, order_id: str) -> None:
    """update_schedule(): the order has its schedule again (PLANNED) and resumes. The plan
    in force stays the plan graph's; a reorganisation replaces that graph first."""
    holon, _ = _order_holon(system, order_id)
    system.fire(holon, "order", "PLANNED", "update_schedule(): operator", expected="IN_REPLAN")
