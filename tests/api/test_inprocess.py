"""The API's quick cases in process (FastAPI's TestClient, an in-memory store): what a
client sees without a case, a case loaded and a rejected one, the SPARQL endpoint's
protocol, and unknown resources. The end-to-end runs against a real server are in
test_rest.py and test_sparql.py."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from rdflib import Graph, Literal, URIRef

from lmas_api.main import create_app
from lmas_api.settings import Settings
from lmas_kg import __version__
from lmas_kg.knowledge.case import FILES
from support.paths import EXAMPLE

PROBLEM = "application/problem+json"
BASE = "http://testserver"  # the TestClient's server
RELATIVE = "CONSTRUCT { <s> <p> 1 } WHERE {}"  # a W3C SPARQL 1.1 Protocol test's query
LABELS = "CONSTRUCT WHERE { ?c <http://www.w3.org/2000/01/rdf-schema#label> ?l } LIMIT 3"


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = Settings(store=":memory:", plan_threads=1, sparql_isolation="thread")
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(scope="module")
def loaded(client: TestClient) -> TestClient:
    """The client with the example case pump-c1 loaded."""
    assert client.post("/knowledge/examples/pump-c1").status_code == 200
    return client


def example_files() -> dict[str, Any]:
    return {name: json.loads((EXAMPLE / name).read_text(encoding="utf-8")) for name in FILES}


def problem(r, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    body = r.json()
    assert body["status"] == status and body["type"].startswith("https://w3id.org/lmas-kg/")
    return body


def test_the_service_answers_with_its_version(client: TestClient):
    status = client.get("/simulation")
    assert status.status_code == 200 and status.json()["state"] in ("idle", "paused")
    assert client.get("/openapi.json").json()["info"]["version"] == __version__
    page = client.get("/")
    assert page.status_code == 200 and 'data-token-required="false"' in page.text
    assert re.search(r"<fieldset\s*>", page.text)  # failure injection is enabled


def test_the_examples_and_the_summary_of_the_loaded_case(loaded: TestClient):
    listed = loaded.get("/knowledge/examples").json()
    assert listed["examples"] == ["pump-c1"] and "l1" in listed["benchmark_cases"]
    summary = loaded.get("/knowledge/summary").json()
    assert summary["shop_floor"] and summary["orders"] == ["ORDER_1"]
    assert summary["assemblies"] >= 1 and summary["equipment_units"] > 0
    assert loaded.get("/knowledge").json()["shop_floor.json"] == example_files()["shop_floor.json"]
    assert loaded.get("/orders/ORDER_1").json()["status"] == "accepted"


def test_a_rejected_case_names_file_place_and_rule_and_changes_nothing(loaded: TestClient):
    before = loaded.get("/knowledge/summary").json()
    files = example_files()
    files["shop_floor.json"]["rows"] = "three"
    body = problem(loaded.put("/knowledge", json=files), 422)
    assert body["type"].endswith("invalid-input")
    assert {"file": "shop_floor.json", "location": "/rows"} in [
        {k: v[k] for k in ("file", "location")} for v in body["violations"]
    ]
    assert all(v["rule"] and v["message"] for v in body["violations"])
    assert loaded.get("/knowledge/summary").json() == before

    unknown = problem(loaded.put("/knowledge", json={**example_files(), "x.json": {}}), 422)
    assert [(v["file"], v["rule"]) for v in unknown["violations"]] == [("x.json", "known-file")]


def test_unknown_resources_are_404_problems(loaded: TestClient):
    for path in ("/orders/NOPE", "/jobs/NOPE", "/holons/NOPE", "/disruptions/99", "/nowhere"):
        problem(loaded.get(path), 404)
    assert problem(loaded.post("/knowledge/examples/nope"), 404)["type"].endswith("example")
    assert problem(loaded.get("/simulation/record"), 404)["type"].endswith("no-execution")


def test_sparql_content_negotiation(client: TestClient):
    ask = "ASK { ?c a <http://www.w3.org/2002/07/owl#Class> }"
    assert client.get("/sparql", params={"query": ask}).json()["boolean"] is True
    for media in ("text/csv", "text/tab-separated-values", "application/sparql-results+xml"):
        r = client.get("/sparql", params={"query": ask}, headers={"Accept": media})
        assert r.status_code == 200 and r.headers["content-type"].startswith(media)
        assert r.headers["vary"] == "Accept"
    turtle = client.get("/sparql", params={"query": LABELS, "format": "turtle"})
    assert turtle.headers["content-type"].startswith("text/turtle")
    refused = problem(
        client.get("/sparql", params={"query": ask}, headers={"Accept": "image/png"}), 406
    )
    assert "application/sparql-results+json" in refused["detail"]
    graph_refused = problem(
        client.get("/sparql", params={"query": LABELS}, headers={"Accept": "text/csv"}), 406
    )
    assert "text/turtle" in graph_refused["detail"]
    description = client.get("/sparql")
    assert description.headers["content-type"].startswith("text/turtle")
    assert f"<{BASE}/sparql>" in description.text


def test_sparql_protocol_errors(client: TestClient):
    assert problem(client.get("/sparql", params={"query": "SELECT WHERE {"}), 400)["type"].endswith(
        "sparql-syntax"
    )
    update = "INSERT DATA { <urn:a> <urn:b> <urn:c> }"
    refused = client.post(
        "/sparql", content=update, headers={"Content-Type": "application/sparql-update"}
    )
    assert problem(refused, 403)["type"].endswith("sparql-update-disabled")
    assert problem(client.get("/sparql", params={"update": update}), 405)
    assert problem(client.post("/sparql", content="x", headers={"Content-Type": "text/plain"}), 415)
    both = {"query": "ASK {}", "update": update}
    assert problem(client.post("/sparql", data=both), 400)["type"].endswith("sparql-one-operation")
    service = "SELECT * WHERE { SERVICE <http://127.0.0.1:9/sparql> { ?s ?p ?o } }"
    assert problem(client.get("/sparql", params={"query": service}), 403)


def test_sparql_relative_iris_resolve_against_the_endpoint_url(client: TestClient):
    expected = {(URIRef(f"{BASE}/s"), URIRef(f"{BASE}/p"), Literal(1))}
    nt = {"Accept": "application/n-triples"}
    sent = (
        client.get("/sparql", params={"query": RELATIVE}, headers=nt),
        client.post(
            "/sparql", content=RELATIVE, headers={**nt, "Content-Type": "application/sparql-query"}
        ),
        client.post("/sparql", data={"query": RELATIVE}, headers=nt),
    )
    for r in sent:
        assert r.status_code == 200, r.text
        assert f"<{BASE}/s>" in r.text
        assert set(Graph().parse(data=r.text, format="nt")) == expected
    select = client.get("/sparql", params={"query": "SELECT (<x> AS ?x) WHERE {}"}).json()
    assert select["results"]["bindings"][0]["x"]["value"] == f"{BASE}/x"
