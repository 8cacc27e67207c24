"""The seven files -> the knowledge graph -> the seven files, on a real Oxigraph store."""

from __future__ import annotations

import copy
import json
import random
import time
from typing import Any

import pytest

from lmas_kg.cli.validate import run_validate
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.loading import export_case, load_case, read_case, submit_orders
from lmas_kg.knowledge.mapping import case_to_triples, triples_to_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.validation import ontology_graph, validate_files
from lmas_kg.knowledge.violations import InvalidInput
from support.paths import EXAMPLE


@pytest.fixture
def files() -> dict[str, Any]:
    return read_json_files(EXAMPLE)


def _knowledge(store: KnowledgeStore) -> set:
    return set(store.quads(ns.KNOWLEDGE_GRAPH))


def test_the_example_case_is_valid(files):
    assert validate_files(files) == []


def test_export_reproduces_the_example_files(store, files, tmp_path):
    load_case(store, EXAMPLE)
    export_case(store, tmp_path)
    assert read_json_files(tmp_path) == files
    for name in files:  # the example is written the way export writes
        assert (tmp_path / name).read_text() == (EXAMPLE / name).read_text()


def test_triples_alone_give_the_case_back(files):
    case = Case.from_json_files(files)
    assert triples_to_case(case_to_triples(case)).to_json_files() == files


def test_extra_fields_are_kept_everywhere(store, files, tmp_path):
    extra = {"note": "kept ✓", "nested": {"a": [1, 2.5, None, True]}}
    files["shop_floor.json"]["owner"] = "hall 3"
    files["part_type.json"][0]["supplier"] = {"name": "Ebara", "lead_time_days": 14}
    files["assembly_type.json"][0]["drawing"] = "DWG-77"
    files["assembly_type.json"][0]["operations"][3]["work_instruction"] = extra
    files["assembly_equipment_type.json"][1]["vendor"] = "KUKA"
    files["station_type.json"][2]["color"] = "blue"
    files["station_type.json"][2]["equipment"][1]["note"] = "calibrated"
    files["station_type.json"][2]["capabilities"][0]["quality"] = 0.99
    files["assembly_equipment.json"][4]["serial"] = "SN-0004"
    files["customer_order.json"]["orders"][0]["contract"] = "C-2026-1"
    files["customer_order.json"]["orders"][0]["items"][0]["color"] = "RAL 5015"
    files["customer_order.json"]["optimization"]["threads"] = 8
    files["customer_order.json"]["generated_by"] = extra
    load_case(store, files)
    export_case(store, tmp_path)
    assert read_json_files(tmp_path) == files


def test_a_units_vda5050_identity_is_knowledge_and_comes_back(store, files, tmp_path):
    identity = {"manufacturer": "ACME", "serial_number": "AGV-0042"}
    files["assembly_equipment.json"][2]["vda5050"] = identity
    load_case(store, files)
    unit = ns.instance_iri("equipment", files["assembly_equipment.json"][2]["id"])

    def values(name: str) -> list[str]:
        return [o.value for o in store.objects(unit, ns.FLERMO + name, ns.KNOWLEDGE_GRAPH)]

    assert (values("vdaManufacturer"), values("vdaSerialNumber")) == (["ACME"], ["AGV-0042"])
    assert values("extraFields") == []  # a property of the unit, not an extra field
    assert read_case(store).equipment[2].vda5050 is not None
    export_case(store, tmp_path)
    assert read_json_files(tmp_path) == files


def test_order_of_lists_that_carry_meaning_is_kept(store, files):
    ops = files["assembly_type.json"][0]["operations"]
    ops.reverse()
    position = {op["operation_type"]: k for k, op in enumerate(ops)}
    # precedence is a set of edges, exported ordered by the positions of its operations
    files["assembly_type.json"][0]["precedence"].sort(
        key=lambda e: (position[e[0]], position[e[1]])
    )
    caps = files["station_type.json"][1]["capabilities"]
    caps.reverse()
    files["station_type.json"][2]["equipment"].reverse()
    order = files["customer_order.json"]["orders"][0]
    order["items"] = [
        {"assembly_type": "PUMP_TYPE_C_1", "quantity": 2},
        {"assembly_type": "PUMP_TYPE_C_1", "quantity": 1, "tag": "second"},
    ]
    load_case(store, files)
    assert read_case(store).to_json_files() == files


def test_set_like_lists_come_back_in_canonical_order(store, files):
    shuffled = copy.deepcopy(files)
    rng = random.Random(7)
    for name in ("part_type.json", "assembly_equipment_type.json", "assembly_equipment.json"):
        rng.shuffle(shuffled[name])
    rng.shuffle(shuffled["assembly_type.json"][0]["precedence"])
    load_case(store, shuffled)
    assert read_case(store).to_json_files() == files  # the example is in canonical order


def test_station_cells_round_trip(store, files):
    files["shop_floor.json"]["station_cells"] = [[1, 1], [2, 4], [5, 5]]
    load_case(store, files)
    assert read_case(store).to_json_files() == files


def test_loading_a_new_case_replaces_the_old_one(store, files):
    load_case(store, files)
    files["shop_floor.json"]["id"] = "SHOP_FLOOR_2"
    load_case(store, files)
    assert read_case(store).shop_floor.id == "SHOP_FLOOR_2"
    assert not store.ask(
        f"ASK {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{ id:shop-floor\\/SHOP_FLOOR_1 ?p ?o }} }}"
    )


def test_instances_follow_the_vocabulary(store):
    load_case(store, EXAMPLE)
    ask = store.ask
    assert ask(
        "ASK { <https://w3id.org/lmas-kg/id/equipment/rt1_1> a flermo:AssemblyEquipment ;"
        " flermo:ofEquipmentType <https://w3id.org/lmas-kg/id/equipment-type/rt1> ;"
        ' dcterms:identifier "rt1_1" ;'
        " flermo:initialLocation <https://w3id.org/lmas-kg/id/cell/0_0> }"
    )
    assert ask("ASK { <https://w3id.org/lmas-kg/id/equipment/TRANSPORTER_1> a flermo:Transporter }")
    assert ask(
        "ASK { <https://w3id.org/lmas-kg/id/station-type/STATION_TYPE_1> a flermo:StationType ;"
        " flermo:hasCapability [ flermo:operationType"
        " <https://w3id.org/lmas-kg/id/operation-type/C_1_1> ;"
        " flermo:processingTimeS 600.0e0 ] }"
    )
    assert ask(
        "ASK { <https://w3id.org/lmas-kg/id/cell/5_5> a flermo:Cell ; flermo:row 5 ; flermo:col 5 }"
    )
    assert ask(
        "ASK { <https://w3id.org/lmas-kg/id/operation-type/C_1_1> flermo:precedes"
        " <https://w3id.org/lmas-kg/id/operation-type/C_1_2> }"
    )
    assert ask(
        "ASK { <https://w3id.org/lmas-kg/id/equipment-type/rt2_SPARE> flermo:spareFor"
        " <https://w3id.org/lmas-kg/id/equipment-type/rt2> ;"
        " flermo:hasEquipmentKind flermo:Robot }"
    )


def test_an_order_derives_assemblies_operations_and_parts(store):
    load_case(store, EXAMPLE)
    rows = store.select(
        "SELECT ?op WHERE { ?op a flermo:Operation ; flermo:ofAssembly ?a . "
        '?a dcterms:identifier "AH-0" ; flermo:forOrder/dcterms:identifier "ORDER_1" ; '
        'flermo:ofAssemblyType/dcterms:identifier "PUMP_TYPE_C_1" }'
    )
    ids = sorted(r["op"].value.rsplit("/", 1)[1] for r in rows)
    assert len(ids) == 15
    assert "AH-0-OP-C_1_9" in ids
    assert store.ask(
        "ASK { ?s a flermo:SubAssembly ;"
        " flermo:ofAssembly <https://w3id.org/lmas-kg/id/assembly/AH-0> }"
    )
    parts = store.select(
        "SELECT ?p WHERE { <https://w3id.org/lmas-kg/id/operation/AH-0-OP-C_1_5>"
        " flermo:usesPart ?p ."
        " ?p a flermo:Part ; flermo:partOf <https://w3id.org/lmas-kg/id/assembly/AH-0> ;"
        " flermo:ofPartType ?t }"
    )
    assert len(parts) == 2


def test_every_term_used_is_declared_in_the_ontology(files):
    from rdflib import RDF, URIRef

    onto = ontology_graph()
    used = set()
    for t in case_to_triples(Case.from_json_files(files)):
        used.add(t.predicate.value)
        if t.predicate.value == str(RDF.type):
            used.add(t.object.value)
    flermo = {u for u in used if u.startswith(ns.FLERMO)}
    assert flermo
    undeclared = [u for u in flermo if (URIRef(u), RDF.type, None) not in onto]
    assert undeclared == []


def test_submitted_orders_continue_the_assembly_numbering(store):
    load_case(store, EXAMPLE)
    created = submit_orders(
        store,
        json.dumps(
            {
                "orders": [
                    {
                        "id": "ORDER_2",
                        "customer": "Bravo",
                        "items": [{"assembly_type": "PUMP_TYPE_C_1", "quantity": 2}],
                        "earliest_start_s": 3600.0,
                    }
                ]
            }
        ),
    )
    assert [a.id for a in created] == ["AH-1", "AH-2"]
    assert {a.order for a in created} == {"ORDER_2"}
    case = read_case(store)
    assert [o.id for o in case.orders.orders] == ["ORDER_1", "ORDER_2"]
    assert case.orders.optimization.time_limit_s == 60.0  # settings kept
    assert store.ask(
        "ASK { <https://w3id.org/lmas-kg/id/operation/AH-2-OP-C_1_15> flermo:ofAssembly"
        " <https://w3id.org/lmas-kg/id/assembly/AH-2> }"
    )
    more = submit_orders(
        store,
        {
            "orders": [
                {"id": "ORDER_3", "items": [{"assembly_type": "PUMP_TYPE_C_1", "quantity": 1}]}
            ],
            "optimization": {"objective": "makespan", "time_limit_s": 5.0},
        },
    )
    assert [a.id for a in more] == ["AH-3"]
    assert read_case(store).orders.optimization.time_limit_s == 5.0
    assert [a.id for a in read_case(store).assemblies()] == ["AH-0", "AH-1", "AH-2", "AH-3"]


def test_a_rejected_order_changes_nothing(store):
    load_case(store, EXAMPLE)
    before = set(store.quads())
    bad = {
        "orders": [
            {"id": "ORDER_1", "items": [{"assembly_type": "PUMP_TYPE_C_1", "quantity": 1}]},
            {"id": "ORDER_9", "items": [{"assembly_type": "PUMP_TYPE_Z", "quantity": 1}]},
        ]
    }
    with pytest.raises(InvalidInput) as caught:
        submit_orders(store, bad)
    found = {(v.file, v.location, v.rule) for v in caught.value.violations}
    assert found == {
        ("customer_order.json", "/orders/0/id", "order-id-new"),
        ("customer_order.json", "/orders/1/items/0/assembly_type", "id-resolves"),
    }
    assert set(store.quads()) == before


def test_a_failed_load_leaves_the_previous_case(store, files):
    load_case(store, EXAMPLE)
    before = _knowledge(store)
    files["station_type.json"][0]["equipment"][0]["count"] = 0
    with pytest.raises(InvalidInput):
        load_case(store, files)
    assert _knowledge(store) == before


def test_run_validate_reports_a_valid_case(capsys):
    assert run_validate(EXAMPLE) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"✓ {EXAMPLE}: valid (")
    assert "triples)" in out


def test_run_validate_lists_violations_and_returns_1(tmp_path, files, capsys):
    files["assembly_equipment.json"][0]["equipment_type"] = "rt99"
    Case.from_json_files(files).write(tmp_path)
    (tmp_path / "part_type.json").unlink()
    assert run_validate(tmp_path) == 1
    out = capsys.readouterr().out
    assert "part_type.json  /  [file-missing]" in out


def test_run_validate_on_a_missing_folder_is_no_traceback(tmp_path, capsys):
    assert run_validate(tmp_path / "nowhere") == 1
    assert "[case-folder-missing]" in capsys.readouterr().out


def _large_case() -> dict[str, Any]:
    """All nine pump types (about 140 operation types), two of each ordered."""
    from lmas_kg.generator.pumps import catalogue

    types = list(catalogue().values())
    files: dict[str, Any] = {
        "shop_floor.json": {
            "id": "SF",
            "rows": 12,
            "cols": 12,
            "cell_size_m": 5.0,
            "resource_area": [0, 0],
        },
        "part_type.json": [],
        "assembly_type.json": [],
        "assembly_equipment_type.json": [
            {"id": f"rt{k}", "kind": "robot", "speed_m_s": 0.8} for k in range(1, 5)
        ]
        + [{"id": "TR", "kind": "transporter", "speed_m_s": 1.0}],
        "station_type.json": [],
        "assembly_equipment.json": [
            {"id": f"rt{k}_{n}", "equipment_type": f"rt{k}", "location": [0, 0]}
            for k in range(1, 5)
            for n in range(3)
        ]
        + [{"id": "TR_1", "equipment_type": "TR", "location": [0, 0]}],
        "customer_order.json": {"orders": [], "optimization": {"time_limit_s": 10}},
    }
    for t in types:
        files["assembly_type.json"].append(
            {
                "id": t.id,
                "operations": [
                    {"operation_type": o.operation_type, "base_time_s": o.base_time_s}
                    for o in t.operations
                ],
                "precedence": [list(e) for e in t.precedence],
            }
        )
        ops = [o.operation_type for o in t.operations]
        for k in range(0, len(ops), 4):
            files["station_type.json"].append(
                {
                    "id": f"ST_{t.id}_{k}",
                    "setup_time_s": 300.0,
                    "equipment": [{"equipment_type": f"rt{1 + k % 4}", "count": 2}],
                    "capabilities": [
                        {"operation_type": op, "processing_time_s": 600.0} for op in ops[k : k + 4]
                    ],
                }
            )
        files["customer_order.json"]["orders"].append(
            {"id": f"O_{t.id}", "items": [{"assembly_type": t.id, "quantity": 2}]}
        )
    return files


def test_a_case_of_140_operation_types_validates_in_under_two_seconds():
    files = _large_case()
    assert validate_files(files) == []  # warms the caches: shapes, ontology, query parses
    timings = []
    for _ in range(2):  # the better of two, so a busy machine does not decide
        start = time.perf_counter()
        validate_files(files)
        timings.append(time.perf_counter() - start)
    assert min(timings) < 2.0


@pytest.mark.slow
def test_hermit_finds_holontology_with_the_example_case_consistent(tmp_path, files):
    import shutil

    import owlready2

    from lmas_kg.knowledge.ontology import standalone_ontology_graph
    from lmas_kg.knowledge.validation import _to_rdflib

    files["customer_order.json"]["generated_by"] = {"tool": "test"}  # the untyped file node
    graph = standalone_ontology_graph()
    for t in case_to_triples(Case.from_json_files(files)):
        graph.add((_to_rdflib(t.subject), _to_rdflib(t.predicate), _to_rdflib(t.object)))
    path = tmp_path / "holontology-with-case.owl"
    graph.serialize(destination=path, format="xml", encoding="utf-8")
    owlready2.JAVA_EXE = shutil.which("java") or "/usr/bin/java"
    world = owlready2.World()
    onto = world.get_ontology(path.as_uri()).load()
    with onto:  # raises OwlReadyInconsistentOntologyError when inconsistent
        owlready2.sync_reasoner_hermit(world, infer_property_values=False, debug=0)
    assert list(world.inconsistent_classes()) == []
    transporter = world[ns.FLERMO + "Transporter"]
    assert transporter in world[ns.ID + "equipment/TRANSPORTER_2"].INDIRECT_is_a
