"""The plan graph: a schedule stored in the graph reads back identically, and replaces the last."""

from test_checker import small_case, valid_schedule

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import read_schedule, store_schedule


def _loaded_store() -> KnowledgeStore:
    store = KnowledgeStore()
    load_case(store, small_case())
    return store


def test_nothing_planned_reads_as_none():
    assert read_schedule(_loaded_store()) is None


def test_a_stored_schedule_reads_back_identically():
    store = _loaded_store()
    schedule = valid_schedule()
    schedule.gap = 0.25
    schedule.lower_bound_s = 382.5
    schedule.extra = {"note": "hand-built"}
    for station in schedule.stations:
        station.equipment.sort()  # member units are a set: they read back sorted
    store_schedule(store, schedule)
    assert read_schedule(store).to_json() == schedule.to_json()


def test_the_plan_graph_holds_per_resource_timelines():
    store = _loaded_store()
    store_schedule(store, valid_schedule())
    rows = store.select(
        f"""SELECT ?resource (COUNT(?activity) AS ?n) WHERE {{
              GRAPH <{ns.PLAN_GRAPH}> {{
                ?timeline hol:forResource ?resource ; hol:hasActivity ?activity }} }}
            GROUP BY ?resource"""
    )
    counts = {r["resource"].value.rsplit("/", 1)[-1]: int(r["n"].value) for r in rows}
    assert counts["S1"] == 3 and counts["S3"] == 2 and counts["T_1"] == 3
    assert counts["rt2_1"] == 2


def test_storing_a_new_schedule_replaces_the_old_one_and_nothing_else():
    store = _loaded_store()
    knowledge = store.graph_size(ns.KNOWLEDGE_GRAPH)
    first = valid_schedule()
    store_schedule(store, first)
    second = valid_schedule()
    for station in second.stations:
        station.equipment.sort()
    second.stations = second.stations[:2]
    second.operations = second.operations[:3]
    second.transports, second.equipment_moves = [], []
    store_schedule(store, second)
    assert read_schedule(store).to_json() == second.to_json()
    assert store.graph_size(ns.KNOWLEDGE_GRAPH) == knowledge
