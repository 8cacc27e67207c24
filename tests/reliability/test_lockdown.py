"""Locked down by default, opened only by explicit settings — against real servers.

Default server: the SPARQL endpoint is read-only (UPDATE refused, LOAD refused) and does
not federate (SERVICE refused, in every spelling, and no connection reaches the target);
clients never pass server file paths (path-like input anywhere is refused, nothing outside
is read); CORS is off (no Access-Control-Allow-Origin); it listens on loopback.

Opened server (a token, `--sparql-update`, SERVICE enabled, one CORS origin): every
mutating REST call needs the bearer token (401 without or with a wrong one, 2xx with it);
an update needs the token too; LOAD stays refused (not enabled); SERVICE now really goes
out (so the refusal above is what stopped it); CORS answers the configured origin only.
"""

from __future__ import annotations

import json
import shutil
import socket
import threading
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import quote

import httpx
import pytest

from lmas_api.settings import Settings
from reliability_support import (
    Server,
    assert_problem,
    case_files,
    content,
    order,
    start_server,
    wait_job,
)
from support.paths import TINY

TOKEN = "t0ken-for-tests"
ORIGIN = "https://operator.example"
UPDATE = "INSERT DATA { GRAPH <urn:g> { <urn:lmas:s> <urn:lmas:p> <urn:lmas:o> } }"
MARKER = "canary-7f3a9c"


class Listener:
    """A TCP port that records every connection made to it (a SERVICE or LOAD target)."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.connections: list[bytes] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/sparql"

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.settimeout(1)
            try:
                self.connections.append(conn.recv(4096))
            except OSError:
                self.connections.append(b"")
            conn.close()  # no answer: the federated query fails

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


@pytest.fixture
def listener() -> Iterator[Listener]:
    target = Listener()
    try:
        yield target
    finally:
        target.close()


def _loaded(server: Server) -> Server:
    with server.client() as c:
        assert c.put("/knowledge", json=case_files()).status_code == 200, "load"
        r = c.post("/orders", json=order("ORDER_1"))
        assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
    return server


@pytest.fixture(scope="module")
def default_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    server = start_server(tmp_path_factory.mktemp("default"))
    try:
        yield _loaded(server)
    finally:
        server.stop()


@pytest.fixture(scope="module")
def opened_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    server = start_server(
        tmp_path_factory.mktemp("opened"),
        token=TOKEN,
        sparql_update="true",
        sparql_service="true",
        cors_origins=ORIGIN,
    )
    try:
        yield _loaded(server)
    finally:
        server.stop()


def sparql_update(url: str, text: str, *, token: str | None = None, form: bool = False):
    headers = {} if token is None else {"Authorization": f"Bearer {token}"}
    if form:
        return httpx.post(url + "/sparql", data={"update": text}, headers=headers, timeout=30)
    headers["Content-Type"] = "application/sparql-update"
    return httpx.post(url + "/sparql", content=text, headers=headers, timeout=30)


def sparql_query(url: str, text: str, **params: str) -> httpx.Response:
    return httpx.post(
        url + "/sparql",
        data={"query": text, **params},
        timeout=30,
        headers={"Accept": "application/sparql-results+json"},
    )


def service_queries(endpoint: str) -> list[str]:
    """SERVICE in the spellings a keyword filter could miss."""
    e = f"<{endpoint}>"
    return [
        f"SELECT * WHERE {{ SERVICE {e} {{ ?s ?p ?o }} }}",
        f"select * where {{ service silent {e} {{ ?s ?p ?o }} }}",
        f"SELECT * WHERE {{ SeRvIcE\t{e}{{?s ?p ?o}} }}",
        f"SELECT * WHERE {{ ?x ?y ?z # a comment\n SERVICE\n{e} {{ ?s ?p ?o }} }} LIMIT 1",
        f"SELECT * WHERE {{ VALUES ?ep {{ {e} }} SERVICE ?ep {{ ?s ?p ?o }} }}",
        f"SELECT * WHERE {{ OPTIONAL {{ SERVICE {e} {{ ?s ?p ?o }} }} }}",
        f"SELECT * WHERE {{ {{ SELECT * WHERE {{ SERVICE {e} {{ ?s ?p ?o }} }} }} }}",
        f"ASK {{ SERVICE {e} {{ ?s ?p ?o }} }}",
        f"CONSTRUCT {{ ?s ?p ?o }} WHERE {{ SERVICE {e} {{ ?s ?p ?o }} }}",
        f'SELECT * WHERE {{ BIND("}}" AS ?x) SERVICE {e} {{ ?s ?p ?o }} }}',
    ]


# -- the default server ---------------------------------------------------------------------


def test_the_defaults_are_locked_down():
    s = Settings.from_env({})
    assert s.host == "127.0.0.1" and s.token is None and s.cors_origins == ()
    assert not (s.sparql_update or s.sparql_load or s.sparql_service)


def test_sparql_is_read_only_by_default(default_server: Server, listener: Listener):
    url = default_server.url
    before = content(default_server)
    for form in (False, True):
        for text in (
            UPDATE,
            "DROP ALL",
            "CLEAR GRAPH <https://w3id.org/lmas-kg/graph/plan>",
            f"LOAD <{listener.url}>",
            "LOAD <file:///etc/passwd> INTO GRAPH <urn:x>",
            f"INSERT {{ ?s ?p ?o }} WHERE {{ SERVICE <{listener.url}> {{ ?s ?p ?o }} }}",
        ):
            body = assert_problem(sparql_update(url, text, form=form), 403)
            assert body["type"].endswith("sparql-update-disabled")
    # an update sent as a query is a syntax error, not an update
    assert_problem(sparql_query(url, UPDATE), 400)
    assert_problem(httpx.get(url + "/sparql", params={"update": UPDATE}), 405)
    assert content(default_server) == before
    assert listener.connections == []


def test_service_is_refused_in_every_spelling_and_nothing_goes_out(
    default_server: Server, listener: Listener
):
    for text in service_queries(listener.url):
        body = assert_problem(sparql_query(default_server.url, text), 403)
        assert body["type"].endswith("sparql-service-disabled"), text
        r = httpx.get(default_server.url + "/sparql", params={"query": text})
        assert_problem(r, 403)
    # the word in a string, an IRI or a comment is no federation
    for text in (
        'SELECT * WHERE { BIND("SERVICE <x>" AS ?s) }',
        "SELECT * WHERE { <urn:SERVICE> ?p ?o } LIMIT 1",
        "SELECT * WHERE { ?s ?p ?o } LIMIT 1 # SERVICE <http://x/>",
    ):
        assert sparql_query(default_server.url, text).status_code == 200, text
    assert listener.connections == []
    description = httpx.get(default_server.url + "/sparql").text
    assert "SERVICE disabled" in description and "BasicFederatedQuery" not in description


def test_dataset_iris_are_names_not_files(default_server: Server):
    """FROM, FROM NAMED, default-graph-uri: graph names in the store, never read from disk."""
    url = default_server.url
    for query, params in (
        ("SELECT * FROM <file:///etc/passwd> WHERE { ?s ?p ?o }", {}),
        ("SELECT * FROM NAMED <file:///etc/passwd> WHERE { GRAPH ?g { ?s ?p ?o } }", {}),
        ("SELECT * WHERE { ?s ?p ?o }", {"default-graph-uri": "file:///etc/passwd"}),
        ("SELECT * WHERE { GRAPH ?g { ?s ?p ?o } }", {"named-graph-uri": "file:///etc/passwd"}),
    ):
        r = sparql_query(url, query, **params)
        assert r.status_code == 200, r.text
        assert r.json()["results"]["bindings"] == [] and "root:" not in r.text
    for bad in ("", "false", "../../etc/passwd", "/etc/passwd"):
        r = sparql_query(url, "SELECT * WHERE { ?s ?p ?o } LIMIT 1", **{"default-graph-uri": bad})
        assert assert_problem(r, 400)["type"].endswith("sparql-graph-iri")


def _encoded(base: str, prefix: str, segment: str) -> httpx.URL:
    """`prefix` + `segment` as one path segment (every '/', '.' and '%' escaped), so that
    no client library resolves it before the server sees it."""
    raw = quote(segment, safe="").replace(".", "%2E")
    return httpx.URL(base).copy_with(raw_path=(prefix + raw).encode())


def test_clients_never_pass_server_paths(default_server: Server, tmp_path: Path):
    """Path-like input anywhere is refused, and nothing outside is read: a copy of the case
    with a marker in it, at a path the client names, never reaches the store."""
    canary = tmp_path / "canary"
    shutil.copytree(TINY, canary)
    orders = json.loads((canary / "customer_order.json").read_text())
    orders["orders"][0]["customer"] = MARKER
    (canary / "customer_order.json").write_text(json.dumps(orders))
    (canary / "shop_floor.json").write_text(
        (canary / "shop_floor.json").read_text().replace("SHOP_FLOOR_T", "SF_" + MARKER)
    )
    paths = [
        str(canary),
        str(canary / "customer_order.json"),
        "../../etc/passwd",
        "/etc/passwd",
        "..",
        "file:///etc/passwd",
        "~/.ssh/id_rsa",
        "..%2F..%2Fetc%2Fpasswd",
        "C:\\Windows\\win.ini",
    ]
    url = default_server.url
    before = content(default_server)
    answers: list[httpx.Response] = []
    with httpx.Client(base_url=url, timeout=60) as c:
        for p in paths:
            answers.append(c.post(_encoded(url, "/knowledge/examples/", p)))
            assert answers[-1].status_code in (404, 405), (p, answers[-1].text)
            answers.append(c.post("/knowledge/examples/" + p.lstrip("/")))
            assert answers[-1].status_code in (404, 405), (p, answers[-1].text)
            # a file's content given as a path, a file name that is a path
            for body in (
                {name: p for name in case_files()},
                {p: case_files()["shop_floor.json"]},
                {**case_files(), "customer_order.json": p},
            ):
                answers.append(c.put("/knowledge", json=body))
                assert_problem(answers[-1], 422)
            bad = order("O_PATH")
            bad["orders"][0]["id"] = p
            answers.append(c.post("/orders", json=bad))
            assert_problem(answers[-1], 422)
            bad = order("O_PATH")
            bad["orders"][0]["items"][0]["assembly_type"] = p
            answers.append(c.post("/orders", json=bad))
            assert_problem(answers[-1], 422)
            answers.append(
                c.post(
                    "/orders", content=json.dumps(p), headers={"Content-Type": "application/json"}
                )
            )
            assert_problem(answers[-1], 422)
            answers.append(c.post("/schedule/load", json={"path": p, "file": p}))
            assert_problem(answers[-1], 422)
            answers.append(c.post("/knowledge/generate", json={"case": p, "seed": 0}))
            assert_problem(answers[-1], 422)
            for path in ("/orders/", "/jobs/", "/holons/"):
                answers.append(c.get(_encoded(url, path, p)))
                assert answers[-1].status_code in (404, 422), (path, answers[-1].text)
        answers.append(c.get("/static/../../../../etc/passwd"))
        answers.append(c.get("/static/%2e%2e/%2e%2e/%2e%2e/etc/passwd"))
        assert all(r.status_code == 404 for r in answers[-2:])
        knowledge = c.get("/knowledge").text
    for r in answers:
        assert MARKER not in r.text and "root:" not in r.text, r.text[:300]
    assert MARKER not in knowledge
    assert content(default_server) == before
    # and the API offers no parameter that names a server file
    spec = httpx.get(url + "/openapi.json").json()
    for path, operations in spec["paths"].items():
        for op in operations.values():
            for param in op.get("parameters", []):
                name = param["name"].lower()
                assert not any(w in name for w in ("path", "file", "dir", "folder")), (path, name)


def test_cors_is_off_by_default(default_server: Server):
    r = httpx.get(default_server.url + "/snapshot", headers={"Origin": ORIGIN})
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    pre = httpx.options(
        default_server.url + "/orders",
        headers={"Origin": ORIGIN, "Access-Control-Request-Method": "POST"},
    )
    assert "access-control-allow-origin" not in pre.headers and pre.status_code == 405


# -- the opened server ------------------------------------------------------------------------


def _mutating_operations(spec: dict) -> list[tuple[str, str]]:
    out = []
    for path, operations in spec["paths"].items():
        for method in operations:
            if method in ("post", "put", "patch", "delete") and path != "/sparql":
                out.append((method.upper(), path))
    return out


def test_mutating_calls_need_the_bearer_token(opened_server: Server):
    url = opened_server.url
    spec = httpx.get(url + "/openapi.json").json()
    mutating = _mutating_operations(spec)
    assert len(mutating) >= 13, mutating
    before = content(opened_server)
    with httpx.Client(base_url=url, timeout=60) as c:
        for method, path in mutating:
            concrete = path.replace("{holon_id}", "OH-ORDER_1-AH-0").replace("{name}", "x")
            for headers in (
                {},
                {"Authorization": "Bearer wrong"},
                {"Authorization": f"Basic {TOKEN}"},
                {"Authorization": f"Bearer {TOKEN}x"},
                {"Authorization": TOKEN},
            ):
                r = c.request(method, concrete, json={}, headers=headers)
                body = assert_problem(r, 401)
                assert r.headers["www-authenticate"] == "Bearer", (method, path)
                assert body["type"].endswith("unauthorised")
        # reading needs no token
        for path in (
            "/knowledge",
            "/orders",
            "/jobs",
            "/schedule",
            "/snapshot",
            "/holons",
            "/simulation",
            "/events",
            "/ontology",
        ):
            assert c.get(path).status_code == 200, path
    assert content(opened_server) == before
    auth = {"Authorization": f"Bearer {TOKEN}"}
    with httpx.Client(base_url=url, timeout=60, headers=auth) as c:
        r = c.post("/orders", json=order("ORDER_T"))
        assert r.status_code == 202, r.text
        wait_job(c, r.json()["job"]["id"])
        assert c.post("/simulation/start", json={"paced": False}).status_code == 200
        assert c.post("/simulation/reset").status_code == 200
        assert c.put("/simulation/time", json={"time_s": 10}).status_code == 200
        assert c.post("/jobs").status_code == 202
        assert c.put("/knowledge", json=case_files()).status_code == 409  # a run is under way
        assert c.post("/simulation/reset").status_code == 200
        assert c.put("/knowledge", json=case_files()).status_code == 200


def test_sparql_update_needs_enabling_and_the_token(opened_server: Server, listener: Listener):
    url = opened_server.url
    for token in (None, "wrong"):
        r = sparql_update(url, UPDATE, token=token)
        body = assert_problem(r, 401)
        assert body["type"].endswith("sparql-update-unauthorised")
    ask = "ASK { GRAPH <urn:g> { <urn:lmas:s> <urn:lmas:p> <urn:lmas:o> } }"
    assert sparql_query(url, ask).json()["boolean"] is False
    assert sparql_update(url, UPDATE, token=TOKEN).status_code == 204
    assert sparql_query(url, ask).json()["boolean"] is True
    # LOAD is not enabled on this server: refused even with the token
    for text in (f"LOAD <{listener.url}>", "LOAD SILENT <file:///etc/passwd>"):
        body = assert_problem(sparql_update(url, text, token=TOKEN, form=True), 403)
        assert body["type"].endswith("sparql-load-disabled")
    assert listener.connections == []


def test_service_goes_out_only_when_enabled(opened_server: Server, listener: Listener):
    r = sparql_query(opened_server.url, service_queries(listener.url)[0])
    assert_problem(r, 502)  # enabled: the query was run, and its target failed
    assert listener.connections and b"POST /sparql" in listener.connections[0]


def test_cors_answers_the_configured_origin_only(opened_server: Server):
    url = opened_server.url
    r = httpx.get(url + "/snapshot", headers={"Origin": ORIGIN})
    assert r.headers["access-control-allow-origin"] == ORIGIN
    pre = httpx.options(
        url + "/orders",
        headers={
            "Origin": ORIGIN,
            "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "authorization, idempotency-key, content-type",
        },
    )
    assert pre.status_code == 200 and pre.headers["access-control-allow-origin"] == ORIGIN
    allowed = pre.headers["access-control-allow-headers"].lower()
    assert "authorization" in allowed and "idempotency-key" in allowed
    # a refused request (too deep a body) still tells the allowed origin why
    r = httpx.post(
        url + "/orders",
        content="[" * 100 + "]" * 100,
        headers={
            "Origin": ORIGIN,
            "Content-Type": "application/json",
            "Authorization": f"Bearer {TOKEN}",
        },
    )
    assert r.status_code == 422 and r.headers["access-control-allow-origin"] == ORIGIN
    for other in ("https://evil.example", "null", ORIGIN + ".evil.example"):
        r = httpx.get(url + "/snapshot", headers={"Origin": other})
        assert "access-control-allow-origin" not in r.headers, other
        pre = httpx.options(
            url + "/orders", headers={"Origin": other, "Access-Control-Request-Method": "POST"}
        )
        assert "access-control-allow-origin" not in pre.headers, other
