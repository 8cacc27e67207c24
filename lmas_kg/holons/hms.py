"""HMS holon: the snapshot of every holon's state and data, from the graph alone (R48),
and the operator services (R35, R37, thesis figures 36 and 45): order holons (one per
assembly, each acting on its own route; `order_holons` lists a customer order's) pause,
unpause, replan and update_schedule; station holons pause, unpause, resetup, replan and
update_schedule; equipment holons abort (carried out by the disruption layer, see
`lmas_kg.service.execution`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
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


# -- services (R35, R37) ---------------------------------------------------------


@dataclass(frozen=True)
class HolonCommand:
    """An operator service: the state it moves the holon to and the states it accepts it in
    (None: any state the state model lets go to `to`)."""

    to: str
    accepted_in: tuple[str, ...] | None


#: holon kind -> its operator services; the one table the guard, the services' transitions
#: and `holon_allows` read. A station's unpause goes to IN_PROCESS instead when it holds an
#: operation (the state model allows both from PAUSED).
COMMANDS: dict[str, dict[str, HolonCommand]] = {
    "order": {
        "pause": HolonCommand("PAUSED", ("IN_PROCESS",)),
        "unpause": HolonCommand("IN_PROCESS", ("PAUSED",)),
        "replan": HolonCommand("IN_REPLAN", None),
        "update_schedule": HolonCommand("PLANNED", ("IN_REPLAN",)),
    },
    "station": {
        "pause": HolonCommand("PAUSED", ("IDLE", "IN_PROCESS")),
        "unpause": HolonCommand("IDLE", ("PAUSED",)),
        "resetup": HolonCommand("IN_SETUP", ("IN_REPLAN",)),
        "replan": HolonCommand("IN_REPLAN", ("IDLE",)),
        "update_schedule": HolonCommand("IDLE", ("IN_REPLAN",)),
    },
    "equipment": {
        "abort": HolonCommand("FAILURE", ("IN_MOTION", "SETUP", "IN_PROCESS")),
    },
}
#: the HOLLONTO class's local name -> the holon kind of `COMMANDS` and `state_iri`
KIND_OF_CLASS = {
    "OrderHolon": "order",
    "StationHolon": "station",
    "AssemblyEquipmentHolon": "equipment",
}


class CommandRefused(RuntimeError):
    """The holon's state does not allow the command now; nothing was changed."""

    def __init__(self, holon_id: str, state: str | None, allowed: list[str]) -> None:
        super().__init__(f"{holon_id} is {state or 'without a state'}: allowed now: "
                         + (", ".join(allowed) or "none"))  # fmt: skip
        self.state = state
        self.allowed = allowed


def _model_allows(store: KnowledgeStore, kind: str, state: str) -> set[str]:
    """The states the state model lets `state` go to (`allowed_transitions.rq`)."""
    query = render("allowed_transitions", **{"from": iri(state_iri(kind, state))})
    return {state_name(bound(r, "to")) for r in store.select(query)}


def state_allows(store: KnowledgeStore, kind: str, state: str | None) -> list[str]:
    """The services a holon of `kind` in `state` accepts as far as its state goes: the
    guard of `transition.rq` asked ahead (the accepted states, and
    `hol:allowsTransitionTo` in the ontology graph)."""
    commands = COMMANDS.get(kind, {})
    if state is None or not commands:
        return []
    allowed = _model_allows(store, kind, state)
    return [
        name
        for name, command in commands.items()
        if command.to in allowed and (command.accepted_in is None or state in command.accepted_in)
    ]


def command_table(store: KnowledgeStore) -> dict[str, dict[str, list[str]]]:
    """HOLLONTO class -> state -> the services its state allows (`state_allows`), for
    every state some service of the kind is accepted in."""
    table: dict[str, dict[str, list[str]]] = {}
    for cls, kind in KIND_OF_CLASS.items():
        states = _model_states(store, kind)
        table[cls] = {s: names for s in states if (names := state_allows(store, kind, s))}
    return table


def _model_states(store: KnowledgeStore, kind: str) -> list[str]:
    rows = store.select(render("model_states", state=iri(state_iri(kind, "INIT"))))
    return sorted({state_name(bound(r, "other")) for r in rows})


def _holds_paused_order(system: HolonSystem, station_holon: str) -> bool:
    paused = state_iri("order", "PAUSED")
    return any(
        system.writer.current.get(system.local.ops[op].order_holon) == paused
        for op in _station_ops(system.world.held, system, station_holon)
    )


def _station_ops(ops: Iterable[str], system: HolonSystem, station_holon: str) -> list[str]:
    return [op for op in list(ops) if system.local.ops[op].station_holon == station_holon]


def holon_allows(system: HolonSystem, kind: str, holon: str, state: str | None) -> list[str]:
    """The services holon `holon` accepts now: `state_allows`, and for a station what an
    operator command holds: only the operator's pause is unpaused (not a station its
    order holon paused, nor one holding a paused order's operation), only the operator's
    replan is ended with resetup or update_schedule (not a reorganisation's)."""
    names = state_allows(system.store, kind, state)
    if kind != "station":
        return names
    hold = system.operator_holds.get(holon)

    def accepted(name: str) -> bool:
        if name == "unpause":
            return hold == "pause" and not _holds_paused_order(system, holon)
        if name in ("resetup", "update_schedule"):
            return hold == "replan"
        return True

    return [n for n in names if accepted(n)]


def _fire_command(system: HolonSystem, kind: str, holon: str, name: str) -> None:
    """The transition of operator service `name` of a `kind` holon, as `COMMANDS` says it
    (expected in its first accepted state)."""
    command = COMMANDS[kind][name]
    expected = None if command.accepted_in is None else command.accepted_in[0]
    system.fire(holon, kind, command.to, f"{name}(): operator", expected=expected)


def order_holons(system: HolonSystem, order_id: str) -> list[str]:
    """The IRIs of the order holons of customer order `order_id`, one per assembly (its
    individual order route), read from the execution graph (none before the holons
    exist, nor for an unknown order)."""
    rows = system.select("order_holons", order=iri(ns.instance_iri("order", order_id)))
    return [bound(r, "holon") for r in rows]


#: a customer order's state from its order holons' (one per assembly), the first that
#: applies: CANCELLED when all are; then, the cancelled ones left out: DONE when all are;
#: else FAILURE, IN_PROCESS, PAUSED, IN_REPLAN when any is; else IN_PROCESS when some are
#: DONE (begun); else the least advanced of the rest
_ORDER_STATE_PRECEDENCE = ("FAILURE", "IN_PROCESS", "PAUSED", "IN_REPLAN")
_ORDER_STATE_START = ("INIT", "PLANNABLE", "PLANNED")


def order_state(states: Iterable[str | None]) -> str | None:
    """The state of a customer order derived from its order holons' `states` (None: none
    has a state yet)."""
    have = [s for s in states if s is not None]
    if not have:
        return None
    if all(s == "CANCELLED" for s in have):
        return "CANCELLED"
    have = [s for s in have if s != "CANCELLED"]  # done without its cancelled assemblies
    if all(s == "DONE" for s in have):
        return "DONE"
    for state in _ORDER_STATE_PRECEDENCE:
        if state in have:
            return state
    if "DONE" in have:
        return "IN_PROCESS"
    return next((s for s in _ORDER_STATE_START if s in have), have[0])


def _order_holon(system: HolonSystem, assembly_id: str) -> tuple[str, str]:
    """The order holon of assembly `assembly_id` (what it controls) and the assembly."""
    assembly = ns.instance_iri("assembly", assembly_id)
    for holon, a in system.local.assembly_of_holon.items():
        if a == assembly:
            return holon, assembly
    raise KeyError(f"no order holon for assembly {assembly_id!r}")


def _running_ops(system: HolonSystem, assembly: str) -> list[str]:
    return [op for op in list(system.world.running) if system.local.ops[op].assembly == assembly]


def _sub_holon(system: HolonSystem, assembly: str) -> str:
    local = system.local
    return local.ops[local.assembly_ops[assembly][0]].sub_holon


def pause(system: HolonSystem, assembly_id: str) -> None:
    """pause(): the order holon of assembly `assembly_id` holds; its running operation is
    suspended (station PAUSED), its waiting sub-assembly PAUSED; nothing new starts on its
    route until `unpause`. The order's other assemblies go on."""
    holon, assembly = _order_holon(system, assembly_id)
    _fire_command(system, "order", holon, "pause")
    for op in _running_ops(system, assembly):
        o = system.local.ops[op]
        _hold_operation(system, op, f"pause(): {o.id}")
    sub = _sub_holon(system, assembly)
    if system.writer.current.get(sub) == state_iri("sub-assembly", "IDLE"):
        system.fire(sub, "sub-assembly", "PAUSED", "pause(): operator", expected="IDLE")


def unpause(system: HolonSystem, assembly_id: str) -> None:
    """unpause(): the route goes on; its suspended operation resumes, but one on a station
    the operator paused (it waits for the station's unpause)."""
    holon, assembly = _order_holon(system, assembly_id)
    sub = _sub_holon(system, assembly)
    if system.writer.current.get(sub) == state_iri("sub-assembly", "PAUSED"):
        system.fire(sub, "sub-assembly", "IDLE", "unpause(): operator", expected="PAUSED")
    for op in list(system.world.held):
        o = system.local.ops[op]
        if o.assembly == assembly and system.operator_holds.get(o.station_holon) != "pause":
            _release_operation(system, op, f"unpause(): {o.id}")
    _fire_command(system, "order", holon, "unpause")


def _hold_operation(system: HolonSystem, op: str, cause: str) -> None:
    """The running operation `op` is suspended: its station PAUSED, its processing clock
    stopped (the world keeps the processing time left)."""
    o = system.local.ops[op]
    system.fire(o.station_holon, "station", "PAUSED", cause, expected="IN_PROCESS")
    system.world.hold(op)


def _release_operation(system: HolonSystem, op: str, cause: str) -> None:
    o = system.local.ops[op]
    system.fire(o.station_holon, "station", "IN_PROCESS", cause, expected="PAUSED")
    system.world.release(op)


def replan(system: HolonSystem, assembly_id: str) -> None:
    """replan(): the order holon of assembly `assembly_id` waits for an updated schedule
    (IN_REPLAN); its running operation finishes, nothing new starts on its route."""
    holon, _ = _order_holon(system, assembly_id)
    _fire_command(system, "order", holon, "replan")


def update_schedule(system: HolonSystem, assembly_id: str) -> None:
    """update_schedule(): the order holon of assembly `assembly_id` has its schedule again
    (PLANNED) and resumes. The holons read their part of the plan in force from the plan
    graph as they go, so this re-sends nothing: a reorganisation replaces that graph first."""
    holon, _ = _order_holon(system, assembly_id)
    _fire_command(system, "order", holon, "update_schedule")


# -- station services (R35, R37) -----------------------------------------------------


def _station_holon(system: HolonSystem, station_id: str) -> tuple[str, str]:
    station = ns.instance_iri("station", station_id)
    st = system.local.stations.get(station)
    if st is None:
        raise KeyError(f"no station holon for {station_id!r}")
    return st.holon, station


def pause_station(system: HolonSystem, station_id: str) -> None:
    """pause(): nothing new starts on the station (its operations need it IDLE); the
    operation it runs is suspended, as an order holon's pause suspends it."""
    holon, _ = _station_holon(system, station_id)
    running = _station_ops(system.world.running, system, holon)
    if running:
        for op in running:
            _hold_operation(system, op, f"pause(): operator, {system.local.ops[op].id}")
    else:
        _fire_command(system, "station", holon, "pause")
    system.operator_holds[holon] = "pause"


def unpause_station(system: HolonSystem, station_id: str) -> None:
    """unpause(): the suspended operation resumes (IN_PROCESS), or the station is IDLE."""
    holon, _ = _station_holon(system, station_id)
    held = _station_ops(system.world.held, system, holon)
    if held:
        for op in held:
            _release_operation(system, op, f"unpause(): operator, {system.local.ops[op].id}")
    else:
        _fire_command(system, "station", holon, "unpause")
    system.operator_holds.pop(holon, None)


def replan_station(system: HolonSystem, station_id: str) -> None:
    """replan(): the station waits for a schedule (IN_REPLAN): nothing new starts on it
    until `update_schedule` or `resetup`. The state model lets only a station without a
    running operation go IN_REPLAN, so it is accepted when the station is IDLE."""
    holon, _ = _station_holon(system, station_id)
    _fire_command(system, "station", holon, "replan")
    system.operator_holds[holon] = "replan"


def resetup_station(system: HolonSystem, station_id: str) -> None:
    """resetup(): the station sets up again (IN_SETUP, its setup time, then IDLE); its
    units stay in it (SETUP)."""
    holon, station = _station_holon(system, station_id)
    _fire_command(system, "station", holon, "resetup")
    system.operator_holds.pop(holon, None)
    system.world.resetup(station)


def update_station_schedule(system: HolonSystem, station_id: str) -> None:
    """update_schedule(): the station has its schedule again and is IDLE; as for an order,
    its part of the plan in force is read from the plan graph, nothing is re-sent."""
    holon, _ = _station_holon(system, station_id)
    _fire_command(system, "station", holon, "update_schedule")
    system.operator_holds.pop(holon, None)


#: kind -> service -> what carries it out on the holon system (the controlled thing's id);
#: an equipment unit's abort is the disruption layer's (a failure of the unit)
ACTIONS: dict[str, dict[str, Callable[[HolonSystem, str], None]]] = {
    "order": {
        "pause": pause,
        "unpause": unpause,
        "replan": replan,
        "update_schedule": update_schedule,
    },
    "station": {
        "pause": pause_station,
        "unpause": unpause_station,
        "resetup": resetup_station,
        "replan": replan_station,
        "update_schedule": update_station_schedule,
    },
}
