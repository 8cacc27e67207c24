"""Shared by the reliability tests: real `lmas serve` processes on on-disk stores (the
helpers of `support.server`), SPARQL over HTTP, the consistency rules of a store, and
a fingerprint of what a store holds (to prove that a rejected request stored nothing)."""

from __future__ import annotations

import contextlib
import gc
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from support.paths import FIXTURES, ROOT
from support.server import Server, case_files, start_server, tiny_order, wait_for, wait_job

__all__ = ["FIXTURES", "ROOT", "Server", "case_files", "start_server", "wait_for", "wait_job"]

PROBLEM = "application/problem+json"
EXECUTION = ns.EXECUTION_GRAPH
KNOWLEDGE = ns.KNOWLEDGE_GRAPH
SERVICE = ns.GRAPH + "service"
PREFIXES = f"""PREFIX hol: <{ns.HOL}>
PREFIX flermo: <{ns.FLERMO}>
PREFIX dcterms: <http://purl.org/dc/terms/>
"""


def order(order_id: str, quantity: int = 1, *, time_limit_s: float = 1) -> dict:
    """A customer_order.json content with one order of the tiny case."""
    content = tiny_order(order_id, quantity)
    content["optimization"]["time_limit_s"] = time_limit_s
    return content


def assert_problem(r: httpx.Response, *statuses: int) -> dict:
    """`r` is a problem-details answer with one of `statuses` (4xx)."""
    assert r.status_code in statuses, (r.status_code, r.text[:500])
    assert r.headers["content-type"].startswith(PROBLEM), r.headers
    body = r.json()
    assert body["status"] == r.status_code and body["type"].startswith("https://")
    assert isinstance(body["detail"], str) and body["detail"]
    assert isinstance(body["violations"], list)
    for v in body["violations"]:
        assert set(v) == {"file", "location", "rule", "message"}, v
    return body


# -- SPARQL ---------------------------------------------------------------------------


def _term(binding: dict[str, Any] | None) -> Any:
    if binding is None:
        return None
    if binding["type"] == "literal":
        dt = binding.get("datatype", "")
        if dt.endswith("#integer"):
            return int(binding["value"])
        if dt.endswith("#double") or dt.endswith("#decimal"):
            return float(binding["value"])
    return binding["value"]


def select(url_or_client: str | httpx.Client, query: str) -> list[dict[str, Any]]:
    """A SELECT through the server's SPARQL endpoint (SPARQL JSON results, decoded)."""
    data = {"query": PREFIXES + query}
    headers = {"Accept": "application/sparql-results+json"}
    if isinstance(url_or_client, httpx.Client):
        r = url_or_client.post("/sparql", data=data, headers=headers)
    else:
        r = httpx.post(url_or_client + "/sparql", data=data, headers=headers, timeout=60)
    assert r.status_code == 200, r.text
    body = r.json()
    names = body["head"]["vars"]
    return [{n: _term(b.get(n)) for n in names} for b in body["results"]["bindings"]]


def _local_term(term: Any) -> Any:
    if term is None:
        return None
    if isinstance(term, ox.Literal):
        dt = term.datatype.value
        if dt.endswith("#integer"):
            return int(term.value)
        if dt.endswith("#double") or dt.endswith("#decimal"):
            return float(term.value)
    return term.value


class OpenedStore:
    """A store folder opened in this process (the server being dead): `select` as above."""

    def __init__(self, store: ox.Store) -> None:
        self.store = store

    def select(self, query: str) -> list[dict[str, Any]]:
        result = self.store.query(PREFIXES + query, use_default_graph_as_union=True)
        names = [v.value for v in result.variables]
        return [{n: _local_term(s[n]) for n in names} for s in result]


@contextlib.contextmanager
def opened_store(path: Path) -> Iterator[OpenedStore]:
    """The on-disk store a killed server left, opened read-only (RocksDB recovers its
    write-ahead log on open: what was acknowledged as written must be there)."""
    store = ox.Store.read_only(str(path))
    try:
        yield OpenedStore(store)
    finally:
        del store
        gc.collect()


# -- consistency of a store ---------------------------------------------------------------

EVENTS = f"""SELECT ?e ?seq ?holon ?from ?to ?t WHERE {{ GRAPH <{EXECUTION}> {{
  ?e a hol:StateTransitionEvent ; hol:sequenceNumber ?seq ; hol:ofHolon ?holon ;
     hol:fromState ?from ; hol:toState ?to ; hol:atTimeS ?t }} }} ORDER BY ?seq"""
#: One query (so one consistent view, even of a store a running simulation writes to)
#: whose every row is a broken rule of the execution graph.
EXECUTION_RULES = f"""SELECT ?rule ?x ?detail WHERE {{ GRAPH <{EXECUTION}> {{
  {{ # every event is complete
    ?x a hol:StateTransitionEvent . BIND("incomplete-event" AS ?rule)
    FILTER NOT EXISTS {{ ?x hol:sequenceNumber ?s ; hol:ofHolon ?h ; hol:fromState ?f ;
                         hol:toState ?to ; hol:atTimeS ?t ; hol:cause ?c }} }}
  UNION {{ # ... and has one value of each property
    ?x a hol:StateTransitionEvent ; ?p ?o1, ?o2 . BIND("event-property-twice" AS ?rule)
    FILTER(?p IN (hol:sequenceNumber, hol:ofHolon, hol:fromState, hol:toState, hol:atTimeS,
                  hol:cause) && ?o1 != ?o2) BIND(STR(?p) AS ?detail) }}
  UNION {{ # no part of an event without the event
    ?x hol:ofHolon|hol:toState|hol:fromState|hol:sequenceNumber|hol:atTimeS ?o .
    FILTER NOT EXISTS {{ ?x a hol:StateTransitionEvent }} BIND("untyped-event" AS ?rule) }}
  UNION {{ # sequence numbers are 1..N
    {{ SELECT (COUNT(?e) AS ?n) (COUNT(DISTINCT ?seq) AS ?d) (MIN(?seq) AS ?lo)
              (MAX(?seq) AS ?hi)
       WHERE {{ ?e a hol:StateTransitionEvent ; hol:sequenceNumber ?seq }} }}
    FILTER(?n > 0 && (?d != ?n || ?lo != 1 || ?hi != ?n)) BIND("sequence-gap" AS ?rule)
    BIND(CONCAT(STR(?n), " events, numbers ", STR(?lo), "..", STR(?hi)) AS ?detail) }}
  UNION {{ # a holon is in one state (some, e.g. the UI holon, have none)
    {{ SELECT ?x (COUNT(?state) AS ?n) WHERE {{ ?x hol:hasState ?state }} GROUP BY ?x }}
    FILTER(?n != 1) BIND("states" AS ?rule) BIND(STR(?n) AS ?detail) }}
  UNION {{ # ... the to-state of its last event
    ?e hol:ofHolon ?x ; hol:sequenceNumber ?seq ; hol:toState ?to .
    FILTER NOT EXISTS {{ ?later hol:ofHolon ?x ; hol:sequenceNumber ?s2 FILTER(?s2 > ?seq) }}
    FILTER NOT EXISTS {{ ?x hol:hasState ?to }}
    BIND("state-is-last-event" AS ?rule) BIND(STR(?to) AS ?detail) }}
  UNION {{ # a holon's events chain: each leaves the state the one before entered
    ?e1 hol:ofHolon ?x ; hol:sequenceNumber ?s1 ; hol:toState ?to ; hol:atTimeS ?t1 .
    ?e2 hol:ofHolon ?x ; hol:sequenceNumber ?s2 ; hol:fromState ?from ; hol:atTimeS ?t2 .
    FILTER(?s2 > ?s1)
    FILTER NOT EXISTS {{ ?mid hol:ofHolon ?x ; hol:sequenceNumber ?sm
                         FILTER(?sm > ?s1 && ?sm < ?s2) }}
    FILTER(?from != ?to || ?t2 < ?t1)
    BIND("broken-chain" AS ?rule) BIND(CONCAT(STR(?s1), " -> ", STR(?s2)) AS ?detail) }}
}} }}"""
STATES = (
    f"""SELECT ?holon ?state WHERE {{ GRAPH <{EXECUTION}> {{ ?holon hol:hasState ?state }} }}"""
)
ORDERS = f"""SELECT ?order ?id (COUNT(DISTINCT ?item) AS ?items) (SUM(?q) AS ?ordered)
WHERE {{ GRAPH <{KNOWLEDGE}> {{
  ?order a flermo:CustomerOrder ; dcterms:identifier ?id .
  OPTIONAL {{ ?order flermo:hasOrderItem ?item . ?item flermo:quantity ?q }} }} }}
GROUP BY ?order ?id"""
ASSEMBLIES = f"""SELECT ?order (COUNT(DISTINCT ?a) AS ?assemblies) (COUNT(DISTINCT ?op) AS ?ops)
  (COUNT(DISTINCT ?sub) AS ?subs)
WHERE {{ GRAPH <{KNOWLEDGE}> {{
  ?a a flermo:Assembly ; flermo:forOrder ?order .
  OPTIONAL {{ ?op a flermo:Operation ; flermo:ofAssembly ?a }}
  OPTIONAL {{ ?sub a flermo:SubAssembly ; flermo:ofAssembly ?a }} }} }} GROUP BY ?order"""
JOB_RECORDS = f"""SELECT ?job ?record WHERE {{ GRAPH <{SERVICE}> {{
  ?job a <{ns.BASE}service#PlanningJob> ; <{ns.BASE}service#record> ?record }} }}"""


def execution_violations(db: Any) -> list[str]:
    """Every broken rule of the execution graph (one SPARQL query, `EXECUTION_RULES`):
    every event is complete and typed, the sequence numbers are 1..N, each holon has one
    state, the to-state of its last event, and its events chain (each leaves the state the
    one before entered, never going back in time)."""
    return [f"{r['rule']}: {r['x']} {r['detail'] or ''}" for r in db.select(EXECUTION_RULES)]


def events(db: Any) -> list[dict[str, Any]]:
    return db.select(EVENTS)


def order_violations(db: Any, operations_per_assembly: int) -> tuple[list[str], set[str]]:
    """Every broken rule of the stored orders, and the ids of the stored orders.

    Rules: every order has its items, as many assemblies as it ordered, each with its
    sub-assembly and its operations, and a planning job record naming it."""
    bad: list[str] = []
    orders = {r["order"]: r for r in db.select(ORDERS)}
    assemblies = {r["order"]: r for r in db.select(ASSEMBLIES)}
    jobs: dict[str, list[str]] = {}
    for r in db.select(JOB_RECORDS):
        record = json.loads(r["record"])
        for order_id in record["orders"]:
            jobs.setdefault(order_id, []).append(record["id"])
    for iri, o in orders.items():
        a = assemblies.get(iri, {"assemblies": 0, "ops": 0, "subs": 0})
        if o["items"] == 0:
            bad.append(f"{o['id']} has no items")
        if a["assemblies"] != (o["ordered"] or 0) or a["subs"] != a["assemblies"]:
            bad.append(
                f"{o['id']}: {o['ordered']} ordered, {a['assemblies']} assemblies, "
                f"{a['subs']} sub-assemblies"
            )
        if a["ops"] != operations_per_assembly * a["assemblies"]:
            bad.append(f"{o['id']}: {a['ops']} operations for {a['assemblies']} assemblies")
        if o["id"] not in jobs:
            bad.append(f"{o['id']} has no planning job record")
    for order_id in set(jobs) - {o["id"] for o in orders.values()}:
        bad.append(f"a job record names {order_id}, which is not stored")
    return bad, {o["id"] for o in orders.values()}


# -- what a store holds ---------------------------------------------------------------------

CONTENT = """SELECT ?g ?s ?p ?o WHERE { GRAPH ?g { ?s ?p ?o }
  FILTER(?g != <https://w3id.org/lmas-kg/graph/ontology>) }"""


def content(server: Server) -> frozenset[tuple]:
    """Every quad outside the ontology graph, through the SPARQL endpoint."""
    rows = select(server.url, CONTENT)
    return frozenset((r["g"], r["s"], r["p"], str(r["o"])) for r in rows)


def state_of(server: Server) -> dict[str, Any]:
    """What the REST API says the system holds: quads, knowledge, orders, jobs, schedule."""
    with httpx.Client(base_url=server.url, timeout=60) as c:
        knowledge = c.get("/knowledge")
        jobs = c.get("/jobs").json()
        schedule = c.get("/schedule")
        return {
            "quads": content(server),
            "knowledge": knowledge.json() if knowledge.status_code == 200 else None,
            "jobs": sorted(j["id"] for j in jobs),
            "schedule": schedule.json() if schedule.status_code == 200 else None,
            "simulation": c.get("/simulation").json()["transitions"],
        }
