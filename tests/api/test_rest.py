"""The REST API end to end against a real server: knowledge -> order -> job -> schedule ->
simulate -> snapshot -> events; bad input is a problem listing violations, nothing stored."""

from __future__ import annotations

import copy
import json

import httpx
import pytest
from rdflib import Graph
from rdflib.namespace import OWL, RDF

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from support.paths import FIXTURES
from support.server import Server, case_files, start_server, tiny_order, wait_for, wait_job

PROBLEM = "application/problem+json"


def assert_problem(r: httpx.Response, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    body = r.json()
    assert body["status"] == status and body["type"].startswith("https://")
    for v in body["violations"]:
        assert set(v) == {"file", "location", "rule", "message"}
    return body


def test_knowledge_order_job_schedule_simulation_snapshot_events(server: Server):
    with server.client() as c:
        r = c.put("/knowledge", json=case_files())
        assert r.status_code == 200, r.text
        assert r.json()["assembly_types"] == ["ASM_A"] and r.json()["orders"] == []
        assert c.get("/knowledge").json()["shop_floor.json"] == case_files()["shop_floor.json"]

        r = c.post("/orders", json=tiny_order(), headers={"Idempotency-Key": "order-1"})
        assert r.status_code == 202, r.text
        accepted = r.json()
        job_id = accepted["job"]["id"]
        assert r.headers["location"] == f"/jobs/{job_id}"
        assert accepted["orders"] == ["ORDER_1"] and accepted["assemblies"] == ["AH-0", "AH-1"]

        again = c.post("/orders", json=tiny_order(), headers={"Idempotency-Key": "order-1"})
        assert again.status_code == 202 and again.json()["job"]["id"] == job_id
        assert again.headers["idempotent-replayed"] == "true"
        other = copy.deepcopy(tiny_order())
        other["orders"][0]["customer"] = "someone else"
        conflict = c.post("/orders", json=other, headers={"Idempotency-Key": "order-1"})
        assert_problem(conflict, 409)

        job = wait_job(c, job_id)
        assert job["status"] == "done", job
        assert job["result"]["status"] in ("optimal", "feasible")
        progress = job["progress"]
        assert {"elapsed_s", "incumbent_s", "bound_s", "gap"} <= set(progress)
        assert progress["incumbent_s"] == job["result"]["makespan_s"]

        order = c.get("/orders/ORDER_1").json()
        assert order["status"] == "planned" and order["job"] == job_id
        assert [o["id"] for o in c.get("/orders").json()] == ["ORDER_1"]

        schedule = c.get("/schedule").json()
        case = Case.from_json_files(c.get("/knowledge").json())
        assert check_schedule(case, Schedule.from_json(schedule)) == []

        status = c.post("/simulation/start", json={"paced": False}).json()
        assert status["state"] in ("running", "finished")
        wait_for(lambda: c.get("/simulation").json()["state"] == "finished")

        snapshot = c.get("/snapshot").json()
        kinds = {h["kind"] for h in snapshot["holons"]}
        assert {"OrderHolon", "StationHolon", "AssemblyEquipmentHolon", "BrokerHolon"} <= kinds
        states = {h["id"]: h["state"] for h in snapshot["holons"] if h["kind"] == "OrderHolon"}
        routes = [f"OH-ORDER_1-{a}" for a in order["assemblies"]]  # one per assembly
        assert sorted(states) == sorted(routes) and set(states.values()) == {"DONE"}
        assert c.get("/holons/OH-ORDER_1-AH-0").json()["state"] == "DONE"
        assert c.get("/orders/ORDER_1").json()["holons"] == routes
        assert len(c.get("/holons", params={"kind": "StationHolon"}).json()) >= 1

        events = c.get("/events", params={"limit": 10000}).json()
        assert [e["sequence"] for e in events] == list(range(1, len(events) + 1))
        assert len(events) == snapshot["simulation"]["transitions"] == snapshot["last_event"]
        assert events[0]["holon"] and events[0]["to"] and "cause" in events[0]
        assert c.get("/events", params={"after": len(events) - 2}).json() == events[-2:]
        order_events = c.get("/events", params={"holon": "OH-ORDER_1-AH-0"}).json()
        assert order_events[-1]["to"] == "DONE"

        record = c.get("/simulation/record").json()
        assert record["executed_completion_s"] == pytest.approx(schedule["makespan_s"])
        assert record["drift_s"] == 0.0
        assert c.get("/orders/ORDER_1").json()["status"] == "DONE"


def test_paced_simulation_holon_commands_set_time_and_reset(planned_server: Server):
    with planned_server.client() as c:
        c.post("/simulation/reset")
        r = c.post("/simulation/start", json={"speed": 100})
        assert r.status_code == 200 and r.json()["speed"] == 100

        def order_in_process():
            return c.get("/holons/OH-ORDER_1-AH-0").json()["state"] == "IN_PROCESS"

        wait_for(order_in_process)
        paused = c.post("/holons/OH-ORDER_1-AH-0/pause")
        assert paused.status_code == 200, paused.text
        assert paused.json()["state"] == "PAUSED"
        assert c.post("/holons/OH-ORDER_1-AH-0/unpause").json()["state"] == "IN_PROCESS"
        station = assert_problem(c.post("/holons/SH-SH_1/resetup"), 409)  # not IN_REPLAN
        assert "resetup" not in station["allowed"]

        status = c.post("/simulation/pause").json()
        assert status["state"] == "paused"
        t = status["time_s"]
        assert c.get("/simulation").json()["time_s"] == t  # the clock stands still

        jumped = c.put("/simulation/time", json={"time_s": t + 100}).json()
        assert jumped["time_s"] == pytest.approx(t + 100)
        assert_problem(c.put("/simulation/time", json={"time_s": -5}), 422)

        reset = c.post("/simulation/reset").json()
        assert reset["state"] == "idle" and reset["transitions"] == 0
        assert c.get("/events").json() == []


def test_bad_knowledge_is_a_problem_listing_violations_and_nothing_is_stored(
    planned_server: Server,
):
    with planned_server.client() as c:
        before = c.get("/knowledge").json()
        files = case_files()
        files["shop_floor.json"]["rows"] = "three"
        del files["part_type.json"]
        files["station_type.json"][0]["capabilities"] = "none"
        body = assert_problem(c.put("/knowledge", json=files), 422)
        found = {(v["file"], v["rule"]) for v in body["violations"]}
        assert any(f == "part_type.json" for f, _ in found)
        assert any(f == "shop_floor.json" for f, _ in found)
        assert len(body["violations"]) >= 3
        assert c.get("/knowledge").json() == before

        unknown = assert_problem(c.put("/knowledge", json={**case_files(), "x.json": {}}), 422)
        assert unknown["violations"][0]["file"] == "x.json"

        bad_json = c.put(
            "/knowledge",
            content=b'{"shop_floor.json": ',
            headers={"content-type": "application/json"},
        )
        assert_problem(bad_json, 422)
        assert c.get("/knowledge").json() == before


def test_bad_orders_are_rejected_with_violations(planned_server: Server):
    with planned_server.client() as c:
        bad = tiny_order("ORDER_9")
        bad["orders"][0]["items"][0]["assembly_type"] = "NO_SUCH_TYPE"
        bad["orders"].append(
            {"id": "ORDER_1", "items": [{"assembly_type": "ASM_A", "quantity": 1}]}
        )
        body = assert_problem(c.post("/orders", json=bad), 422)
        rules = {v["rule"] for v in body["violations"]}
        assert "order-id-new" in rules and len(rules) >= 2
        assert [o["id"] for o in c.get("/orders").json()] == ["ORDER_1"]
        assert_problem(c.post("/orders", json=[1, 2]), 422)
        assert_problem(c.post("/orders", json={"orders": "many"}), 422)
        assert_problem(c.get("/orders/NOPE"), 404)
        assert_problem(c.get("/jobs/NOPE"), 404)
        assert_problem(c.get("/holons/NOPE"), 404)


def test_load_a_saved_schedule_checked_first(planned_server: Server):
    saved = json.loads((FIXTURES / "execution_tiny_schedule.json").read_text())
    with planned_server.client() as c:
        r = c.post("/schedule/load", json=saved)
        assert r.status_code == 200, r.text
        assert c.get("/schedule").json()["makespan_s"] == saved["makespan_s"]
        broken = copy.deepcopy(saved)
        broken["operations"][1]["start_s"] = broken["operations"][0]["start_s"]
        broken["operations"][1]["end_s"] = broken["operations"][0]["start_s"] + 1
        body = assert_problem(c.post("/schedule/load", json=broken), 422)
        assert body["violations"] and all(v["file"] == "schedule.json" for v in body["violations"])
        assert c.get("/schedule").json()["makespan_s"] == saved["makespan_s"]


def test_ontology_by_content_negotiation(server: Server):
    with server.client() as c:
        xml = c.get("/ontology")
        assert xml.headers["content-type"].startswith("application/rdf+xml")
        g = Graph().parse(data=xml.content, format="xml")
        assert (None, RDF.type, OWL.Ontology) in g
        ttl = c.get("/ontology", headers={"Accept": "text/turtle"})
        assert ttl.headers["content-type"].startswith("text/turtle")
        assert len(Graph().parse(data=ttl.text, format="turtle")) == len(g)
        assert c.get("/ontology", headers={"Accept": "image/png"}).status_code == 406


def test_openapi_and_operator_page(server: Server):
    with server.client() as c:
        spec = c.get("/openapi.json").json()
        paths = ("/knowledge", "/orders", "/jobs/{job_id}", "/schedule/load", "/snapshot",
                 "/holons/{holon_id}/pause", "/simulation/time", "/events", "/sparql")  # fmt: skip
        for path in paths:
            assert path in spec["paths"], path
        assert c.get("/docs").status_code == 200
        assert c.get("/redoc").status_code == 200
        page = c.get("/")
        assert page.status_code == 200 and "pump-c1" in page.text
        assert c.get("/static/app.js").status_code == 200
        assert c.get("/knowledge/examples").json()["examples"] == ["pump-c1"]
        assert_problem(c.post("/knowledge/examples/..%2F..%2Fetc"), 404)


def test_token_protects_mutating_calls_and_body_size_is_limited(tmp_path):
    srv = start_server(tmp_path, token="s3cret", max_body_bytes=20000)
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            r = c.put("/knowledge", json=case_files())
            body = assert_problem(r, 401)
            assert r.headers["www-authenticate"] == "Bearer" and body["violations"] == []
            wrong = c.put("/knowledge", json=case_files(), headers={"Authorization": "Bearer x"})
            assert_problem(wrong, 401)
            assert_problem(c.post("/simulation/start"), 401)
            ok = c.put("/knowledge", json=case_files(), headers={"Authorization": "Bearer s3cret"})
            assert ok.status_code == 200, ok.text
            assert c.get("/knowledge").status_code == 200  # reading needs no token
            huge = {"orders": [{"id": "X" * 30000, "items": []}]}
            assert_problem(c.post("/orders", json=huge, headers=srv.headers), 413)
    finally:
        srv.stop()


def test_accepted_orders_survive_a_crash(tmp_path):
    srv = start_server(tmp_path)
    try:
        with srv.client() as c:
            assert c.put("/knowledge", json=case_files()).status_code == 200
            job_id = c.post("/orders", json=tiny_order(), headers={"Idempotency-Key": "k"}).json()[
                "job"
            ]["id"]
        srv.kill()
        srv = start_server(tmp_path, store=srv.store)
        with srv.client() as c:
            assert c.get("/orders/ORDER_1").json()["job"] == job_id
            assert wait_job(c, job_id)["status"] == "done"
            replay = c.post("/orders", json=tiny_order(), headers={"Idempotency-Key": "k"})
            assert replay.status_code == 202 and replay.json()["job"]["id"] == job_id
    finally:
        srv.stop()


# -- disruptions (POST /disruptions) -------------------------------------------------------------


@pytest.fixture(scope="module")
def pump_server(tmp_path_factory: pytest.TempPathFactory):
    """A server with the example case pump-c1 loaded and its order ORDER_1 planned."""
    tmp = tmp_path_factory.mktemp("pump")
    srv = start_server(tmp, plan_time_limit_s=4)
    try:
        with srv.client() as c:
            assert c.post("/knowledge/examples/pump-c1").status_code == 200
            r = c.post("/jobs")
            assert r.status_code == 202, r.text
            assert wait_job(c, r.json()["id"])["status"] == "done"
        yield srv
    finally:
        srv.stop()


def run_to_the_end(c: httpx.Client) -> dict:
    assert c.post("/simulation/start", json={"paced": False}).status_code == 200
    wait_for(lambda: c.get("/simulation").json()["state"] == "finished", timeout_s=120)
    return c.get("/simulation/record").json()


def assert_every_operation_once(c: httpx.Client, record: dict) -> None:
    planned = sorted(o["id"] for o in c.get("/schedule").json()["operations"])
    executed = sorted(o["id"] for o in record["executed"]["operations"])
    assert executed == planned or len(executed) == len(set(executed)) == 15
    assert len(executed) == len(set(executed)) and record["executed_completion_s"] is not None


@pytest.mark.parametrize(
    ("unit", "strategy", "applied", "replacement"),
    [
        ("rt2_1", "LOCAL_FIX", "LOCAL_FIX", "rt2_SPARE_1"),
        ("rt3_1", "AUTO", None, None),
        ("rt1_2", "REORGANIZATION", "REORGANIZATION", None),
    ],
)
def test_inject_a_failure_into_a_running_simulation(
    pump_server: Server, unit, strategy, applied, replacement
):
    with pump_server.client() as c:
        c.post("/simulation/reset")
        assert c.get("/disruptions").json() == []
        assert c.post("/simulation/start", json={"speed": 200}).json()["state"] == "running"
        wait_for(lambda: c.get("/simulation").json()["time_s"] > 50)
        r = c.post("/disruptions", json={"unit": unit, "at": None, "strategy": strategy})
        assert r.status_code == 202, r.text
        armed = r.json()
        assert armed["unit"] == unit and armed["requested"] == strategy
        assert armed["status"] in ("armed", "waiting", "handling", "handled")
        assert r.headers["location"] == f"/disruptions/{armed['id']}"
        assert_problem(
            c.post("/disruptions", json={"unit": unit, "strategy": strategy}), 409
        )  # armed already
        record = run_to_the_end(c)
        [d] = c.get("/disruptions").json()
        assert d == c.get(f"/disruptions/{armed['id']}").json()
        assert d["status"] == "handled" and d["unit"] == unit
        assert d["at_s"] == pytest.approx(armed["at_s"], abs=1e-5)
        assert d["station"] and d["handling_duration_s"] is not None
        assert d["chosen_by"] == ("auto" if strategy == "AUTO" else "operator")
        assert d["strategy"] in ("LOCAL_FIX", "REORGANIZATION")
        if applied:
            assert d["strategy"] == applied
        if strategy == "AUTO":
            assert set(d["predicted"]) == {"LOCAL_FIX", "REORGANIZATION"}
        if replacement:
            assert d["replacement"] == replacement
        for key in ("unit", "station", "at_s", "strategy", "chosen_by", "replacement"):
            assert record["disruptions"][0][key] == d[key], key
        assert_every_operation_once(c, record)


def test_failure_at_the_end_of_an_operation_and_bad_requests(pump_server: Server):
    with pump_server.client() as c:
        c.post("/simulation/reset")
        op = c.get("/schedule").json()["operations"][2]["id"]
        r = c.post("/disruptions", json={"unit": "rt2_1", "at": op, "strategy": "LOCAL_FIX"})
        assert r.status_code == 202, r.text
        assert r.json()["status"] == "armed" and r.json()["at_operation_end"] == op
        body = assert_problem(
            c.post("/disruptions", json={"unit": "NOPE", "at": "NO-OP", "strategy": "X"}), 422
        )
        assert {v["rule"] for v in body["violations"]} == {
            "unit-known",
            "operation-known",
            "strategy-known",
        }
        assert all(v["file"] == "request" for v in body["violations"])
        body = assert_problem(c.post("/disruptions", json={"unit": "TRANSPORTER_1", "at": 5}), 422)
        assert [v["rule"] for v in body["violations"]] == ["unit-kind"]
        assert "transporter" in body["violations"][0]["message"]
        assert_problem(c.post("/disruptions", json={"unit": "rt1_1", "at": -3}), 422)
        assert_problem(c.post("/disruptions", json={"at": 3}), 422)
        assert_problem(c.get("/disruptions/99"), 404)
        assert len(c.get("/disruptions").json()) == 1
        record = run_to_the_end(c)
        [d] = c.get("/disruptions").json()
        assert d["status"] == "handled" and d["strategy"] == "LOCAL_FIX"
        ends = {o["id"]: o["end_s"] for o in record["executed"]["operations"]}
        assert d["at_s"] == pytest.approx(ends[op], abs=1e-5)
        assert_every_operation_once(c, record)
        assert_problem(c.post("/disruptions", json={"unit": "rt1_1"}), 409)  # finished


def test_disruptions_need_a_simulation_and_the_token(tmp_path):
    srv = start_server(tmp_path, token="s3cret")
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            assert_problem(c.post("/disruptions", json={"unit": "rt1_1"}), 401)
            assert_problem(c.post("/disruptions", json={"unit": "rt1_1"}, headers=srv.headers), 409)
            assert c.get("/disruptions").json() == []
    finally:
        srv.stop()


def test_an_injected_failure_is_replayed_after_a_crash(tmp_path):
    srv = start_server(tmp_path, plan_time_limit_s=4)
    try:
        with srv.client() as c:
            assert c.post("/knowledge/examples/pump-c1").status_code == 200
            assert wait_job(c, c.post("/jobs").json()["id"])["status"] == "done"
            c.post("/simulation/start", json={"speed": 200})
            wait_for(lambda: c.get("/simulation").json()["time_s"] > 50)
            c.post("/simulation/pause")
            r = c.post("/disruptions", json={"unit": "rt1_2", "strategy": "REORGANIZATION"})
            assert r.status_code == 202, r.text
            assert r.json()["status"] == "handling"  # handled at once: the clock stands
            wait_for(lambda: c.put("/simulation/time", json={"time_s": 6000}).status_code == 200)
            before = c.get("/disruptions").json()
            events = c.get("/events", params={"limit": 10000}).json()
        srv.kill()
        srv = start_server(tmp_path, store=srv.store, plan_time_limit_s=4)
        with srv.client() as c:
            assert c.get("/simulation").json()["state"] == "paused"
            assert c.get("/disruptions").json() == before
            assert c.get("/events", params={"limit": 10000}).json() == events
            record = run_to_the_end(c)
            assert record["disruptions"][0]["strategy"] == "REORGANIZATION"
            assert_every_operation_once(c, record)
    finally:
        srv.stop()
