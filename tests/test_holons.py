"""The holons: configuration, guarded transitions, the event log, snapshots, services."""

from __future__ import annotations

from pathlib import Path

import pyoxigraph as ox
import pytest

from lmas_kg.holons import hms
from lmas_kg.holons.sparql import render
from lmas_kg.holons.transitions import IllegalTransition, state_iri, state_name
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution

FIXTURES = Path(__file__).parent / "fixtures"
CASE = FIXTURES / "execution_tiny"
SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
HOLON_CLASSES = {
    "SchedulerHolon", "BrokerHolon", "SwitchMechanismHolon", "HMSHolon", "UserInterfaceHolon",
    "DatabaseHolon", "ShopFloorHolon", "CapabilityHolon", "TypeHolon", "OrderHolon",
    "StationHolon", "AssemblyEquipmentHolon", "SubAssemblyHolon", "PartHolon", "AssemblyHolon",
}  # fmt: skip


@pytest.fixture
def execution() -> Execution:
    store = KnowledgeStore()
    case = load_case(store, CASE)
    store_schedule(store, Schedule.read(SCHEDULE))
    return Execution(store, case)


def exec_quads(store: KnowledgeStore) -> set[str]:
    return {str(q) for q in store.quads(ns.EXECUTION_GRAPH)}


def holon(ex: Execution, ident: str) -> str:
    return ns.instance_iri("holon", ident)


def test_broker_creates_every_holon_kind_linked_to_what_it_controls(execution):
    execution.start()
    snap = hms.snapshot(execution.store)
    assert {v.kind for v in snap.values()} == HOLON_CLASSES
    sh1 = snap[holon(execution, "SH-SH_1")]
    assert sh1.controls == ns.instance_iri("station", "SH_1") and sh1.state == "INIT"
    assert snap[holon(execution, "OH-ORDER_1")].state == "PLANNED"
    assert snap[holon(execution, "AEH-rt1_1")].state == "IDLE"
    assert snap[holon(execution, "AEH-rt1_1")].location == ns.cell_iri(0, 0)
    assert snap[holon(execution, "SAH-AH-0")].controls == ns.instance_iri("sub-assembly", "AH-0")
    parts = [v for v in snap.values() if v.kind == "PartHolon"]
    assert len(parts) == 4 and {p.state for p in parts} == {"IDLE"}


def test_an_illegal_transition_is_refused_and_changes_nothing(execution):
    execution.start()
    before = exec_quads(execution.store)
    count = execution.transitions
    order = holon(execution, "OH-ORDER_1")
    with pytest.raises(IllegalTransition):  # PLANNED -> DONE is not in the state model
        execution.system.fire(
            order,
            "order",
            "DONE",
            "test",
            effects=[("record_start", {"activity": f"<{ns.instance_iri('operation', 'x')}>"})],
        )
    with pytest.raises(IllegalTransition):  # the rule expected a state the holon is not in
        execution.system.fire(order, "order", "IN_PROCESS", "test", expected="PAUSED")
    assert exec_quads(execution.store) == before
    assert execution.transitions == count
    # the legal one goes through, with its effect
    execution.system.fire(order, "order", "IN_PROCESS", "test", expected="PLANNED")
    state = execution.store.select(render("holon_state", holon=f"<{order}>"))
    assert state[0]["state"].value == state_iri("order", "IN_PROCESS")


def event_log_violations(store: KnowledgeStore) -> list:
    return store.select(render("log_illegal_transitions")) + store.select(
        render("log_broken_chains")
    )


def test_the_whole_event_log_is_allowed_by_the_state_models(execution):
    execution.run()
    assert execution.finished and execution.transitions > 50
    assert event_log_violations(execution.store) == []
    # and by the SHACL shape, over the execution and ontology graphs only
    pyshacl = pytest.importorskip("pyshacl")
    import rdflib

    data = rdflib.Graph()
    for graph in (ns.EXECUTION_GRAPH, ns.ONTOLOGY_GRAPH):
        data.parse(data=execution.store.dump_graph(graph, ox.RdfFormat.N_TRIPLES), format="nt")
    shapes = rdflib.Graph().parse(Path(__file__).parents[1] / "shapes" / "execution_log.ttl")
    conforms, _, text = pyshacl.validate(data, shacl_graph=shapes, advanced=True)
    assert conforms, text


def test_the_log_audit_catches_a_forged_illegal_transition(execution):
    execution.run()
    g = ns.EXECUTION_GRAPH
    execution.store.update(
        f"INSERT DATA {{ GRAPH <{g}> {{ <{ns.instance_iri('event', 'forged')}> a "
        f"hol:StateTransitionEvent ; hol:ofHolon <{holon(execution, 'OH-ORDER_1')}> ; "
        f"hol:fromState hol:Order_DONE ; hol:toState hol:Order_INIT ; "
        f'hol:sequenceNumber "999999"^^xsd:integer ; hol:atTimeS "1.0"^^xsd:double ; '
        f'hol:cause "forged" }} }}'
    )
    assert len(event_log_violations(execution.store)) >= 1


def test_a_snapshot_mid_run_from_the_graph_matches_the_simulation(execution):
    execution.run(until=275.0)  # AH-0 in transport, AH-1-OP-X_1 on SH_1
    snap = hms.snapshot(execution.store)
    operational = {h: v for h, v in snap.items() if v.state is not None}
    # every operational holon's state is named: what it was last moved to, else its initial one
    written = execution.system.writer.current
    for h, v in operational.items():
        assert state_iri_of(v) == written.get(h, state_iri_of(v)), v.id
        if h not in written:
            assert v.state == "INIT"
    assert set(written) <= set(operational)
    world = execution.world
    running_stations = {execution.system.local.ops[op].station for op in world.running}
    busy = {
        v.controls for v in snap.values() if v.state == "IN_PROCESS" and v.kind == "StationHolon"
    }
    assert busy == running_stations
    moving = {v.controls for v in snap.values() if v.state in ("IN_MOTION", "IN_MOVEMENT")}
    assert moving == world.in_motion
    assert snap[holon(execution, "SAH-AH-0")].state == "IN_MOVEMENT"
    assert snap[holon(execution, "SH-SH_1")].state == "IN_PROCESS"
    for v in snap.values():
        if v.location is not None:
            assert world.where.get(v.controls) == v.location, v.id


def state_iri_of(view: hms.HolonView) -> str:
    prefix = {
        "OrderHolon": "order", "StationHolon": "station", "AssemblyEquipmentHolon": "equipment",
        "SubAssemblyHolon": "sub-assembly", "PartHolon": "part",
    }[view.kind]  # fmt: skip
    return state_iri(prefix, view.state)


def test_pause_and_unpause_hold_the_order_and_slip_the_rest(execution):
    execution.run(until=200.0)  # AH-0-OP-X_2 runs 150-270 on SH_1
    hms.pause(execution.system, "ORDER_1")
    snap = hms.snapshot(execution.store)
    assert snap[holon(execution, "OH-ORDER_1")].state == "PAUSED"
    assert snap[holon(execution, "SH-SH_1")].state == "PAUSED"
    execution.run(until=500.0)
    assert hms.snapshot(execution.store)[holon(execution, "SH-SH_1")].state == "PAUSED"
    hms.unpause(execution.system, "ORDER_1")
    execution.run()
    assert execution.finished
    assert hms.snapshot(execution.store)[holon(execution, "OH-ORDER_1")].state == "DONE"
    ends = execution.store.select(render("executed_operations"))
    assert max(float(r["end"].value) for r in ends) == pytest.approx(590.0 + 300.0)
    assert event_log_violations(execution.store) == []


def test_replan_holds_new_work_until_the_schedule_is_updated(execution):
    execution.run(until=100.0)
    hms.replan(execution.system, "ORDER_1")
    execution.run(until=400.0)
    started = execution.store.select(render("executed_operations"))
    assert sum(1 for r in started if r["start"] is not None) == 1  # only the running one
    hms.update_schedule(execution.system, "ORDER_1")
    execution.run()
    assert hms.snapshot(execution.store)[holon(execution, "OH-ORDER_1")].state == "DONE"
    assert event_log_violations(execution.store) == []


def test_state_names():
    assert state_name(state_iri("sub-assembly", "IN_MOVEMENT")) == "IN_MOVEMENT"
