"""Orders added to a stored case are validated by the shapes orders can break only
(`validation.check_added_orders`): the answer must be the one the whole case's validation
gives, told in the submitted file's places, and nothing is stored when it finds anything."""

from __future__ import annotations

import copy
import dataclasses
import json

import pytest
from rdflib.namespace import SH

from lmas_kg.knowledge import validation
from lmas_kg.knowledge.case import Case, CustomerOrder, Orders
from lmas_kg.knowledge.loading import load_case, prepare_orders, read_case, submit_orders
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.validation import check_case
from lmas_kg.knowledge.violations import InvalidInput
from support.paths import FIXTURES

CASE = FIXTURES / "execution_tiny"


def tiny_files(*, transporters: bool = True) -> dict:
    files = {p.name: json.loads(p.read_text()) for p in CASE.glob("*.json")}
    if not transporters:
        files["assembly_equipment.json"] = [
            u for u in files["assembly_equipment.json"] if u["equipment_type"] != "TRANSPORTER"
        ]
        files["customer_order.json"]["orders"] = []
    return files


def order(**fields: object) -> dict:
    entry = {"id": "NEW", "items": [{"assembly_type": "ASM_A", "quantity": 1}],
             "earliest_start_s": 0.0} | fields  # fmt: skip
    return {"orders": [entry]}


def whole_case_answer(stored: Case, content: dict) -> set[tuple[str, str, str]]:
    """What validating the merged case as a whole says about it (the new order is last)."""
    merged = dataclasses.replace(
        stored,
        orders=Orders(
            stored.orders.orders + tuple(Orders.from_json(content).orders),
            stored.orders.optimization,
            stored.orders.extra,
        ),
    )
    n = len(stored.orders.orders)
    found = set()
    for v in check_case(merged.to_json_files(), source=stored.name).violations:
        where = v.location.replace(f"/orders/{n}", "/orders/0", 1)
        found.add((v.file, where, v.rule))
    return found


@pytest.mark.parametrize(
    ("content", "rule"),
    [
        (order(items=[{"assembly_type": "NOPE", "quantity": 1}]), "id-resolves"),
        (order(earliest_start_s=100.0, latest_finish_s=50.0), "time-window"),
        (order(priority=-2), None),
    ],
)
def test_the_answer_is_the_whole_case_validation(content: dict, rule: str | None):
    store = KnowledgeStore()
    load_case(store, tiny_files())
    stored = read_case(store)
    expected = whole_case_answer(stored, content)
    before = sorted(map(str, store.quads()))
    if not expected:
        submit_orders(store, content)
        return
    with pytest.raises(InvalidInput) as err:
        submit_orders(store, content)
    assert {(v.file, v.location, v.rule) for v in err.value.violations} == expected
    assert rule is None or rule in {r for _, _, r in expected}
    assert sorted(map(str, store.quads())) == before


def test_a_first_order_without_a_transporter_is_refused():
    """`transporter-present` is aimed at the shop floor, but asks whether anything is
    ordered: the first order makes it fail."""
    store = KnowledgeStore()
    load_case(store, tiny_files(transporters=False))
    stored = read_case(store)
    content = order()
    expected = whole_case_answer(stored, content)
    assert ("assembly_equipment.json", "/", "transporter-present") in expected
    with pytest.raises(InvalidInput) as err:
        submit_orders(store, content)
    assert {(v.file, v.location, v.rule) for v in err.value.violations} == expected


def test_later_orders_and_new_settings_are_checked_against_the_case_as_it_is_now():
    store = KnowledgeStore()
    load_case(store, tiny_files())
    for i in range(3):  # each one after the others: its place in the merged case moves
        submit_orders(store, order(id=f"OK_{i}"))
    bad = order(id="LATE", items=[{"assembly_type": "NOPE", "quantity": 1}])
    with pytest.raises(InvalidInput) as err:
        submit_orders(store, bad)
    assert [(v.location, v.rule) for v in err.value.violations] == [
        ("/orders/0/items/0/assembly_type", "id-resolves")
    ]
    settings = copy.deepcopy(order(id="SET"))
    settings["optimization"] = {"objective": "makespan", "time_limit_s": -1}
    with pytest.raises(InvalidInput):
        submit_orders(store, settings)
    assert [o.id for o in read_case(store).orders.orders] == ["ORDER_1", "OK_0", "OK_1", "OK_2"]
    assert isinstance(read_case(store).orders.orders[-1], CustomerOrder)


def test_the_first_order_is_checked_against_the_mapping_prepared_at_the_load():
    """`prepare_orders` maps the stored case without its orders ahead of the first order
    (about 0.1 s on h9, which the first order paid): the order's check finds it memoised."""
    store = KnowledgeStore()
    load_case(store, tiny_files())
    validation._map_without_orders.cache_clear()  # no earlier test's mapping of the case
    prepare_orders(store)
    before = validation._map_without_orders.cache_info()
    submit_orders(store, order())
    after = validation._map_without_orders.cache_info()
    assert (after.hits, after.misses) == (before.hits + 1, before.misses)


def test_the_shapes_sparql_is_one_line():
    """pyshacl checks a query's text before each run in a time that grows with its lines
    times its length: the shapes' queries are made compact when they are read."""
    queries = [
        str(q) for p in (SH.select, SH.ask) for q in validation.shapes_graph().objects(None, p)
    ]
    assert queries
    assert not [q for q in queries if "\n" in q]
