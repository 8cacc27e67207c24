"""Competency questions (thesis 6.1.1 (a)-(e)): Holontology answers yes, MASON and MSDL match
thesis table 8, the modern peers answer, and the ABox queries answer about a loaded case."""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import pyoxigraph as ox
import pytest

from lmas_kg.cli.competency import add_competency_parser
from lmas_kg.knowledge import competency as cq
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.resources import query
from lmas_kg.knowledge.store import KnowledgeStore
from support.paths import EXAMPLE, FIXTURES

F, H = ns.FLERMO, ns.HOL
REFERENCE = cq.reference_dir()
needs_reference = pytest.mark.skipif(
    not REFERENCE.is_dir(), reason=f"reference ontologies not found at {REFERENCE}"
)
QUESTION_KEYS = [q.key for q in cq.QUESTIONS]


def _local(iri: str) -> str:
    return iri.rsplit("#", 1)[-1].rsplit("/", 1)[-1]


@pytest.fixture(scope="module")
def table() -> list[cq.Row]:
    return cq.competency_table(REFERENCE)


@pytest.fixture(scope="module")
def holontology() -> dict[str, cq.Answer]:
    return cq.ask_all(cq.load_ontology(cq.holontology_files()), "holontology")


# -- TBox: Holontology ------------------------------------------------------------------------

HOLONTOLOGY_EXPECTED = {
    "a": {F + "Transport", F + "Transporter"},
    "b": {F + "EquipmentMove", F + "toStation"},
    "c": {F + "Station", F + "DeviceCombination"},
    "d": {H + "ResourceTimeline", H + "Schedule"},
    "e": {F + "Cell", F + "ShopFloor"},
}


@pytest.mark.parametrize("key", QUESTION_KEYS)
def test_holontology_answers_yes_with_the_expected_terms(holontology, key):
    answer = holontology[key]
    assert answer.status == "live" and answer.yes
    assert set(answer.iris) == HOLONTOLOGY_EXPECTED[key]


def test_every_competency_query_starts_with_a_comment_saying_what_it_answers():
    folders = ("holontology", "mason", "msdl", "saref4inma", "iof")
    for folder in folders:
        for q in cq.QUESTIONS:
            text = query(f"competency/{folder}/{q.name}.rq")
            assert text.startswith(f"# Competency question ({q.key})"), (folder, q.name)
    for path in cq.ABOX_QUERIES.values():
        assert query(path).startswith("# ABox competency question"), path


def test_the_queries_run_in_the_store_over_the_ontology_graph(holontology):
    store = KnowledgeStore()
    for q in cq.QUESTIONS:
        rows = store.select(query(f"competency/holontology/{q.name}.rq"))
        assert {r["term"].value for r in rows} == HOLONTOLOGY_EXPECTED[q.key]


def test_the_questions_are_answered_structurally_not_by_name():
    """Renaming the answering terms does not change the answers; removing the structure does."""
    store = cq.load_ontology(cq.holontology_files())
    renamed = ox.Store()
    renames = {F + "Transport": "urn:x:T1", F + "Station": "urn:x:S1", F + "ShopFloor": "urn:x:F1"}
    for quad in store:
        terms = [
            ox.NamedNode(renames[t.value])
            if isinstance(t, ox.NamedNode) and t.value in renames
            else t
            for t in (quad.subject, quad.predicate, quad.object)
        ]
        if quad.predicate.value == ns.RDFS + "label" and quad.subject.value in renames:
            continue
        renamed.add(ox.Quad(*terms))
    answers = cq.ask_all(renamed, "holontology")
    assert "urn:x:T1" in answers["a"].iris
    assert "urn:x:S1" in answers["c"].iris
    assert "urn:x:F1" in answers["e"].iris
    # a station without a lifetime is no temporary station
    store.update(
        f"DELETE WHERE {{ ?p <{ns.RDFS}domain> <{F}Station> ; a <{ns.OWL}DatatypeProperty> }}"
    )
    assert not cq.ask(store, "holontology", cq.QUESTIONS[2]).yes


# -- TBox: reference ontologies -----------------------------------------------------------------

THESIS_TERMS = {
    ("mason", "a"): "Handling",
    ("mason", "d"): "HumanOperation",
    ("mason", "e"): "ShopFloor",
    ("msdl", "a"): "StockMaterial",
}


@needs_reference
@pytest.mark.parametrize("column", ["mason", "msdl"])
@pytest.mark.parametrize("key", QUESTION_KEYS)
def test_mason_and_msdl_match_thesis_table_8(table, column, key):
    answer = next(r for r in table if r.question.key == key).answers[column]
    assert answer.status == "live"
    assert answer.yes == bool(cq.THESIS_TABLE_8[column][key])
    if (column, key) in THESIS_TERMS:
        assert THESIS_TERMS[(column, key)] in {_local(i) for i in answer.iris}


@needs_reference
def test_mason_and_msdl_agree_with_the_thesis_in_all_ten_cells(table):
    agreement = cq.thesis_agreement(table)
    assert len(agreement) == 10
    assert all(live == thesis for _, _, live, thesis in agreement)


@needs_reference
def test_the_modern_peers_answer_without_error(table):
    expected = {
        "saref4inma": {"a": True, "b": False, "c": False, "d": False, "e": True},
        "iof": {"a": True, "b": True, "c": True, "d": True, "e": True},
    }
    for column, answers in expected.items():
        for row in table:
            answer = row.answers[column]
            assert answer.status == "live", (column, row.question.key, answer.detail)
            assert answer.yes == answers[row.question.key], (column, row.question.key)
    by_key = {r.question.key: r for r in table}
    assert "Area" in by_key["e"].answers["saref4inma"].terms
    assert "MaterialLocationChangeProcess" in by_key["a"].answers["iof"].terms
    assert "PieceOfEquipment" in by_key["b"].answers["iof"].terms


@needs_reference
def test_the_printed_table_shows_all_columns_side_by_side(table):
    text = cq.format_table(table)
    header = text.splitlines()[0]
    titles = ["MASON", "MSDL", "BaSyS*", "MaRCO*", "SAREF4INMA", "IOF Core", "Holontology"]
    positions = [header.index(t) for t in titles]
    assert positions == sorted(positions)
    assert "yes: Handling" in text and "yes: StockMaterial" in text
    assert "yes: C2Transport" in text and "Area/Site/Cell" in text
    report = cq.format_report(table, REFERENCE)
    assert "agree with thesis table 8 in 10 of 10" in report


def test_published_columns_are_the_thesis_table(table):
    by_key = {r.question.key: r for r in table}
    assert by_key["a"].answers["basys"].terms == ("C2Transport",)
    assert by_key["b"].answers["basys"].terms == ("C2 MoveToPos",)
    assert by_key["c"].answers["marco"].terms == (
        "DeviceCombination",
        "RealDeviceCombination",
        "Station",
    )
    assert not by_key["d"].answers["marco"].yes
    assert all(r.answers["basys"].status == "published" for r in table)


def test_a_missing_reference_dir_shows_mason_and_msdl_as_published(tmp_path):
    missing = tmp_path / "nowhere"
    rows = cq.competency_table(missing)
    by_key = {r.question.key: r for r in rows}
    for key in ("mason", "msdl"):
        assert all(r.answers[key].status == "published" for r in rows)
    assert by_key["a"].answers["mason"].terms == ("Handling",)
    assert by_key["a"].answers["msdl"].terms == ("Stock Material",)
    assert not by_key["b"].answers["mason"].yes
    assert all(r.answers["iof"].status == "missing" for r in rows)
    assert all(r.answers["holontology"].yes for r in rows)
    text = cq.format_table(rows)
    assert "MASON*" in text and "MSDL*" in text and "MaRCO*" in text
    assert "IOF Core" not in text and "SAREF4INMA" not in text
    report = cq.format_report(rows, missing)
    flat = report.replace("\n", " ")
    assert f"folder {missing} is missing" in flat
    assert "or its file was not found" in flat
    assert "agree with thesis table 8" not in flat  # nothing was asked live


@needs_reference
def test_present_reference_files_are_answered_live(table):
    assert all(r.answers["mason"].status == "live" for r in table)
    assert "MASON*" not in cq.format_table(table)


# -- command line -----------------------------------------------------------------------------


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_competency_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["competency", *argv])


def test_cli_prints_the_table(capsys, tmp_path):
    args = _args("--reference-dir", str(REFERENCE if REFERENCE.is_dir() else tmp_path))
    assert args.handler(args) == 0
    out = capsys.readouterr().out
    assert "(e)" in out and "yes: Cell, ShopFloor" in out


@pytest.mark.parametrize(
    "fmt, suffix", [(ox.RdfFormat.RDF_XML, ".owl"), (ox.RdfFormat.TURTLE, ".ttl")]
)
def test_cli_evaluates_an_ontology_file(capsys, tmp_path, fmt, suffix):
    store = cq.load_ontology(cq.holontology_files())
    merged = tmp_path / f"holontology{suffix}"
    merged.write_bytes(store.dump(format=fmt, from_graph=ox.DefaultGraph()))
    args = _args("--ontology", str(merged), "--reference-dir", str(tmp_path / "none"))
    assert args.handler(args) == 0
    out = capsys.readouterr().out
    assert f"Holontology (holontology{suffix})" in out
    assert "ResourceTimeline" in out and "(not found)" not in out


def test_cli_reports_a_bad_ontology_file_without_traceback(capsys, tmp_path):
    args = _args("--ontology", str(tmp_path / "absent.owl"))
    assert args.handler(args) == 1
    assert "no such file" in capsys.readouterr().out
    bad = tmp_path / "bad.owl"
    bad.write_text("this is not RDF")
    args = _args("--ontology", str(bad))
    assert args.handler(args) == 1
    assert "not RDF/XML or Turtle" in capsys.readouterr().out


# -- ABox: a loaded case ----------------------------------------------------------------------


def _load(store: KnowledgeStore, path: Path, graph: str) -> None:
    triples = ox.parse(path=str(path), format=ox.RdfFormat.TURTLE)
    store.add_quads(ox.Quad(t.subject, t.predicate, t.object, ox.NamedNode(graph)) for t in triples)


@pytest.fixture
def abox() -> KnowledgeStore:
    store = KnowledgeStore()
    _load(store, FIXTURES / "competency_abox.ttl", ns.KNOWLEDGE_GRAPH)
    _load(store, FIXTURES / "competency_abox_plan.ttl", ns.PLAN_GRAPH)
    return store


def _values(rows, *names):
    return [tuple(None if r[n] is None else r[n].value for n in names) for r in rows]


def test_abox_a_transporters(abox):
    rows = cq.abox_answers(abox, "a")["a"]
    assert _values(rows, "id", "row", "col", "plannedTransports") == [
        ("T_1", "0", "0", "1"),
        ("T_2", "0", "0", "0"),
    ]


def test_abox_b_every_unit_is_mobile_with_a_destination_rule(abox):
    rows = cq.abox_answers(abox, "b")["b"]
    by_id = {r["id"].value: r for r in rows}
    assert set(by_id) == {"rt1_1", "rt2_1", "rt2_2", "rt2_SPARE_1", "T_1", "T_2"}
    assert "between station cells" in by_id["T_1"]["destinations"].value
    assert "failed unit" in by_id["rt2_SPARE_1"]["destinations"].value
    assert "station can be formed" in by_id["rt2_2"]["destinations"].value
    assert {r["stationCells"].value for r in rows} == {"11"}
    assert by_id["rt1_1"]["plannedToCell"].value == ns.cell_iri(2, 3)
    assert by_id["rt2_2"]["plannedToCell"] is None


def test_abox_c_formable_stations_default_to_every_cell_but_the_resource_area(abox):
    rows = cq.abox_answers(abox, "c")["c"]
    assert {r["id"].value for r in rows} == {"STATION_OK"}
    cells = {(int(r["row"].value), int(r["col"].value)) for r in rows}
    assert cells == {(r, c) for r in range(3) for c in range(4)} - {(0, 0)}
    assert all(
        r["cell"].value == ns.cell_iri(int(r["row"].value), int(r["col"].value)) for r in rows
    )


def test_abox_c_station_cells_restrict_where_stations_form(abox):
    floor = ns.instance_iri("shop-floor", "SHOP_FLOOR_1")
    abox.update(
        f"INSERT DATA {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{ "
        f"<{floor}> flermo:stationCell <{ns.cell_iri(1, 2)}> , <{ns.cell_iri(2, 3)}> . "
        f"<{ns.cell_iri(1, 2)}> a flermo:Cell ; flermo:row 1 ; flermo:col 2 . }} }}"
    )
    rows = cq.abox_answers(abox, "c")["c"]
    assert _values(rows, "id", "row", "col") == [("STATION_OK", "1", "2"), ("STATION_OK", "2", "3")]


def test_abox_c_spares_and_missing_units_do_not_count(abox):
    # without rt2_2 only one non-spare rt2 unit is left (the spare rt2_SPARE_1 does not count)
    unit = ns.instance_iri("equipment", "rt2_2")
    abox.update(f"DELETE WHERE {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{ <{unit}> ?p ?o }} }}")
    assert cq.abox_answers(abox, "c")["c"] == []


def test_abox_d_schedules_per_resource(abox):
    rows = cq.abox_answers(abox, "d")["d"]
    got = {
        (_local(r["resource"].value), _local(r["resourceClass"].value), r["activities"].value)
        for r in rows
    }
    assert got == {
        ("ST-0", "Station", "1"),
        ("T_1", "AssemblyEquipment", "1"),
        ("rt1_1", "AssemblyEquipment", "1"),
    }
    station = next(r for r in rows if _local(r["resource"].value) == "ST-0")
    assert float(station["firstStart"].value) == 400.0 and float(station["lastEnd"].value) == 1200.0
    assert {r["status"].value for r in rows} == {"OPTIMAL"}


def test_abox_d_no_plan_no_rows(abox):
    abox.clear_graph(ns.PLAN_GRAPH)
    assert cq.abox_answers(abox, "d")["d"] == []


def test_abox_e_shop_floor_cells(abox):
    rows = cq.abox_answers(abox, "e")["e"]
    assert len(rows) == 12
    by_cell = {(int(r["row"].value), int(r["col"].value)): r for r in rows}
    assert by_cell[(0, 0)]["use"].value == "resource area"
    units = set(by_cell[(0, 0)]["units"].value.split())
    assert units == {"rt1_1", "rt2_1", "rt2_SPARE_1", "T_1", "T_2"}
    assert by_cell[(2, 3)]["units"].value == "rt2_2"
    assert by_cell[(1, 1)]["use"].value == "cell"
    assert by_cell[(2, 3)]["materialised"].value == "true"
    assert by_cell[(1, 1)]["materialised"].value == "false"
    assert float(by_cell[(2, 3)]["xM"].value) == 17.5 and float(by_cell[(2, 3)]["yM"].value) == 12.5


# -- ABox: the shipped example case -----------------------------------------------------------


def _expected_from_json(folder: Path) -> dict:
    """What the ABox answers must be, computed from the JSON files directly."""
    from lmas_kg.knowledge.case import Case

    files = {p.name: json.loads(p.read_text()) for p in folder.glob("*.json")}
    case = Case.from_json_files(files)
    types = {t.id: t for t in case.equipment_types}
    builders = Counter(
        u.equipment_type
        for u in case.equipment
        if types[u.equipment_type].spare_for is None
        and types[u.equipment_type].kind != "transporter"
    )
    formable = {
        s.id
        for s in case.station_types
        if all(builders[r.equipment_type] >= r.count for r in s.equipment)
    }
    sf = case.shop_floor
    return {
        "transporters": {
            u.id for u in case.equipment if types[u.equipment_type].kind == "transporter"
        },
        "units": {u.id for u in case.equipment},
        "formable": {(s, cell) for s in formable for cell in sf.allowed_station_cells()},
        "cells": sf.rows * sf.cols,
    }


def _check_example(store: KnowledgeStore, expected: dict) -> None:
    answers = cq.abox_answers(store)
    assert {r["id"].value for r in answers["a"]} == expected["transporters"]
    assert {r["id"].value for r in answers["b"]} == expected["units"]
    got = {(r["id"].value, (int(r["row"].value), int(r["col"].value))) for r in answers["c"]}
    assert got == expected["formable"]
    assert len(answers["e"]) == expected["cells"]
    assert answers["d"] == []


@pytest.mark.skipif(not EXAMPLE.is_dir(), reason="no example case")
def test_abox_on_the_example_case_mapped_to_rdf():
    from lmas_kg.knowledge.case import Case
    from lmas_kg.knowledge.mapping import case_to_triples

    files = {p.name: json.loads(p.read_text()) for p in EXAMPLE.glob("*.json")}
    store = KnowledgeStore()
    store.replace_graph(ns.KNOWLEDGE_GRAPH, case_to_triples(Case.from_json_files(files)))
    expected = _expected_from_json(EXAMPLE)
    assert expected["formable"] and expected["transporters"]
    _check_example(store, expected)


@pytest.mark.skipif(not EXAMPLE.is_dir(), reason="no example case")
def test_abox_on_the_example_case_loaded():
    loading = pytest.importorskip("lmas_kg.knowledge.loading")
    store = KnowledgeStore()
    loading.load_case(store, EXAMPLE)
    _check_example(store, _expected_from_json(EXAMPLE))
