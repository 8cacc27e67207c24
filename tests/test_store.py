"""The store: named graphs, the ontology loaded at start, atomic writes, persistence on disk."""

import gc

import pyoxigraph as ox
import pytest

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore, StoreError

EX = "https://example.org/"


def _triple(s: str, o: str) -> ox.Triple:
    return ox.Triple(ox.NamedNode(EX + s), ox.NamedNode(EX + "p"), ox.Literal(o))


def test_ontology_is_loaded_into_its_own_graph():
    store = KnowledgeStore()
    assert store.graph_size(ns.ONTOLOGY_GRAPH) > 500
    assert store.ask(
        f"ASK {{ GRAPH <{ns.ONTOLOGY_GRAPH}> {{ flermo:Station a owl:Class }} }}", union=False
    )
    assert not store.has_graph(ns.KNOWLEDGE_GRAPH)


def test_replace_graph_swaps_content_and_leaves_other_graphs_alone():
    store = KnowledgeStore()
    ontology_size = store.graph_size(ns.ONTOLOGY_GRAPH)
    store.replace_graph(ns.KNOWLEDGE_GRAPH, [_triple("a", "1"), _triple("b", "2")])
    store.replace_graph(ns.KNOWLEDGE_GRAPH, [_triple("c", "3")])
    rows = store.select(f"SELECT ?s WHERE {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{ ?s ?p ?o }} }}")
    assert [r["s"].value for r in rows] == [EX + "c"]
    assert store.graph_size(ns.ONTOLOGY_GRAPH) == ontology_size


def test_a_failed_update_changes_nothing():
    store = KnowledgeStore()
    store.replace_graph(ns.KNOWLEDGE_GRAPH, [_triple("a", "1")])
    before = set(store.quads())
    with pytest.raises(SyntaxError):
        store.update(f"DROP GRAPH <{ns.KNOWLEDGE_GRAPH}> ; INSERT DATA {{ broken")
    assert set(store.quads()) == before


def test_on_disk_store_keeps_its_content_across_reopen(tmp_path):
    store = KnowledgeStore(tmp_path / "db")
    store.replace_graph(ns.PLAN_GRAPH, [_triple("plan", "kept")])
    store.flush()
    del store
    reopened = KnowledgeStore(tmp_path / "db")
    assert reopened.graph_size(ns.PLAN_GRAPH) == 1
    assert reopened.ask(f'ASK {{ <{EX}plan> ?p "kept" }}')


def test_reloading_the_ontology_does_not_duplicate_it(tmp_path):
    first = KnowledgeStore(tmp_path / "db")
    size = first.graph_size(ns.ONTOLOGY_GRAPH)
    del first
    assert KnowledgeStore(tmp_path / "db").graph_size(ns.ONTOLOGY_GRAPH) == size


def _knowledge(store: KnowledgeStore) -> set[str]:
    rows = store.select(f"SELECT ?s WHERE {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{ ?s ?p ?o }} }}")
    return {r["s"].value.removeprefix(EX) for r in rows}


def _insert(name: str) -> str:
    return f'INSERT DATA {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{ <{EX}{name}> <{EX}p> "x" }} }}'


def test_a_transaction_applies_its_writes_together_at_its_end():
    store = KnowledgeStore()
    with store.transaction() as unit:
        unit.update(_insert("a"))
        unit.add_quads([ox.Quad(*_triple("b", "2"), ox.NamedNode(ns.KNOWLEDGE_GRAPH))])
        assert _knowledge(store) == set()  # staged, not yet visible
    assert _knowledge(store) == {"a", "b"}


def test_a_transaction_that_raises_writes_nothing():
    store = KnowledgeStore()
    before = set(store.quads())
    with pytest.raises(RuntimeError), store.transaction() as unit:
        unit.update(_insert("a"))
        raise RuntimeError("the use case failed half way")
    assert set(store.quads()) == before


def test_a_transaction_whose_update_is_broken_writes_nothing():
    store = KnowledgeStore()
    before = set(store.quads())
    with pytest.raises(SyntaxError), store.transaction() as unit:
        unit.update(_insert("a"))
        unit.update("INSERT DATA { broken")
    assert set(store.quads()) == before


def test_transactions_nest_into_one_unit():
    store = KnowledgeStore()
    with store.transaction() as outer:
        outer.update(_insert("a"))
        with outer.transaction() as inner:
            inner.update(_insert("b"))
        assert _knowledge(store) == set()
    assert _knowledge(store) == {"a", "b"}


def test_writing_through_an_ended_transaction_is_an_error():
    store = KnowledgeStore()
    with store.transaction() as unit:
        pass
    with pytest.raises(StoreError):
        unit.update(_insert("late"))
    assert _knowledge(store) == set()


def test_an_update_declaring_its_own_prefix_is_refused_inside_a_transaction():
    store = KnowledgeStore()
    with pytest.raises(StoreError, match="declares no PREFIX"), store.transaction() as unit:
        unit.update("PREFIX ex: <https://example.org/> INSERT DATA { ex:a ex:p 1 }")
    assert _knowledge(store) == set()


# -- the version: one step per applied write, none per read ---------------------------------


def test_the_version_moves_on_every_kind_of_write_and_not_on_reads():
    store = KnowledgeStore()
    steps = []

    def step(write) -> None:
        before, at = store.version, store.changed_at
        write()
        steps.append(store.version - before)
        assert store.changed_at >= at

    step(lambda: store.update(_insert("a")))
    step(lambda: store.add_quads([ox.Quad(*_triple("b", "2"), ox.NamedNode(ns.KNOWLEDGE_GRAPH))]))
    step(lambda: store.replace_graph(ns.PLAN_GRAPH, [_triple("c", "3")]))
    step(lambda: store.clear_graph(ns.PLAN_GRAPH))
    assert steps == [1, 1, 1, 1]
    version, at = store.version, store.changed_at
    store.select(f"SELECT ?s WHERE {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{ ?s ?p ?o }} }}")
    store.ask("ASK { ?s ?p ?o }")
    list(store.quads(ns.KNOWLEDGE_GRAPH))
    store.objects(EX + "a", EX + "p", ns.KNOWLEDGE_GRAPH)
    assert (store.version, store.changed_at) == (version, at)


def test_a_transaction_moves_the_version_once_when_it_is_applied():
    store = KnowledgeStore()
    before = store.version
    with store.transaction() as unit:
        unit.update(_insert("a"))
        unit.update(_insert("b"))
        with unit.transaction() as inner:
            inner.update(_insert("c"))
        assert store.version == before  # staged: nothing applied yet
    assert store.version == before + 1
    with store.transaction():
        pass  # nothing written, nothing applied
    assert store.version == before + 1


def test_a_failed_write_does_not_move_the_version():
    store = KnowledgeStore()
    before = store.version
    with pytest.raises(SyntaxError):
        store.update("INSERT DATA { broken")
    with pytest.raises(RuntimeError), store.transaction() as unit:
        unit.update(_insert("a"))
        raise RuntimeError("the use case failed half way")
    assert store.version == before


def test_a_waiting_thread_wakes_on_a_write_and_times_out_without_one():
    import threading
    import time

    store = KnowledgeStore()
    before = store.version
    t0 = time.monotonic()
    assert store.wait_for_change(before, timeout_s=0.2) == before
    assert time.monotonic() - t0 >= 0.15
    seen: list[tuple[int, float]] = []
    waiter = threading.Thread(
        target=lambda: seen.append((store.wait_for_change(before, 30), time.monotonic()))
    )
    waiter.start()
    time.sleep(0.2)  # the waiter is waiting
    written = time.monotonic()
    store.update(_insert("a"))
    waiter.join(timeout=10)
    assert not waiter.is_alive()
    assert seen[0][0] == before + 1
    assert seen[0][1] - written < 1.0  # woken by the write, not by the timeout
    assert store.wait_for_change(before, 30) == before + 1  # passed already: no wait


KG = f"<{ns.KNOWLEDGE_GRAPH}>"
EXECUTION = f"<{ns.EXECUTION_GRAPH}>"


@pytest.mark.parametrize(
    ("update", "touches"),
    [
        (f"INSERT DATA {{ GRAPH {KG} {{ <urn:a> <urn:b> 1 }} }}", True),
        (f"INSERT DATA {{ GRAPH {EXECUTION} {{ <urn:a> <urn:b> 'ALL GRAPH named' }} }}", False),
        (f"DROP SILENT GRAPH {EXECUTION}", False),
        ("INSERT DATA { <urn:a> <urn:b> 1 }", False),  # the default graph
        ("DELETE WHERE { GRAPH ?g { <urn:a> ?p ?o } }", True),
        ("DROP ALL", True),
        ("CLEAR NAMED", True),
        (f"WITH {EXECUTION} DELETE {{ ?s ?p ?o }} WHERE {{ ?s ?p ?o }}", True),
        ("INSERT DATA { GRAPH flermo:other { <urn:a> <urn:b> 1 } }", True),  # not read here
        # what a pattern only reads does not count: holons made from the knowledge graph
        (
            f"INSERT {{ GRAPH {EXECUTION} {{ ?x a <urn:h> }} }} WHERE {{ GRAPH {KG} {{ ?x a "
            f"<urn:t> FILTER NOT EXISTS {{ GRAPH {EXECUTION} {{ ?x ?p ?o }} }} }} }}",
            False,
        ),
        (
            f"INSERT {{ GRAPH {KG} {{ ?x a <urn:h> }} }} "
            f"WHERE {{ GRAPH {EXECUTION} {{ ?x ?p ?o }} }}",
            True,
        ),
        (f"DELETE WHERE {{ GRAPH {KG} {{ <urn:a> ?p ?o }} }}", True),  # its pattern is written
        (
            f"# a {{ and GRAPH {EXECUTION} in a comment\nDELETE {{ GRAPH {KG} {{ ?s ?p ?o }} }} "
            f"WHERE {{ GRAPH {KG} {{ ?s ?p '}}' }} }}",
            True,
        ),
        (  # a quote in a comment, a `#` in an IRI and in a string
            f"# the holons' graph, not GRAPH {KG}\n"
            f"INSERT DATA {{ GRAPH {EXECUTION} {{ <urn:a#b> <urn:b> '#' }} }}",
            False,
        ),
    ],
)
def test_the_knowledge_version_moves_on_every_write_that_may_touch_the_case(update, touches):
    store = KnowledgeStore(load_ontology=False)
    before, version = store.knowledge_version, store.version
    store.update(update)
    assert store.version == version + 1
    assert store.knowledge_version == before + touches


def test_the_case_read_follows_every_change_of_the_knowledge_graph():
    from lmas_kg.knowledge.loading import load_case, read_case
    from support.paths import FIXTURES

    store = KnowledgeStore()
    load_case(store, FIXTURES / "execution_tiny")
    first = read_case(store)
    assert read_case(store) is first  # memoised: nothing wrote the case
    store.update(f"INSERT DATA {{ GRAPH {EXECUTION} {{ <urn:a> <urn:b> 1 }} }}")
    assert read_case(store) is first
    store.update(
        f"DELETE {{ GRAPH {KG} {{ ?o flermo:priority ?p }} }} "
        f"INSERT {{ GRAPH {KG} {{ ?o flermo:priority 7 }} }} "
        f"WHERE {{ GRAPH {KG} {{ ?o a flermo:CustomerOrder ; flermo:priority ?p }} }}"
    )
    assert read_case(store).orders.orders[0].priority == 7


def test_a_new_store_is_never_taken_for_one_gone_before() -> None:
    """What is memoised per store (the case read) is keyed by `changes_id`: a store made
    after another was dropped must not share its id (an `id()` would be reused)."""
    seen = set()
    for _ in range(20):
        store = KnowledgeStore()
        assert store.changes_id not in seen
        seen.add(store.changes_id)
        del store
        gc.collect()
