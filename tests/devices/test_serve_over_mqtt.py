"""`lmas serve --devices vda5050`: the service's execution drives the fleet simulator through
a real broker, the case and its plan given over HTTP."""

from __future__ import annotations

from pathlib import Path

from lmas_kg.cli.main import main
from lmas_kg.knowledge.case import Case
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from support.broker import Broker
from support.fleet_run import LATENCY_ONLY, Recorder
from support.server import planned_tiny, start_server, wait_for
from support.vda_master import SPEED


def test_the_service_runs_the_plan_on_the_vehicles(tmp_path: Path, broker: Broker, start_fleet):
    start_fleet()
    recorder = Recorder(broker.url)
    recorder.start()
    server = start_server(tmp_path, devices="vda5050", mqtt=broker.url, device_speed=SPEED)
    try:
        with server.client() as c:
            planned_tiny(c)
            started = c.post("/simulation/start", json={"speed": 5})  # the fleet's speed wins
            assert started.status_code == 200, started.text
            wait_for(lambda: c.get("/simulation").json()["state"] == "finished", timeout_s=60)
            status = c.get("/simulation").json()
            record = c.get("/simulation/record").json()
            case = Case.from_json_files(c.get("/knowledge").json())
    finally:
        server.stop()
        recorder.client.close()
    assert status["error"] is None and status["speed"] == SPEED
    assert recorder.problems == []
    assert recorder.count.get("order", 0) > 0  # the vehicles were driven, not simulated
    planned = {o["id"] for o in record["schedule"]["operations"]}
    assert {o["id"] for o in record["operations"] if o["end_s"] is not None} == planned
    executed = Schedule.from_json(record["executed"])
    problems = check_schedule(case, executed)
    assert [p for p in problems if p.rule not in LATENCY_ONLY] == []


def test_a_broker_that_cannot_be_reached_is_named_when_the_run_starts(tmp_path: Path):
    server = start_server(
        tmp_path, devices="vda5050", mqtt="mqtt://127.0.0.1:9", device_speed=SPEED
    )
    try:
        with server.client() as c:
            planned_tiny(c)
            refused = c.post("/simulation/start", json={})
            state = c.get("/simulation").json()["state"]
    finally:
        server.stop()
    assert refused.status_code == 409
    problem = refused.json()
    assert problem["type"].endswith("/devices-unavailable") and problem["devices"] == "vda5050"
    assert "cannot reach the MQTT broker mqtt://127.0.0.1:9" in problem["detail"]
    assert state == "idle"


def test_serve_with_vehicles_needs_a_broker_and_a_speed(capsys):
    serve = ["serve", "--store", ":memory:", "--devices", "vda5050"]
    assert main([*serve, "--speed", "10"]) == 2
    assert "devices vda5050 need the broker's URL (--mqtt)" in capsys.readouterr().err
    assert main([*serve, "--mqtt", "http://x", "--speed", "1"]) == 2
    assert "mqtt://host[:port]" in capsys.readouterr().err
