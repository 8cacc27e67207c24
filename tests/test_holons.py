"""The holons: configuration, guarded transitions, the event log, snapshots, services."""

from __future__ import annotations

import pyoxigraph as ox
import pyshacl
import pytest
import rdflib

from lmas_kg.holons import hms
from lmas_kg.holons.sparql import render
from lmas_kg.holons.transitions import IllegalTransition, state_iri, state_name
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.simulation.engine import Execution
from support.paths import FIXTURES, ROOT

CASE = FIXTURES / "execution_tiny"
SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
HOLON_CLASSES = {
    "SchedulerHolon", "BrokerHolon", "SwitchMechanismHolon", "HMSHolon", "UserInterfaceHolon",
    "DatabaseHolon", "ShopFloorHolon", "CapabilityHolon", "TypeHolon", "OrderHolon",
    "StationHolon", "AssemblyEquipmentHolon", "SubAssemblyHolon", "PartHolon", "AssemblyHolon",
}  # fmt: skip


def exec_quads(store: KnowledgeStore) -> set[str]:
    return {str(q) for q in store.quads(ns.EXECUTION_GRAPH)}


def holon(ex: Execution, ident: str) -> str:
    return ns.instance_iri("holon", ident)


def test_broker_creates_every_holon_kind_linked_to_what_it_controls(tiny_execution):
    tiny_execution.start()
    snap = hms.snapshot(tiny_execution.store)
    assert {v.kind for v in snap.values()} == HOLON_CLASSES
    sh1 = snap[holon(tiny_execution, "SH-SH_1")]
    assert sh1.controls == ns.instance_iri("station", "SH_1") and sh1.state == "INIT"
    orders = {v.id: v for v in snap.values() if v.kind == "OrderHolon"}
    assert sorted(orders) == ["OH-ORDER_1-AH-0", "OH-ORDER_1-AH-1"]  # one per assembly
    for a in ("AH-0", "AH-1"):  # each controls (routes) its assembly
        assert orders[f"OH-ORDER_1-{a}"].controls == ns.instance_iri("assembly", a)
    assert {v.state for v in orders.values()} == {"PLANNED"}
    assert sorted(hms.order_holons(tiny_execution.system, "ORDER_1")) == sorted(
        v.holon for v in orders.values()
    )
    assert hms.order_holons(tiny_execution.system, "NO_SUCH_ORDER") == []
    assert snap[holon(tiny_execution, "AEH-rt1_1")].state == "IDLE"
    assert snap[holon(tiny_execution, "AEH-rt1_1")].location == ns.cell_iri(0, 0)
    assert snap[holon(tiny_execution, "SAH-AH-0")].controls == ns.instance_iri(
        "sub-assembly", "AH-0"
    )
    parts = [v for v in snap.values() if v.kind == "PartHolon"]
    assert len(parts) == 4 and {p.state for p in parts} == {"IDLE"}


def test_an_illegal_transition_is_refused_and_changes_nothing(tiny_execution):
    tiny_execution.start()
    before = exec_quads(tiny_execution.store)
    count = tiny_execution.transitions
    order = holon(tiny_execution, "OH-ORDER_1-AH-0")
    with pytest.raises(IllegalTransition):  # PLANNED -> DONE is not in the state model
        tiny_execution.system.fire(
            order,
            "order",
            "DONE",
            "test",
            effects=[("record_start", {"activity": f"<{ns.instance_iri('operation', 'x')}>"})],
        )
    with pytest.raises(IllegalTransition):  # the rule expected a state the holon is not in
        tiny_execution.system.fire(order, "order", "IN_PROCESS", "test", expected="PAUSED")
    assert exec_quads(tiny_execution.store) == before
    assert tiny_execution.transitions == count
    # the legal one goes through, with its effect
    tiny_execution.system.fire(order, "order", "IN_PROCESS", "test", expected="PLANNED")
    state = tiny_execution.store.select(render("holon_state", holon=f"<{order}>"))
    assert state[0]["state"].value == state_iri("order", "IN_PROCESS")


def event_log_violations(store: KnowledgeStore) -> list:
    return store.select(render("log_illegal_transitions")) + store.select(
        render("log_broken_chains")
    )


def test_the_whole_event_log_is_allowed_by_the_state_models(tiny_execution):
    tiny_execution.run()
    assert tiny_execution.finished and tiny_execution.transitions > 50
    assert event_log_violations(tiny_execution.store) == []
    # and by the SHACL shape, over the execution graph and the ontology graph only
    data = rdflib.Graph()
    for graph in (ns.EXECUTION_GRAPH, ns.ONTOLOGY_GRAPH):
        data.parse(data=tiny_execution.store.dump_graph(graph, ox.RdfFormat.N_TRIPLES), format="nt")
    shapes = rdflib.Graph().parse(ROOT / "shapes" / "execution_log.ttl")
    conforms, _, text = pyshacl.validate(data, shacl_graph=shapes, advanced=True)
    assert conforms, text


def test_the_log_audit_catches_a_forged_illegal_transition(tiny_execution):
    tiny_execution.run()

    def hol(name: str) -> ox.NamedNode:
        return ox.NamedNode(ns.HOL + name)

    def typed(lexical: str, datatype: str) -> ox.Literal:
        return ox.Literal(lexical, datatype=ox.NamedNode(ns.XSD + datatype))

    forged = [  # DONE -> INIT, written around the guarded writer
        (ox.NamedNode(ns.RDF + "type"), hol("StateTransitionEvent")),
        (hol("ofHolon"), ox.NamedNode(holon(tiny_execution, "OH-ORDER_1-AH-0"))),
        (hol("fromState"), hol("Order_DONE")),
        (hol("toState"), hol("Order_INIT")),
        (hol("sequenceNumber"), typed("999999", "integer")),
        (hol("atTimeS"), typed("1.0", "double")),
        (hol("cause"), ox.Literal("forged")),
    ]
    event = ox.NamedNode(ns.instance_iri("event", "forged"))
    graph = ox.NamedNode(ns.EXECUTION_GRAPH)
    tiny_execution.store.add_quads(ox.Quad(event, p, o, graph) for p, o in forged)
    assert len(event_log_violations(tiny_execution.store)) >= 1


def test_a_snapshot_mid_run_from_the_graph_matches_the_simulation(tiny_execution):
    tiny_execution.run(until=275.0)  # AH-0 in transport, AH-1-OP-X_1 on SH_1
    snap = hms.snapshot(tiny_execution.store)
    operational = {h: v for h, v in snap.items() if v.state is not None}
    # every operational holon's state is named: what it was last moved to, else its initial one
    written = tiny_execution.system.writer.current
    for h, v in operational.items():
        assert state_iri_of(v) == written.get(h, state_iri_of(v)), v.id
        if h not in written:
            assert v.state == "INIT"
    assert set(written) <= set(operational)
    world = tiny_execution.world
    running_stations = {tiny_execution.system.local.ops[op].station for op in world.running}
    busy = {
        v.controls for v in snap.values() if v.state == "IN_PROCESS" and v.kind == "StationHolon"
    }
    assert busy == running_stations
    moving = {v.controls for v in snap.values() if v.state in ("IN_MOTION", "IN_MOVEMENT")}
    assert moving == world.in_motion
    assert snap[holon(tiny_execution, "SAH-AH-0")].state == "IN_MOVEMENT"
    assert snap[holon(tiny_execution, "SH-SH_1")].state == "IN_PROCESS"
    for v in snap.values():
        if v.location is not None:
            assert world.where.get(v.controls) == v.location, v.id


def state_iri_of(view: hms.HolonView) -> str:
    prefix = {
        "OrderHolon": "order", "StationHolon": "station", "AssemblyEquipmentHolon": "equipment",
        "SubAssemblyHolon": "sub-assembly", "PartHolon": "part",
    }[view.kind]  # fmt: skip
    return state_iri(prefix, view.state)


def order_states(ex: Execution) -> dict[str, str | None]:
    return {v.id: v.state for v in hms.snapshot(ex.store).values() if v.kind == "OrderHolon"}


def test_pause_and_unpause_hold_the_order_and_slip_the_rest(tiny_execution):
    tiny_execution.run(until=200.0)  # AH-0-OP-X_2 runs 150-270 on SH_1
    hms.pause(tiny_execution.system, "AH-0")  # the order holon of assembly AH-0 only
    snap = hms.snapshot(tiny_execution.store)
    assert order_states(tiny_execution) == {
        "OH-ORDER_1-AH-0": "PAUSED",
        "OH-ORDER_1-AH-1": "PLANNED",
    }
    assert snap[holon(tiny_execution, "SH-SH_1")].state == "PAUSED"
    tiny_execution.run(until=500.0)
    assert hms.snapshot(tiny_execution.store)[holon(tiny_execution, "SH-SH_1")].state == "PAUSED"
    hms.unpause(tiny_execution.system, "AH-0")
    tiny_execution.run()
    assert tiny_execution.finished
    assert set(order_states(tiny_execution).values()) == {"DONE"}
    ends = tiny_execution.store.select(render("executed_operations"))
    assert max(float(r["end"].value) for r in ends) == pytest.approx(590.0 + 300.0)
    assert event_log_violations(tiny_execution.store) == []


def test_replan_holds_new_work_until_the_schedule_is_updated(tiny_execution):
    tiny_execution.run(until=100.0)
    hms.replan(tiny_execution.system, "AH-0")
    tiny_execution.run(until=400.0)
    started = tiny_execution.store.select(render("executed_operations"))
    # only the running one: AH-1's next work waits for AH-0's on SH_1
    assert sum(1 for r in started if r["start"] is not None) == 1
    assert order_states(tiny_execution)["OH-ORDER_1-AH-0"] == "IN_REPLAN"
    hms.update_schedule(tiny_execution.system, "AH-0")
    tiny_execution.run()
    assert set(order_states(tiny_execution).values()) == {"DONE"}
    assert event_log_violations(tiny_execution.store) == []


def test_state_names():
    assert state_name(state_iri("sub-assembly", "IN_MOVEMENT")) == "IN_MOVEMENT"
