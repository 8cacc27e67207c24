"""Hostile input against a real server on an on-disk store: malformed JSON, wrong types,
huge bodies, deeply nested JSON, unknown ids, cyclic precedence, Unicode in ids, negative
times. Each is a 4xx problem-details answer listing the violations, and the store holds
exactly what it held before (every quad outside the ontology graph, through SPARQL, and
the knowledge, jobs and schedule through the API)."""

from __future__ import annotations

import contextlib
import copy
import json
from collections.abc import Iterator

import httpx
import pytest

from reliability_support import (
    FIXTURES,
    Server,
    assert_problem,
    case_files,
    order,
    start_server,
    state_of,
    wait_job,
)

MAX_BODY = 1_000_000


@pytest.fixture(scope="module")
def srv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A server with the tiny case, ORDER_1 accepted and planned (nothing running)."""
    server = start_server(tmp_path_factory.mktemp("hostile"), max_body_bytes=MAX_BODY)
    try:
        with server.client() as c:
            assert c.put("/knowledge", json=case_files()).status_code == 200
            r = c.post("/orders", json=order("ORDER_1", 2))
            assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
        yield server
    finally:
        server.stop()


@contextlib.contextmanager
def nothing_stored(srv: Server) -> Iterator[httpx.Client]:
    before = state_of(srv)
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        yield c
    after = state_of(srv)
    assert after["quads"] == before["quads"], (
        sorted(after["quads"] - before["quads"])[:5],
        sorted(before["quads"] - after["quads"])[:5],
    )
    assert after == before


def raw(
    c: httpx.Client,
    method: str,
    path: str,
    body: bytes | str,
    content_type: str = "application/json",
) -> httpx.Response:
    return c.request(method, path, content=body, headers={"Content-Type": content_type})


def rules(body: dict) -> set[str]:
    return {v["rule"] for v in body["violations"]}


def test_malformed_json_and_wrong_content(srv: Server):
    with nothing_stored(srv) as c:
        for path, method in (
            ("/orders", "POST"),
            ("/knowledge", "PUT"),
            ("/schedule/load", "POST"),
            ("/simulation/time", "PUT"),
        ):
            for body in (b'{"orders": [', b"{'orders': []}", b"\x00\x01", b"[1, 2,]", b"nul"):
                problem = assert_problem(raw(c, method, path, body), 422)
                assert problem["violations"], (path, body, problem)
            problem = assert_problem(raw(c, method, path, b"\xff\xfe{}"), 422)
            assert rules(problem) == {"utf-8"}
            problem = assert_problem(raw(c, method, path, '{"time_s": NaN}'), 422)
            assert rules(problem) == {"json-number"}
            assert_problem(raw(c, method, path, b'{"orders": []}', "text/plain"), 422)
            assert_problem(raw(c, method, path, b"", "application/json"), 422)
        # a SPARQL request that is no protocol request
        assert_problem(raw(c, "POST", "/sparql", b"SELECT * {}", "application/json"), 415)
        assert_problem(raw(c, "POST", "/sparql", b"SELEKT * {}", "application/sparql-query"), 400)
        assert_problem(raw(c, "POST", "/sparql", b"\xff", "application/sparql-query"), 400)


def test_wrong_types(srv: Server):
    files = case_files()
    with nothing_stored(srv) as c:
        for body in (
            {"orders": "many"},
            [1, 2],
            "orders",
            {"orders": [{"id": 7}]},
            {"orders": [{"id": "O_T", "items": [{"assembly_type": "ASM_A", "quantity": "two"}]}]},
            {"orders": [{"id": "O_T", "items": {"assembly_type": "ASM_A"}}]},
            {"orders": [{"id": "O_T", "items": [], "priority": [1]}]},
        ):
            assert assert_problem(c.post("/orders", json=body), 422)["violations"]
        for body in ({"time_s": "soon"}, {"time_s": True}, {"time_s": None}, {}, [5]):
            assert assert_problem(c.put("/simulation/time", json=body), 422)["violations"]
        for body in ({"speed": "fast"}, {"paced": 0}, {"speed": True}, {"paced": "yes"}):
            assert assert_problem(c.post("/simulation/start", json=body), 422)["violations"]
        bad = copy.deepcopy(files)
        bad["shop_floor.json"]["rows"] = "three"
        bad["station_type.json"][0]["setup_time_s"] = [30]
        bad["part_type.json"] = {"not": "a list"}
        problem = assert_problem(c.put("/knowledge", json=bad), 422)
        assert {v["file"] for v in problem["violations"]} >= {
            "shop_floor.json",
            "station_type.json",
            "part_type.json",
        }
        for body in ({"operations": "all"}, [], {"operations": [{"start_s": "early"}]}):
            assert assert_problem(c.post("/schedule/load", json=body), 422)["violations"]
        for params in ({"after": "x"}, {"limit": 0}, {"limit": 10**9}, {"after": -1}):
            assert assert_problem(c.get("/events", params=params), 422)["violations"]
        assert_problem(c.post("/knowledge/generate", json={"case": 1, "seed": "0"}), 422)
        assert_problem(c.post("/knowledge/generate", json={"case": "zz9", "seed": 0}), 422)


def test_huge_bodies_are_refused_with_413(srv: Server):
    with nothing_stored(srv) as c:
        huge = {"orders": [{"id": "HUGE", "customer": "x" * MAX_BODY, "items": []}]}
        body = assert_problem(c.post("/orders", json=huge), 413)
        assert str(MAX_BODY) in body["detail"]

        def chunks() -> Iterator[bytes]:  # no Content-Length: counted as it streams
            yield b'{"orders": [{"id": "HUGE", "customer": "'
            for _ in range(40):
                yield b"y" * 50_000
            yield b'", "items": []}]}'

        streamed = c.post("/orders", content=chunks(), headers={"Content-Type": "application/json"})
        assert_problem(streamed, 413)
        assert_problem(raw(c, "PUT", "/knowledge", b"[" + b"0," * MAX_BODY + b"0]"), 413)
        query = "SELECT * WHERE { ?s ?p ?o } # " + "x" * MAX_BODY
        assert_problem(raw(c, "POST", "/sparql", query, "application/sparql-query"), 413)
        assert c.get("/simulation").status_code == 200  # still answering


def test_deeply_nested_json_is_refused_without_recursion(srv: Server):
    with nothing_stored(srv) as c:
        for depth in (65, 500, 990, 5000, 100_000):
            nest = "[" * depth + "]" * depth
            cases = (
                ("POST", "/orders", '{"orders": ' + nest + "}"),
                (
                    "POST",
                    "/orders",
                    '{"orders": [{"id": "DEEP", "items": [{"assembly_type": '
                    '"ASM_A", "quantity": 1, "note": ' + nest + "}]}]}",
                ),
                (
                    "PUT",
                    "/knowledge",
                    '{"shop_floor.json": ' + '{"a": ' * depth + "1" + "}" * depth + "}",
                ),
                ("POST", "/schedule/load", '{"operations": ' + nest + "}"),
                ("PUT", "/simulation/time", '{"time_s": ' + nest + "}"),
            )
            for method, path, body in cases:
                problem = assert_problem(raw(c, method, path, body), 422)
                assert rules(problem) == {"json-depth"}, (path, depth, problem)
        # a nesting the limit allows is an ordinary (domain) violation
        ok_depth = '{"orders": [{"id": "DEEP", "items": [{"assembly_type": "NOPE", "quantity": 1,'
        ok_depth += ' "note": ' + "[" * 50 + "]" * 50 + "}]}]}"
        assert assert_problem(raw(c, "POST", "/orders", ok_depth), 422)["violations"]
        assert c.get("/knowledge").status_code == 200  # what is stored still reads back


def test_unknown_ids(srv: Server):
    with nothing_stored(srv) as c:
        for path in (
            "/orders/NOPE",
            "/jobs/NOPE",
            "/holons/NOPE",
            "/orders/ORDER_1%2F..",
            "/events?holon=NOPE",
            "/nope",
        ):
            assert_problem(c.get(path), 404)
        for path in ("/holons/NOPE/pause", "/holons/NOPE/replan", "/knowledge/examples/NOPE"):
            assert_problem(c.post(path), 404)
        unknown = order("O_UNKNOWN")
        unknown["orders"][0]["items"][0]["assembly_type"] = "NO_SUCH_TYPE"
        assert assert_problem(c.post("/orders", json=unknown), 422)["violations"]
        files = case_files()
        files["station_type.json"][0]["equipment"][0]["equipment_type"] = "no-such-type"
        assert assert_problem(c.put("/knowledge", json=files), 422)["violations"]
        saved = json.loads((FIXTURES / "execution_tiny_schedule.json").read_text())
        saved["operations"][0]["station"] = "NO_STATION"
        assert assert_problem(c.post("/schedule/load", json=saved), 422)["violations"]


def test_cyclic_precedence(srv: Server):
    with nothing_stored(srv) as c:
        files = case_files()
        files["assembly_type.json"][0]["precedence"].append(["X_3", "X_1"])
        problem = assert_problem(c.put("/knowledge", json=files), 422)
        assert problem["violations"]
        text = json.dumps(problem["violations"]).lower()
        assert "cycl" in text or "precedence" in text, problem
        files["assembly_type.json"][0]["precedence"] = [["X_1", "X_1"]]
        assert assert_problem(c.put("/knowledge", json=files), 422)["violations"]


def test_unicode_in_ids(srv: Server):
    with nothing_stored(srv) as c:
        for oid in (
            "Ünïcödé",
            "ORDER_🙂",
            "ORDER\u200b_1",
            "ORDER_1\u202e",
            "ORDER\u0000",
            "заказ",
            "注文",
            "",
        ):
            problem = assert_problem(c.post("/orders", json=order(oid)), 422)
            assert problem["violations"][0]["location"] == "/orders/0/id", problem
        assert_problem(c.get("/orders/Ünïcödé"), 404)
        assert_problem(c.get("/holons/OH-🙂"), 404)
        files = case_files()
        files["station_type.json"][0]["id"] = "ステーション"
        assert assert_problem(c.put("/knowledge", json=files), 422)["violations"]
        # Unicode in free text is fine, and stays Unicode: a legal order with it is stored
    r = httpx.post(
        srv.url + "/orders",
        json={
            "orders": [
                {
                    "id": "ORDER_U",
                    "customer": "Ünïcödé 注文 🙂",
                    "items": [{"assembly_type": "ASM_A", "quantity": 1}],
                }
            ]
        },
    )
    assert r.status_code == 202, r.text
    with srv.client() as c:
        assert c.get("/orders/ORDER_U").json()["order"]["customer"] == "Ünïcödé 注文 🙂"
        wait_job(c, r.json()["job"]["id"])


def test_negative_times(srv: Server):
    with nothing_stored(srv) as c:
        for field, value in (("earliest_start_s", -5.0), ("latest_finish_s", -1.0)):
            bad = order("O_NEG")
            bad["orders"][0][field] = value
            assert assert_problem(c.post("/orders", json=bad), 422)["violations"]
        bad = order("O_NEG")
        bad["orders"][0]["items"][0]["quantity"] = -2
        assert assert_problem(c.post("/orders", json=bad), 422)["violations"]
        bad["optimization"]["time_limit_s"] = -3
        assert assert_problem(c.post("/orders", json=bad), 422)["violations"]
        assert_problem(c.put("/simulation/time", json={"time_s": -1}), 422)
        assert_problem(
            c.put(
                "/simulation/time",
                content=b'{"time_s": -Infinity}',
                headers={"Content-Type": "application/json"},
            ),
            422,
        )
        assert_problem(c.post("/simulation/start", json={"speed": -10}), 422)
        files = case_files()
        files["assembly_type.json"][0]["operations"][0]["base_time_s"] = -100.0
        files["station_type.json"][0]["setup_time_s"] = -30.0
        assert len(assert_problem(c.put("/knowledge", json=files), 422)["violations"]) >= 2
        saved = json.loads((FIXTURES / "execution_tiny_schedule.json").read_text())
        saved["operations"][0]["start_s"] = -50.0
        assert assert_problem(c.post("/schedule/load", json=saved), 422)["violations"]


def test_rejected_input_leaves_the_simulation_alone(srv: Server):
    """A rejected case, order or schedule changes nothing, not even the execution under way:
    paused, its history stays; running, it keeps running."""
    saved = json.loads((FIXTURES / "execution_tiny_schedule.json").read_text())
    saved["operations"][0]["start_s"] = -50.0
    bad_case = case_files()
    bad_case["shop_floor.json"]["rows"] = "three"
    bad_order = order("O_BAD")
    bad_order["orders"][0]["items"][0]["assembly_type"] = "NOPE"

    def reject_all(c: httpx.Client) -> None:
        assert_problem(c.put("/knowledge", json=bad_case), 422)
        assert_problem(c.post("/knowledge/examples/NOPE"), 404)
        assert_problem(c.post("/knowledge/generate", json={"case": "zz9", "seed": 0}), 422)
        assert_problem(c.post("/orders", json=bad_order), 422)
        assert_problem(c.post("/schedule/load", json=saved), 422)
        assert_problem(c.put("/simulation/time", json={"time_s": -1}), 422)

    with srv.client() as c:
        c.post("/simulation/reset")
        assert c.put("/simulation/time", json={"time_s": 200}).json()["state"] == "paused"
    with nothing_stored(srv) as c:
        status = c.get("/simulation").json()
        reject_all(c)
        assert c.get("/simulation").json() == status
    with srv.client() as c:
        assert c.post("/simulation/start", json={"speed": 20}).json()["state"] == "running"
        reject_all(c)
        status = c.get("/simulation").json()
        assert status["state"] == "running" and status["time_s"] >= 200
        c.post("/simulation/reset")
