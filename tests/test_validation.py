"""Bad input: each case is a small mutation of the example case, answered with the specific
violation (file, JSON pointer, rule), and a store that already holds the example is left
exactly as it was."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from typing import Any

import pyoxigraph as ox
import pytest

from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.mapping import f, map_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.validation import shacl_violations, validate_case_dir, validate_files
from lmas_kg.knowledge.violations import InvalidInput, Violation
from support.paths import EXAMPLE

BASE = read_json_files(EXAMPLE)

Files = dict[str, Any]

# Positions in the example: station types ST1..ST5 = 0..4; equipment types
# rt1, rt2, rt2_SPARE, rt3, rt3_SPARE, rt4, rt4_SPARE, TRANSPORTER = 0..7; units
# rt1_1..rt1_3 = 0..2, rt2_1, rt2_2 = 3, 4, rt4_1 = 9, TRANSPORTER_1, _2 = 11, 12;
# operations C_1_1..C_1_15 = 0..14; part types BEARING, CASING, ... = 0..


def st(files: Files, i: int) -> dict[str, Any]:
    return files["station_type.json"][i]


def order(files: Files) -> dict[str, Any]:
    return files["customer_order.json"]["orders"][0]


def ops(files: Files) -> list[dict[str, Any]]:
    return files["assembly_type.json"][0]["operations"]


def drop_units(type_id: str) -> Callable[[Files], None]:
    def mutate(files: Files) -> None:
        units = files["assembly_equipment.json"]
        units[:] = [u for u in units if u["equipment_type"] != type_id]

    return mutate


def vehicle(files: Files, i: int, serial: str, manufacturer: str = "ACME") -> None:
    """Give unit `i` a VDA 5050 identity."""
    unit = files["assembly_equipment.json"][i]
    unit["vda5050"] = {"manufacturer": manufacturer, "serial_number": serial}


def second_assembly_type(files: Files) -> None:
    files["assembly_type.json"].append(
        {"id": "PUMP_X", "operations": [{"operation_type": "C_1_1", "base_time_s": 5.0}]}
    )


# (name, mutation, (file, location, rule)); a mutation edits the parsed files in place,
# or returns the files to use (e.g. raw text).
CASES: list[tuple[str, Callable[[Files], Any], tuple[str, str, str]]] = [
    # -- JSON shape ---------------------------------------------------------------------
    (
        "malformed JSON",
        lambda fs: fs.update({"station_type.json": '[{"id": "ST_1",\n  "setup_time_s": }]'}),
        ("station_type.json", "line 2, column 19", "json-syntax"),
    ),
    (
        "missing file",
        lambda fs: fs.pop("assembly_equipment.json"),
        ("assembly_equipment.json", "/", "file-missing"),
    ),
    (
        "rows is a string",
        lambda fs: fs["shop_floor.json"].update(rows="6"),
        ("shop_floor.json", "/rows", "type"),
    ),
    (
        "a list instead of an object",
        lambda fs: fs.update({"shop_floor.json": [BASE["shop_floor.json"]]}),
        ("shop_floor.json", "/", "type"),
    ),
    (
        "speed missing",
        lambda fs: fs["assembly_equipment_type.json"][0].pop("speed_m_s"),
        ("assembly_equipment_type.json", "/0/speed_m_s", "required"),
    ),
    (
        "operations missing",
        lambda fs: fs["assembly_type.json"][0].pop("operations"),
        ("assembly_type.json", "/0/operations", "required"),
    ),
    (
        "unit id breaks the id pattern",
        lambda fs: fs["assembly_equipment.json"][0].update(id="1 rt"),
        ("assembly_equipment.json", "/0/id", "id-pattern"),
    ),
    (
        "operation type breaks the id pattern",
        lambda fs: ops(fs)[2].update(operation_type="C/1/3"),
        ("assembly_type.json", "/0/operations/2/operation_type", "id-pattern"),
    ),
    (
        "duplicate part type id",
        lambda fs: fs["part_type.json"][1].update(id="PART_C_1_BEARING"),
        ("part_type.json", "/1/id", "id-unique"),
    ),
    (
        "duplicate station type id",
        lambda fs: st(fs, 3).update(id="STATION_TYPE_1"),
        ("station_type.json", "/3/id", "id-unique"),
    ),
    (
        "location is not a cell",
        lambda fs: fs["assembly_equipment.json"][2].update(location=[0]),
        ("assembly_equipment.json", "/2/location", "cell-shape"),
    ),
    (
        "resource area of floats",
        lambda fs: fs["shop_floor.json"].update(resource_area=[0.0, 0.5]),
        ("shop_floor.json", "/resource_area", "cell-shape"),
    ),
    (
        "unknown kind",
        lambda fs: fs["assembly_equipment_type.json"][1].update(kind="crane"),
        ("assembly_equipment_type.json", "/1/kind", "kind-allowed"),
    ),
    (
        "base time not finite",
        lambda fs: ops(fs)[4].update(base_time_s=float("nan")),
        ("assembly_type.json", "/0/operations/4/base_time_s", "number-finite"),
    ),
    (
        "quantity is a boolean",
        lambda fs: order(fs)["items"][0].update(quantity=True),
        ("customer_order.json", "/orders/0/items/0/quantity", "type"),
    ),
    (
        "no capabilities",
        lambda fs: st(fs, 1).update(capabilities=[]),
        ("station_type.json", "/1/capabilities", "list-nonempty"),
    ),
    (
        "operation type in two assembly types",
        second_assembly_type,
        ("assembly_type.json", "/1/operations/0/operation_type", "operation-type-unique"),
    ),
    (
        "precedence names another type's operation",
        lambda fs: fs["assembly_type.json"][0]["precedence"].append(["C_1_15", "A_1_1"]),
        ("assembly_type.json", "/0/precedence/18", "precedence-own-operations"),
    ),
    (
        "a part listed twice",
        lambda fs: ops(fs)[4]["parts"].append("PART_C_1_IMPELLER"),
        ("assembly_type.json", "/0/operations/4/parts/2", "duplicate-entry"),
    ),
    (
        "VDA 5050 serial number with a slash",
        lambda fs: vehicle(fs, 2, "AGV/7"),
        ("assembly_equipment.json", "/2/vda5050/serial_number", "vda5050-name"),
    ),
    (
        "VDA 5050 identity without a manufacturer",
        lambda fs: fs["assembly_equipment.json"][2].update(vda5050={"serial_number": "AGV-7"}),
        ("assembly_equipment.json", "/2/vda5050/manufacturer", "required"),
    ),
    # -- SHACL: ids resolve ---------------------------------------------------------------
    (
        "station type needs an unknown equipment type",
        lambda fs: st(fs, 0)["equipment"][1].update(equipment_type="rt9"),
        ("station_type.json", "/0/equipment/1/equipment_type", "id-resolves"),
    ),
    (
        "capability of an unknown operation type",
        lambda fs: st(fs, 2)["capabilities"][0].update(operation_type="C_9_9"),
        ("station_type.json", "/2/capabilities/0/operation_type", "id-resolves"),
    ),
    (
        "unit of an unknown equipment type",
        lambda fs: fs["assembly_equipment.json"][1].update(equipment_type="rt7"),
        ("assembly_equipment.json", "/1/equipment_type", "id-resolves"),
    ),
    (
        "order of an unknown assembly type",
        lambda fs: order(fs)["items"][0].update(assembly_type="PUMP_TYPE_Z_9"),
        ("customer_order.json", "/orders/0/items/0/assembly_type", "id-resolves"),
    ),
    (
        "operation needs an unknown part type",
        lambda fs: ops(fs)[0].update(parts=["PART_MISSING"]),
        ("assembly_type.json", "/0/operations/0/parts/0", "id-resolves"),
    ),
    (
        "spare for an unknown type",
        lambda fs: fs["assembly_equipment_type.json"][2].update(spare_for="rt22"),
        ("assembly_equipment_type.json", "/2/spare_for", "id-resolves"),
    ),
    # -- SHACL: values --------------------------------------------------------------------
    (
        "count zero",
        lambda fs: st(fs, 1)["equipment"][1].update(count=0),
        ("station_type.json", "/1/equipment/1/count", "count-positive"),
    ),
    (
        "quantity zero",
        lambda fs: order(fs)["items"][0].update(quantity=0),
        ("customer_order.json", "/orders/0/items/0/quantity", "quantity-positive"),
    ),
    (
        "negative base time",
        lambda fs: ops(fs)[3].update(base_time_s=-1.0),
        ("assembly_type.json", "/0/operations/3/base_time_s", "time-non-negative"),
    ),
    (
        "negative processing time",
        lambda fs: st(fs, 3)["capabilities"][2].update(processing_time_s=-60.0),
        ("station_type.json", "/3/capabilities/2/processing_time_s", "time-non-negative"),
    ),
    (
        "negative setup time",
        lambda fs: st(fs, 4).update(setup_time_s=-5),
        ("station_type.json", "/4/setup_time_s", "time-non-negative"),
    ),
    (
        "negative earliest start",
        lambda fs: order(fs).update(earliest_start_s=-10.0),
        ("customer_order.json", "/orders/0/earliest_start_s", "time-non-negative"),
    ),
    (
        "speed zero",
        lambda fs: fs["assembly_equipment_type.json"][5].update(speed_m_s=0),
        ("assembly_equipment_type.json", "/5/speed_m_s", "speed-positive"),
    ),
    (
        "cell size zero",
        lambda fs: fs["shop_floor.json"].update(cell_size_m=0.0),
        ("shop_floor.json", "/cell_size_m", "cell-size-positive"),
    ),
    (
        "no rows",
        lambda fs: fs["shop_floor.json"].update(rows=0),
        ("shop_floor.json", "/rows", "grid-size-positive"),
    ),
    (
        "negative mass",
        lambda fs: fs["part_type.json"][3].update(mass_kg=-480.0),
        ("part_type.json", "/3/mass_kg", "mass-positive"),
    ),
    (
        "zero width",
        lambda fs: fs["assembly_type.json"][0].update(dimensions_m=[2.6, 0.0, 1.6]),
        ("assembly_type.json", "/0/dimensions_m/1", "dimensions-positive"),
    ),
    (
        "earliest start after latest finish",
        lambda fs: order(fs).update(earliest_start_s=250000.0),
        ("customer_order.json", "/orders/0/earliest_start_s", "time-window"),
    ),
    (
        "no time to plan",
        lambda fs: fs["customer_order.json"]["optimization"].update(time_limit_s=0),
        ("customer_order.json", "/optimization/time_limit_s", "time-limit-positive"),
    ),
    (
        "unknown objective",
        lambda fs: fs["customer_order.json"]["optimization"].update(objective="fastest"),
        ("customer_order.json", "/optimization/objective", "objective-allowed"),
    ),
    # -- SHACL: structure -----------------------------------------------------------------
    (
        "precedence cycle",
        lambda fs: fs["assembly_type.json"][0]["precedence"].append(["C_1_2", "C_1_1"]),
        ("assembly_type.json", "/0/precedence/18", "precedence-acyclic"),
    ),
    (
        "operation precedes itself",
        lambda fs: fs["assembly_type.json"][0]["precedence"].append(["C_1_7", "C_1_7"]),
        ("assembly_type.json", "/0/precedence/18", "precedence-acyclic"),
    ),
    (
        "unit outside the grid",
        lambda fs: fs["assembly_equipment.json"][4].update(location=[6, 0]),
        ("assembly_equipment.json", "/4/location", "cell-in-grid"),
    ),
    (
        "resource area outside the grid",
        lambda fs: fs["shop_floor.json"].update(resource_area=[0, -1]),
        ("shop_floor.json", "/resource_area", "cell-in-grid"),
    ),
    (
        "station cell outside the grid",
        lambda fs: fs["shop_floor.json"].update(station_cells=[[1, 1], [3, 9]]),
        ("shop_floor.json", "/station_cells/1", "cell-in-grid"),
    ),
    (
        "station cell on the resource area",
        lambda fs: fs["shop_floor.json"].update(station_cells=[[2, 2], [0, 0]]),
        ("shop_floor.json", "/station_cells/1", "station-cell-not-resource-area"),
    ),
    (
        "station type requires a transporter",
        lambda fs: st(fs, 3)["equipment"][1].update(equipment_type="TRANSPORTER"),
        ("station_type.json", "/3/equipment/1/equipment_type", "station-no-transporter"),
    ),
    (
        "station type requires a spare type",
        lambda fs: st(fs, 2)["equipment"][2].update(equipment_type="rt4_SPARE"),
        ("station_type.json", "/2/equipment/2/equipment_type", "station-no-spare"),
    ),
    (
        "spare for a spare",
        lambda fs: fs["assembly_equipment_type.json"][4].update(spare_for="rt2_SPARE"),
        ("assembly_equipment_type.json", "/4/spare_for", "spare-for-non-spare"),
    ),
    (
        "spare for itself",
        lambda fs: fs["assembly_equipment_type.json"][6].update(spare_for="rt4_SPARE"),
        ("assembly_equipment_type.json", "/6/spare_for", "spare-for-non-spare"),
    ),
    (
        "capability listed twice",
        lambda fs: st(fs, 0)["capabilities"].append(
            {"operation_type": "C_1_3", "processing_time_s": 1.0}
        ),
        ("station_type.json", "/0/capabilities/4", "capability-unique"),
    ),
    (
        "equipment type listed twice",
        lambda fs: st(fs, 0)["equipment"].append({"equipment_type": "rt1", "count": 1}),
        ("station_type.json", "/0/equipment/2", "requirement-unique"),
    ),
    (
        "two units under one VDA 5050 identity",
        lambda fs: [vehicle(fs, 0, "AGV-7"), vehicle(fs, 3, "AGV-7")],
        ("assembly_equipment.json", "/3/vda5050/serial_number", "vda5050-identity-unique"),
    ),
    # -- SHACL: can it ever be scheduled? ------------------------------------------------
    (
        "an ordered operation no station type offers",
        lambda fs: st(fs, 4)["capabilities"].pop(2),  # C_1_14 only at STATION_TYPE_5
        ("customer_order.json", "/orders/0/items/0/assembly_type", "offered-by-station"),
    ),
    (
        "not enough units for any capable station type",
        drop_units("rt4"),  # C_1_8 only at STATION_TYPE_3, which needs an rt4
        ("customer_order.json", "/orders/0/items/0/assembly_type", "enough-equipment"),
    ),
    (
        "spare units do not count as equipment",
        lambda fs: [
            u.update(equipment_type="rt4_SPARE")
            for u in fs["assembly_equipment.json"]
            if u["equipment_type"] == "rt4"
        ],
        ("customer_order.json", "/orders/0/items/0/assembly_type", "enough-equipment"),
    ),
    (
        "no transporter",
        drop_units("TRANSPORTER"),
        ("assembly_equipment.json", "/", "transporter-present"),
    ),
]


@pytest.fixture(scope="module")
def loaded() -> tuple[KnowledgeStore, set[ox.Quad]]:
    store = KnowledgeStore()
    load_case(store, EXAMPLE)
    return store, set(store.quads())


def _mutated(mutation: Callable[[Files], Any]) -> Files:
    files = copy.deepcopy(BASE)
    mutation(files)
    return files


def _keys(violations: list[Violation]) -> list[tuple[str, str, str]]:
    return [(v.file, v.location, v.rule) for v in violations]


def test_there_are_enough_distinct_bad_inputs():
    assert len(CASES) >= 25
    assert len({name for name, _, _ in CASES}) == len(CASES)
    assert len({rule for _, _, (_, _, rule) in CASES}) >= 30


@pytest.mark.parametrize(("name", "mutation", "expected"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_reported_and_stores_nothing(name, mutation, expected, loaded):
    store, before = loaded
    files = _mutated(mutation)
    violations = validate_files(files)
    assert expected in _keys(violations), "\n".join(map(str, violations))
    for v in violations:
        assert v.message.endswith(".") and "https://" not in v.message, v
    with pytest.raises(InvalidInput) as caught:
        load_case(store, files)
    assert expected in _keys(caught.value.violations)
    assert set(store.quads()) == before


def test_a_shared_vda5050_identity_names_both_units_and_the_rule():
    def shared(fs: Files) -> None:
        vehicle(fs, 0, "AGV-7")
        vehicle(fs, 3, "AGV-7")
        vehicle(fs, 4, "AGV-7", manufacturer="OTHER")  # another manufacturer's AGV-7: fine

    [v] = [v for v in validate_files(_mutated(shared)) if v.rule == "vda5050-identity-unique"]
    assert v.message == (
        "The unit 'rt2_1' has the VDA 5050 identity ACME/AGV-7 of the unit 'rt1_1'; each "
        "vehicle needs a serial number of its own among its manufacturer's."
    )


def test_messages_name_the_ids_of_the_files():
    files = _mutated(lambda fs: st(fs, 0)["equipment"][1].update(equipment_type="rt9"))
    [v] = [v for v in validate_files(files) if v.rule == "id-resolves"]
    assert "'rt9'" in v.message
    assert str(v) == f"station_type.json  /0/equipment/1/equipment_type  [id-resolves]  {v.message}"


def test_all_violations_are_reported_at_once():
    def two_mistakes(fs: Files) -> None:
        fs["assembly_equipment.json"][0]["location"] = [0, 8]
        order(fs)["items"][0]["quantity"] = -2

    keys = _keys(validate_files(_mutated(two_mistakes)))
    assert ("assembly_equipment.json", "/0/location", "cell-in-grid") in keys
    assert ("customer_order.json", "/orders/0/items/0/quantity", "quantity-positive") in keys


def test_all_shape_violations_are_reported_at_once():
    def three_mistakes(fs: Files) -> None:
        fs["shop_floor.json"].pop("cols")
        fs["part_type.json"][0]["mass_kg"] = "heavy"
        fs["customer_order.json"] = "{oops"

    keys = _keys(validate_files(_mutated(three_mistakes)))
    assert ("shop_floor.json", "/cols", "required") in keys
    assert ("part_type.json", "/0/mass_kg", "type") in keys
    assert ("customer_order.json", "line 1, column 2", "json-syntax") in keys


def test_a_shape_violation_skips_shacl():
    def mistakes(fs: Files) -> None:
        fs["shop_floor.json"]["rows"] = "six"  # shape
        fs["assembly_equipment.json"][0]["equipment_type"] = "nope"  # would be SHACL

    assert [v.rule for v in validate_files(_mutated(mistakes))] == ["type"]


def test_a_case_folder_with_a_broken_file(tmp_path):
    Case.from_json_files(BASE).write(tmp_path)
    (tmp_path / "shop_floor.json").write_bytes(b"\xff\xfe not utf-8")
    (tmp_path / "customer_order.json").unlink()
    keys = {(v.file, v.rule) for v in validate_case_dir(tmp_path)}
    assert keys == {("shop_floor.json", "json-syntax"), ("customer_order.json", "file-missing")}


def test_raw_texts_are_accepted():
    texts = {name: json.dumps(content) for name, content in BASE.items()}
    assert validate_files(texts) == []


def _without(triples: list[ox.Triple], predicate: str) -> list[ox.Triple]:
    return [t for t in triples if t.predicate != f(predicate)]


def test_shapes_also_guard_rdf_that_bypassed_the_json_check():
    """Rules the JSON stage already enforces hold in the shapes too (data from elsewhere)."""
    mapped = map_case(Case.from_json_files(BASE))
    c11 = ox.NamedNode("https://w3id.org/lmas-kg/id/operation-type/C_1_11")
    other = ox.NamedNode("https://w3id.org/lmas-kg/id/assembly-type/PUMP_X")
    mapped.triples = [
        *_without(mapped.triples, "hasEquipmentKind"),
        ox.Triple(
            other,
            ox.NamedNode("http://www.w3.org/1999/02/22-rdf-syntax-ns#type"),
            f("AssemblyType"),
        ),
        ox.Triple(other, f("hasOperationType"), c11),
    ]
    rules = {v.rule for v in shacl_violations(mapped)}
    assert {"kind-allowed", "operation-type-unique", "precedence-own-operations"} <= rules


def _rules_and_messages(violations: list[Violation], rule: str) -> list[tuple[str, str]]:
    return [(v.location, v.message) for v in violations if v.rule == rule]


def test_every_repeated_listing_is_reported_but_not_the_first():
    def three_times(fs: Files) -> None:
        for time_s in (1.0, 2.0):
            st(fs, 0)["capabilities"].append(
                {"operation_type": "C_1_3", "processing_time_s": time_s}
            )
        st(fs, 1)["equipment"].append({"equipment_type": "rt3", "count": 1})

    violations = validate_files(_mutated(three_times))
    capabilities = _rules_and_messages(violations, "capability-unique")
    assert [where for where, _ in capabilities] == ["/0/capabilities/4", "/0/capabilities/5"]
    assert all("'C_1_3'" in message for _, message in capabilities)
    requirements = _rules_and_messages(violations, "requirement-unique")
    assert [where for where, _ in requirements] == ["/1/equipment/2"]
    assert "equipment type 'rt3';" in requirements[0][1]


def test_enough_equipment_names_only_the_operations_no_buildable_station_type_offers():
    # Without rt4 units STATION_TYPE_3 cannot be built: C_1_8 is offered there only,
    # C_1_9 and C_1_10 also at STATION_TYPE_5 and STATION_TYPE_4, which can.
    messages = [
        m
        for _, m in _rules_and_messages(
            validate_files(_mutated(drop_units("rt4"))), "enough-equipment"
        )
    ]
    assert len(messages) == 1 and "'C_1_8'" in messages[0]


def test_enough_equipment_compares_the_count_with_the_units():
    # STATION_TYPE_2 needs two rt3 units; with one left only its own operations fail
    # (C_1_4 is offered by STATION_TYPE_1 too).
    def one_rt3(fs: Files) -> None:
        units = fs["assembly_equipment.json"]
        units.remove(next(u for u in units if u["equipment_type"] == "rt3"))

    messages = _rules_and_messages(validate_files(_mutated(one_rt3)), "enough-equipment")
    named = sorted(m.split("'")[1] for _, m in messages)
    assert named == ["C_1_5", "C_1_6", "C_1_7"]


def test_a_station_type_asking_for_more_units_than_there_are_is_its_own_error():
    # STATION_TYPE_2 needs two rt3 units and one is left: the error is in station_type.json
    # at that requirement, with the numbers; the orders it then cannot serve come after it.
    def one_rt3(fs: Files) -> None:
        units = fs["assembly_equipment.json"]
        units.remove(next(u for u in units if u["equipment_type"] == "rt3"))

    violations = validate_files(_mutated(one_rt3))
    first = violations[0]
    assert (first.file, first.location, first.rule) == (
        "station_type.json",
        "/1/equipment/1",
        "equipment-available",
    )
    assert "'STATION_TYPE_2'" in first.message and "'rt3'" in first.message
    assert "needs 2 unit(s)" in first.message and "has 1" in first.message
    assert [v.rule for v in violations[1:]] == ["enough-equipment"] * 3
    assert all(v.file == "customer_order.json" for v in violations[1:])


def test_the_data_graph_holds_the_case_and_the_ontology_class_membership_only():
    from lmas_kg.knowledge.validation import class_membership, data_store

    rdf_type = ox.NamedNode("http://www.w3.org/1999/02/22-rdf-syntax-ns#type")
    subclass = ox.NamedNode("http://www.w3.org/2000/01/rdf-schema#subClassOf")
    membership = class_membership()
    assert {t.predicate for t in membership} == {rdf_type, subclass}
    assert ox.Triple(f("TransporterKind"), rdf_type, f("EquipmentKind")) in membership
    mapped = map_case(Case.from_json_files(BASE))
    store = data_store(mapped.triples)
    assert len(store) == len(set(mapped.triples) | set(membership))


def test_the_shapes_answer_the_same_under_rdflib_sparql():
    """The shapes are plain SHACL + SPARQL: pyshacl over an rdflib graph (rdflib's SPARQL
    engine) reports exactly what it reports over the Oxigraph store validation uses."""
    import pyshacl
    import rdflib

    from lmas_kg.knowledge.validation import _to_rdflib, class_membership, data_store, shapes_graph

    def mistakes(fs: Files) -> None:
        st(fs, 0)["capabilities"].append({"operation_type": "C_1_3", "processing_time_s": 1.0})
        st(fs, 3)["equipment"][1].update(equipment_type="TRANSPORTER")
        fs["assembly_equipment_type.json"][4].update(spare_for="rt2_SPARE")
        fs["assembly_type.json"][0]["precedence"].append(["C_1_2", "C_1_1"])
        fs["shop_floor.json"].update(station_cells=[[2, 2], [0, 0], [3, 9]])
        drop_units("rt4")(fs)

    mapped = map_case(Case.from_json_files(_mutated(mistakes)))
    graph = rdflib.Graph()
    for t in [*mapped.triples, *class_membership()]:
        graph.add((_to_rdflib(t.subject), _to_rdflib(t.predicate), _to_rdflib(t.object)))

    def results(data: Any) -> set[tuple[Any, ...]]:
        _, report, _ = pyshacl.validate(data, shacl_graph=shapes_graph(), inference="none")
        sh = rdflib.Namespace("http://www.w3.org/ns/shacl#")
        return {
            tuple(
                report.value(r, p) for p in (sh.sourceShape, sh.focusNode, sh.resultPath, sh.value)
            )
            for r in report.subjects(rdflib.RDF.type, sh.ValidationResult)
        }

    found = results(graph)
    assert len(found) >= 6
    assert found == results(data_store(mapped.triples))
