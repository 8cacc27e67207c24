"""Putting a new plan in force while the holons run (after a local fix or a reorganisation).

The plan graph names transports and equipment moves by their position in the schedule's
lists (`transport/3`); the execution graph, the physical world and the holons' memory of
what has begun refer to those IRIs. A new plan keeps the IRI of every activity it takes
over (found by its position in the old lists) and gives new activities fresh ones
(`transport/r2-5`), so nothing that has begun is mistaken for something new.

`put_in_force` then lets the broker hand out the new local schedules: station holons for
new stations (and holons for orders that arrived during the run, brought to their starting
states as at the start), the local schedules re-read from the graph, the planned wake-ups
of the old plan cancelled and those of the new plan registered (only for what has not
begun). `stored_iris` reads the IRIs of the plan in force back from the plan graph.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import pyoxigraph as ox

from lmas_kg.holons import broker
from lmas_kg.holons.bus import PlannedTimeReached
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.query_files import bound, dbl, iri, render_query, text
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import schedule_to_triples
from lmas_kg.planning.schedule import PlannedTransport, Schedule

STATION_INIT = state_iri("station", "INIT")
STATION_RESOLVED = state_iri("station", "RESOLVED")
# the starting steps of an order's holons: the broker's (holons/broker.py `configure`), and
# a part's "in place" (holons/part.py: parts are at their station from the start)
_STARTING_STEPS = (
    ("order", "OrderHolon", (("PLANNABLE", "init()"), ("PLANNED", "plan(): schedule received"))),
    ("sub-assembly", "SubAssemblyHolon", (("IDLE", "init()"),)),
    ("part", "PartHolon", (("IDLE", "init()"), ("PLANNED", "in place"))),
)
_REVISION = re.compile(r"/r(\d+)-\d+$")


def default_iris(schedule: Schedule) -> tuple[list[str], list[str]]:
    """The IRIs `plan_graph.store_schedule` gives the moves and transports of `schedule`."""
    return (
        [ns.instance_iri("equipment-move", str(i)) for i in range(len(schedule.equipment_moves))],
        [ns.instance_iri("transport", str(i)) for i in range(len(schedule.transports))],
    )


def match_iris(
    new: Schedule,
    old: Schedule,
    old_moves: list[str],
    old_transports: list[str],
    revision: int,
) -> tuple[list[str], list[str]]:
    """IRIs for `new`'s moves and transports: an old one's where `new` keeps it, else fresh."""
    by_pair = {(m.equipment, m.station): old_moves[i] for i, m in enumerate(old.equipment_moves)}
    moves: list[str] = []
    used: set[str] = set()
    for i, m in enumerate(new.equipment_moves):
        it = by_pair.get((m.equipment, m.station))  # a unit moves to a station once
        if it is None or it in used:
            it = ns.instance_iri("equipment-move", f"r{revision}-{i}")
        used.add(it)
        moves.append(it)

    def key(t: PlannedTransport) -> tuple[object, ...]:
        return (
            t.assembly,
            t.transporter,
            tuple(t.from_cell),
            tuple(t.to_cell),
            round(t.start_s, 3),
        )

    tr_key = {key(t): old_transports[i] for i, t in enumerate(old.transports)}
    transports: list[str] = []
    for i, t in enumerate(new.transports):
        it = tr_key.get(key(t))  # begun ones are copied with their executed start
        if it is None or it in used:
            it = ns.instance_iri("transport", f"r{revision}-{i}")
        used.add(it)
        transports.append(it)
    return moves, transports


def stored_iris(store: KnowledgeStore) -> tuple[list[str], list[str]]:
    """The IRIs of the plan in force's equipment moves and transports, by position."""
    found: dict[str, list[str]] = {"move": [], "transport": []}
    for r in store.select(render_query("disruption/plan_activity_iris")):
        found[bound(r, "kind")].append(bound(r, "activity"))
    return found["move"], found["transport"]


def revision_of(move_iris: Sequence[str], transport_iris: Sequence[str]) -> int:
    """The latest revision that named one of these IRIs (`match_iris`; 0: none)."""
    return max(
        (int(m.group(1)) for it in (*move_iris, *transport_iris) if (m := _REVISION.search(it))),
        default=0,
    )


def store_plan(
    store: KnowledgeStore,
    schedule: Schedule,
    move_iris: list[str],
    transport_iris: list[str],
    superseded: Sequence[tuple[str, Schedule]] = (),
) -> None:
    """Replace the plan graph by `schedule`, its moves and transports named by the given
    IRIs; the schedules it supersedes are kept there by their figures (hol:supersedes)."""
    rename: dict[str, str] = {}
    for i, it in enumerate(move_iris):
        rename[ns.instance_iri("equipment-move", str(i))] = it
    for i, it in enumerate(transport_iris):
        rename[ns.instance_iri("transport", str(i))] = it

    def node(term: ox.NamedNode) -> ox.NamedNode:
        return ox.NamedNode(rename[term.value]) if term.value in rename else term

    triples = [
        ox.Triple(
            node(t.subject) if isinstance(t.subject, ox.NamedNode) else t.subject,
            t.predicate,
            node(t.object) if isinstance(t.object, ox.NamedNode) else t.object,
        )
        for t in schedule_to_triples(schedule)
    ]
    store.replace_graph(ns.PLAN_GRAPH, triples)
    for ident, old in superseded:
        store.update(
            render_query(
                "disruption/supersede",
                old=iri(ns.instance_iri("schedule", ident)),
                id=text(ident),
                case=text(old.case),
                status=text(old.status),
                makespan=dbl(old.makespan_s or 0.0),
                solveTime=dbl(old.solve_time_s or 0.0),
            )
        )


def start_new_order_holons(system: HolonSystem) -> None:
    """Holons for the orders (their sub-assemblies and parts) that arrived during the run,
    brought to their starting states as the broker does at the start."""
    system.store.update(render_query("disruption/create_order_holons"))
    _bring_to_start(system, _STARTING_STEPS)


def start_new_equipment_holons(system: HolonSystem) -> None:
    """Holons for the equipment units added during the run, at their cells and IDLE, as the
    broker's at the start."""
    system.store.update(render_query("disruption/create_equipment_holons"))
    _bring_to_start(system, (("equipment", "AssemblyEquipmentHolon", (("IDLE", "init()"),)),))


def _bring_to_start(
    system: HolonSystem, starting: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...]
) -> None:
    """Fire the starting steps of every holon of these kinds still in its INIT state."""
    for kind, cls, steps in starting:
        init = iri(state_iri(kind, "INIT"))
        for row in system.select("holons_in_state", **{"class": iri(ns.HOL + cls), "state": init}):
            for to, cause in steps:
                system.fire(bound(row, "holon"), kind, to, f"broker: {cause}")


def cancel_planned_wakeups(system: HolonSystem) -> int:
    """Cancel every wake-up the broker registered for the plan (planned times reached)."""
    publish = system.bus.publish
    return system.clock.cancel_where(
        lambda t: t.fn == publish and bool(t.args) and isinstance(t.args[0], PlannedTimeReached)
    )


def put_in_force(system: HolonSystem) -> None:
    """The broker distributes the plan now in the plan graph to the running holons."""
    system.store.update(render_query("disruption/create_station_holons"))
    start_new_order_holons(system)
    start_new_equipment_holons(system)
    local = system.local
    local.__dict__.update(broker.read_local_schedules(system).__dict__)
    cancel_planned_wakeups(system)
    clock, publish, started = system.clock, system.bus.publish, system.started
    current = system.writer.current
    states = {}
    for r in system.store.select(
        render_query("disruption/holons_of_class", **{"class": iri(ns.HOL + "StationHolon")})
    ):
        states[bound(r, "holon")] = bound(r, "state")
    for op in local.ops.values():
        if op.iri not in started:
            clock.at(op.start, publish, PlannedTimeReached("operation", op.iri))
    for st in local.stations.values():
        state = current.get(st.holon, states.get(st.holon, STATION_INIT))
        if state == STATION_INIT:
            starts = [local.moves[m].start for m in st.moves] or [st.setup_start]
            clock.at(min(starts), publish, PlannedTimeReached("formation", st.iri))
        if state != STATION_RESOLVED:
            clock.at(st.dissolve, publish, PlannedTimeReached("dissolve", st.iri))
    for m in local.moves.values():
        if m.iri not in started:
            clock.at(m.start, publish, PlannedTimeReached("move", m.iri))
    for t in local.transports.values():
        if t.iri not in started:
            clock.at(t.start, publish, PlannedTimeReached("transport", t.iri))
