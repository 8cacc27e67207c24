"""The holons' operator services over HTTP against a real server (R35, R37): each accepted
in a state that allows it and refused with a `409` problem naming the holon's state and
the commands allowed now; `GET /holons/{id}` offers exactly those; a service the kind does
not have is a `409` `holon-command`."""

from __future__ import annotations

import httpx
import pytest

from support.server import Server

PROBLEM = "application/problem+json"


def refused(r: httpx.Response, rule: str) -> dict:
    assert r.status_code == 409, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    body = r.json()
    assert body["type"].endswith("/" + rule)
    return body


def commands(c: httpx.Client, holon_id: str) -> list[str]:
    return [cmd["name"] for cmd in c.get(f"/holons/{holon_id}").json()["commands"]]


def at(c: httpx.Client, t: float) -> None:
    r = c.put("/simulation/time", json={"time_s": t})
    assert r.status_code == 200, r.text


def idle_window(schedule: dict) -> tuple[str, float, float] | None:
    """A station that is IDLE between its ready time and its first operation."""
    for st in schedule["stations"]:
        starts = [o["start_s"] for o in schedule["operations"] if o["station"] == st["id"]]
        if starts and min(starts) - st["ready_s"] > 2.0:
            return st["id"], st["ready_s"], min(starts)
    return None


@pytest.fixture
def plan(planned_server: Server) -> dict:
    with planned_server.client() as c:
        c.post("/simulation/reset")
        return c.get("/schedule").json()


def test_station_pause_and_unpause_over_http(planned_server: Server, plan: dict):
    op = plan["operations"][0]
    station = f"SH-{op['station']}"
    with planned_server.client() as c:
        paused_at = (op["start_s"] + op["end_s"]) / 2
        at(c, paused_at)
        assert c.get(f"/holons/{station}").json()["state"] == "IN_PROCESS"
        assert commands(c, station) == ["pause"]

        body = refused(c.post(f"/holons/{station}/replan"), "illegal-transition")
        assert body["state"] == "IN_PROCESS" and body["allowed"] == ["pause"]
        assert body["detail"] == f"{station} is IN_PROCESS: allowed now: pause"

        r = c.post(f"/holons/{station}/pause")
        assert r.status_code == 200, r.text
        assert r.json()["state"] == "PAUSED"
        assert commands(c, station) == ["unpause"]
        body = refused(c.post(f"/holons/{station}/pause"), "illegal-transition")
        assert body["state"] == "PAUSED" and body["allowed"] == ["unpause"]

        at(c, op["end_s"] + 30)  # paused: the operation does not end
        ops = {o["id"]: o for o in c.get("/simulation/record").json()["operations"]}
        assert ops[op["id"]]["end_s"] is None
        assert c.post(f"/holons/{station}/unpause").json()["state"] == "IN_PROCESS"
        paused_s = op["end_s"] + 30 - paused_at
        at(c, op["end_s"] + paused_s + 1)
        ops = {o["id"]: o for o in c.get("/simulation/record").json()["operations"]}
        assert ops[op["id"]]["end_s"] == pytest.approx(op["end_s"] + paused_s, abs=1e-3)


def test_station_replan_resetup_and_update_schedule_over_http(planned_server: Server, plan: dict):
    window = idle_window(plan)
    if window is None:
        pytest.skip("the plan has no station idle before its first operation")
    station_id, ready, first = window
    station = f"SH-{station_id}"
    with planned_server.client() as c:
        at(c, (ready + first) / 2)
        assert commands(c, station) == ["pause", "replan"]
        body = refused(c.post(f"/holons/{station}/resetup"), "illegal-transition")
        assert body["state"] == "IDLE" and body["allowed"] == ["pause", "replan"]
        assert c.post(f"/holons/{station}/replan").json()["state"] == "IN_REPLAN"
        assert commands(c, station) == ["resetup", "update_schedule"]
        assert c.post(f"/holons/{station}/resetup").json()["state"] == "IN_SETUP"
        refused(c.post(f"/holons/{station}/update_schedule"), "illegal-transition")
        setup_s = plan_setup_s(plan, station_id)
        now = c.get("/simulation").json()["time_s"]
        at(c, now + setup_s / 2)
        assert c.get(f"/holons/{station}").json()["state"] == "IN_SETUP"  # its setup again
        at(c, now + setup_s + 1e-3)
        assert c.get(f"/holons/{station}").json()["state"] in ("IDLE", "IN_PROCESS")
        if c.get(f"/holons/{station}").json()["state"] == "IDLE":
            assert c.post(f"/holons/{station}/replan").json()["state"] == "IN_REPLAN"
            r = c.post(f"/holons/{station}/update_schedule")
            assert r.status_code == 200 and r.json()["state"] == "IDLE"


def plan_setup_s(plan: dict, station_id: str) -> float:
    st = next(s for s in plan["stations"] if s["id"] == station_id)
    return float(st["ready_s"] - st["setup_start_s"])


def test_order_update_schedule_and_equipment_abort_over_http(planned_server: Server, plan: dict):
    op = plan["operations"][0]
    station = next(s for s in plan["stations"] if s["id"] == op["station"])
    with planned_server.client() as c:
        at(c, (op["start_s"] + op["end_s"]) / 2)
        order = f"OH-{op['order']}-{op['assembly']}"  # the order holon of its assembly
        assert c.post(f"/holons/{order}/replan").json()["state"] == "IN_REPLAN"
        body = refused(c.post(f"/holons/{order}/pause"), "illegal-transition")
        assert body["state"] == "IN_REPLAN" and body["allowed"] == ["update_schedule"]
        assert c.post(f"/holons/{order}/update_schedule").json()["state"] == "PLANNED"

        units = {
            h["id"]: h for h in c.get("/holons", params={"kind": "AssemblyEquipmentHolon"}).json()
        }
        idle = next(h for h, v in units.items() if v["state"] == "IDLE")
        body = refused(c.post(f"/holons/{idle}/abort"), "illegal-transition")
        assert body["state"] == "IDLE" and body["allowed"] == []

        unit = f"AEH-{station['equipment'][0]}"
        assert commands(c, unit) == ["abort"]
        r = c.post(f"/holons/{unit}/abort")
        assert r.status_code == 200, r.text
        disruptions = c.get("/disruptions").json()
        assert [d["unit"] for d in disruptions] == [station["equipment"][0]]
        assert disruptions[0]["requested"] == "AUTO"


def test_a_service_the_kind_does_not_have_is_refused(planned_server: Server, plan: dict):
    with planned_server.client() as c:
        at(c, 1.0)
        station = f"SH-{plan['stations'][0]['id']}"
        body = refused(c.post(f"/holons/{station}/abort"), "holon-command")
        assert "pause, unpause, resetup, replan, update_schedule" in body["detail"]
        sub = next(h["id"] for h in c.get("/holons", params={"kind": "SubAssemblyHolon"}).json())
        refused(c.post(f"/holons/{sub}/pause"), "holon-command")
        assert c.post(f"/holons/{station}/explode").status_code == 404
        table = c.get("/holons/commands").json()
        assert table["StationHolon"]["IN_REPLAN"] == ["resetup", "update_schedule"]
        assert table["AssemblyEquipmentHolon"]["SETUP"] == ["abort"]
