"""The SPARQL 1.1 endpoint driven by ordinary clients (SPARQLWrapper, rdflib's SPARQLStore,
plain HTTP): every result format, read-only, SERVICE refused, a timeout that really stops a
query while the server keeps answering, a result cap and a service description."""

from __future__ import annotations

import csv
import io
import json
import os
import threading
import time
import urllib.error
from pathlib import Path

import httpx
import pytest
from rdflib import Graph, Literal, URIRef
from rdflib.plugins.stores.sparqlstore import SPARQLStore, SPARQLUpdateStore
from SPARQLWrapper import CSV, JSON, JSONLD, N3, POST, RDFXML, TSV, TURTLE, XML, SPARQLWrapper
from SPARQLWrapper.SPARQLExceptions import SPARQLWrapperException

from lmas_kg.knowledge import namespaces as ns
from support.server import Server

CLASSES = """PREFIX owl: <http://www.w3.org/2002/07/owl#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
SELECT ?c ?label WHERE { ?c a owl:Class ; rdfs:label ?label } ORDER BY ?c LIMIT 5"""
ASK_STATION = "ASK { ?c a <http://www.w3.org/2002/07/owl#Class> }"
CONSTRUCT = """PREFIX owl: <http://www.w3.org/2002/07/owl#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
CONSTRUCT { ?c rdfs:label ?label } WHERE { ?c a owl:Class ; rdfs:label ?label }
ORDER BY ?c LIMIT 7"""
RELATIVE = "CONSTRUCT { <s> <p> 1 } WHERE {}"  # a W3C SPARQL 1.1 Protocol test's query
EXPENSIVE = """SELECT * WHERE {
  GRAPH <https://w3id.org/lmas-kg/graph/ontology> { ?a ?b ?c }
  GRAPH <https://w3id.org/lmas-kg/graph/ontology> { ?d ?e ?f }
  GRAPH <https://w3id.org/lmas-kg/graph/ontology> { ?g ?h ?i }
} ORDER BY ?c ?f ?i"""


@pytest.fixture(scope="module")
def endpoint(planned_server: Server) -> str:
    return planned_server.url + "/sparql"


def wrapper(endpoint: str, query: str, fmt: str) -> SPARQLWrapper:
    sw = SPARQLWrapper(endpoint)
    sw.setQuery(query)
    sw.setReturnFormat(fmt)
    return sw


def test_select_in_every_results_format(endpoint: str):
    as_json = wrapper(endpoint, CLASSES, JSON).query().convert()
    rows = [(b["c"]["value"], b["label"]["value"]) for b in as_json["results"]["bindings"]]
    assert len(rows) == 5

    dom = wrapper(endpoint, CLASSES, XML).query().convert()
    uris = [n.firstChild.data for n in dom.getElementsByTagName("uri")]
    assert uris == [c for c, _ in rows]

    text = wrapper(endpoint, CLASSES, CSV).query().convert().decode()
    table = list(csv.reader(io.StringIO(text)))
    assert table[0] == ["c", "label"] and [r[0] for r in table[1:]] == [c for c, _ in rows]

    tsv = wrapper(endpoint, CLASSES, TSV).query().convert().decode().splitlines()
    assert tsv[0] == "?c\t?label" and tsv[1].split("\t")[0] == f"<{rows[0][0]}>"


def test_ask_in_every_results_format(endpoint: str):
    assert wrapper(endpoint, ASK_STATION, JSON).query().convert()["boolean"] is True
    dom = wrapper(endpoint, ASK_STATION, XML).query().convert()
    assert dom.getElementsByTagName("boolean")[0].firstChild.data == "true"
    for media in ("text/csv", "text/tab-separated-values"):
        r = httpx.get(endpoint, params={"query": ASK_STATION}, headers={"Accept": media})
        assert r.status_code == 200 and r.headers["content-type"].startswith(media)
        assert "true" in r.text.lower()


def test_construct_in_every_graph_format(endpoint: str):
    expected = None
    for fmt in (TURTLE, N3, JSONLD, RDFXML):
        result = wrapper(endpoint, CONSTRUCT, fmt).query()
        g = result.convert()
        if not isinstance(g, Graph):  # SPARQLWrapper hands some formats back as bytes
            kind = result.info()["content-type"].split(";")[0]
            g = Graph().parse(data=g, format={"application/ld+json": "json-ld"}.get(kind, kind))
        assert len(g) == 7, fmt
        expected = expected or set(g)
        assert set(g) == expected, fmt
    r = httpx.get(
        endpoint, params={"query": CONSTRUCT}, headers={"Accept": "application/n-triples"}
    )
    assert r.headers["content-type"].startswith("application/n-triples")
    assert set(Graph().parse(data=r.text, format="nt")) == expected


def test_rdflib_sparqlstore_select_ask_construct(endpoint: str):
    g = Graph(store=SPARQLStore(endpoint))
    rows = list(g.query(CLASSES))
    assert len(rows) == 5 and all(isinstance(r[1], Literal) for r in rows)
    assert g.query(ASK_STATION).askAnswer is True
    built = g.query(CONSTRUCT).graph
    assert len(built) == 7
    n = URIRef(ns.ID + "holon/OH-ORDER_1-AH-0")
    assert isinstance(n, URIRef)


def test_post_form_post_direct_and_dataset_parameters(endpoint: str):
    form = httpx.post(endpoint, data={"query": CLASSES}, headers={"Accept": "application/json"})
    direct = httpx.post(
        endpoint,
        content=CLASSES,
        headers={"Content-Type": "application/sparql-query", "Accept": "application/json"},
    )
    assert form.status_code == direct.status_code == 200
    assert form.json() == direct.json()
    count = "SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }"

    def n(**params) -> int:
        r = httpx.get(endpoint, params={"query": count, **params})
        return int(r.json()["results"]["bindings"][0]["n"]["value"])

    everything, knowledge = n(), n(**{"default-graph-uri": ns.KNOWLEDGE_GRAPH})
    assert 0 < knowledge < everything
    bad = httpx.get(endpoint, params={"query": "SELECT WHERE {"})
    assert bad.status_code == 400 and bad.json()["type"].endswith("sparql-syntax")
    assert (
        httpx.get(endpoint, params={"query": CLASSES}, headers={"Accept": "image/png"}).status_code
        == 406
    )


def test_relative_iris_resolve_against_the_endpoint_url(endpoint: str):
    """As the SPARQL 1.1 Protocol tests expect: the endpoint's URL, as requested, is the
    base IRI of a query (by GET, by POST directly and by POST form)."""
    root = endpoint.rsplit("/", 1)[0]  # http://127.0.0.1:PORT
    expected = {(URIRef(f"{root}/s"), URIRef(f"{root}/p"), Literal(1))}
    nt = {"Accept": "application/n-triples"}
    answers = (
        httpx.get(endpoint, params={"query": RELATIVE}, headers=nt),
        httpx.post(
            endpoint, content=RELATIVE, headers={**nt, "Content-Type": "application/sparql-query"}
        ),
        httpx.post(endpoint, data={"query": RELATIVE}, headers=nt),
    )
    for r in answers:
        assert r.status_code == 200, r.text
        assert f"<{root}/s>" in r.text and f"<{root}/p>" in r.text
        assert set(Graph().parse(data=r.text, format="nt")) == expected
    turtle = wrapper(endpoint, RELATIVE, TURTLE).query().convert()  # SPARQLWrapper: bytes
    assert set(Graph().parse(data=turtle, format="turtle")) == expected


def test_update_is_refused_and_nothing_changes(endpoint: str):
    insert = "INSERT DATA { GRAPH <urn:x> { <urn:a> <urn:b> <urn:c> } }"
    sw = SPARQLWrapper(endpoint)
    sw.setMethod(POST)
    sw.setQuery(insert)
    with pytest.raises((SPARQLWrapperException, urllib.error.HTTPError)) as refused:
        sw.query()
    assert getattr(refused.value, "code", 403) == 403
    r = httpx.post(endpoint, content=insert, headers={"Content-Type": "application/sparql-update"})
    assert r.status_code == 403 and r.json()["type"].endswith("sparql-update-disabled")
    r = httpx.post(endpoint, data={"update": "LOAD <http://example.org/x>"})
    assert r.status_code == 403
    store = SPARQLUpdateStore(endpoint, endpoint)
    with pytest.raises(Exception):  # noqa: B017 - rdflib raises its HTTP error as-is
        store.update(insert)
    assert (
        httpx.get(endpoint, params={"query": "ASK { GRAPH <urn:x> { ?s ?p ?o } }"}).json()[
            "boolean"
        ]
        is False
    )
    assert httpx.get(endpoint, params={"update": insert}).status_code == 405


def test_service_federation_is_refused(endpoint: str):
    q = "SELECT * WHERE { SERVICE <http://127.0.0.1:9/sparql> { ?s ?p ?o } }"
    r = httpx.get(endpoint, params={"query": q})
    assert r.status_code == 403 and r.json()["type"].endswith("sparql-service-disabled")
    harmless = 'SELECT ?service WHERE { BIND("SERVICE" AS ?service) }'
    assert httpx.get(endpoint, params={"query": harmless}).status_code == 200


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def test_an_expensive_query_is_stopped_and_others_are_answered(
    endpoint: str, planned_server: Server
):
    outcome: dict[str, object] = {}

    def expensive() -> None:
        t0 = time.monotonic()
        r = httpx.get(endpoint, params={"query": EXPENSIVE}, timeout=60)
        outcome["status"], outcome["seconds"] = r.status_code, time.monotonic() - t0
        outcome["body"] = r.json()

    thread = threading.Thread(target=expensive)
    thread.start()
    time.sleep(0.3)
    answered = []
    while thread.is_alive():
        t0 = time.monotonic()
        r = httpx.get(endpoint, params={"query": ASK_STATION}, timeout=30)
        answered.append((r.status_code, time.monotonic() - t0))
        time.sleep(0.1)
    thread.join()
    assert outcome["status"] == 503, outcome
    assert outcome["body"]["type"].endswith("query-timeout")
    assert 1.5 < outcome["seconds"] < 10  # the server's limit is 2 s
    assert answered and all(status == 200 for status, _ in answered)
    assert max(s for _, s in answered) < 1.5
    time.sleep(0.2)
    assert _children(planned_server.process.pid) == []  # the query's process is gone


def test_the_result_cap(endpoint: str):
    r = httpx.get(endpoint, params={"query": "SELECT * WHERE { ?s ?p ?o }"})
    assert r.status_code == 422 and r.json()["type"].endswith("result-cap")
    assert (
        httpx.get(endpoint, params={"query": "SELECT * WHERE { ?s ?p ?o } LIMIT 10"}).status_code
        == 200
    )


def test_service_description(endpoint: str):
    r = httpx.get(endpoint)
    assert r.headers["content-type"].startswith("text/turtle")
    g = Graph().parse(data=r.text, format="turtle")
    sd = "http://www.w3.org/ns/sparql-service-description#"
    service = next(g.subjects(URIRef(sd + "endpoint"), URIRef(endpoint)))
    assert (service, URIRef(sd + "supportedLanguage"), URIRef(sd + "SPARQL11Query")) in g
    names = set(g.objects(None, URIRef(sd + "name")))
    assert URIRef(ns.KNOWLEDGE_GRAPH) in names
    assert (service, URIRef(sd + "supportedLanguage"), URIRef(sd + "SPARQL11Update")) not in g


def test_per_query_overhead_of_the_forked_worker(endpoint: str, planned_server: Server):
    """Measured, not asserted tightly: the median HTTP round trip of a trivial ASK."""
    with httpx.Client() as c:
        times = []
        for _ in range(30):
            t0 = time.perf_counter()
            assert c.get(endpoint, params={"query": "ASK {}"}).status_code == 200
            times.append(time.perf_counter() - t0)
    times.sort()
    median = times[len(times) // 2]
    print(f"\nSPARQL ASK round trip: median {1000 * median:.1f} ms, p90 {1000 * times[26]:.1f} ms")
    assert median < 0.5
    json.dumps(times)
