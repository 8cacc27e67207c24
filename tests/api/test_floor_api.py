"""`GET /floor` and `GET /floor.js` against a real server: no case, a case without a plan, a
plan not executed (the initial positions), a paced run under way (its present, with an ETag
and 304) and the run finished (every station of the plan)."""

from __future__ import annotations

import pytest

from support.server import case_files, tiny_order, wait_for, wait_job


def test_no_case_is_a_404_problem(server):
    with server.client() as c:
        r = c.get("/floor")
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("application/problem+json")


def test_the_script_is_served(server):
    with server.client() as c:
        r = c.get("/floor.js")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/javascript")
    assert "window.FloorMap" in r.text


def test_before_the_run_only_the_initial_positions(server):
    with server.client() as c:
        assert c.put("/knowledge", json=case_files()).status_code == 200
        empty = c.get("/floor").json()
        assert empty["stations"] == [] and empty["horizon_s"] == 0.0 and empty["now_s"] is None
        r = c.post("/orders", json=tiny_order())
        wait_job(c, r.json()["job"]["id"])
        model = c.get("/floor").json()
        assert model["horizon_s"] == c.get("/schedule").json()["makespan_s"]
    units = {u["id"]: u["location"] for u in case_files()["assembly_equipment.json"]}
    assert {m["id"]: m["start_cell"] for m in model["movers"]} == units
    assert all(m["moves"] == [] for m in model["movers"])
    assert model["stations"] == [] and model["assemblies"] == []
    assert (model["grid"]["width"], model["grid"]["height"]) == (4, 4)


def test_during_and_after_a_run(server):
    with server.client() as c:
        plan = c.get("/schedule").json()
        assert c.post("/simulation/start", json={"speed": 100}).status_code == 200
        model = wait_for(lambda: _moving(c.get("/floor").json()), timeout_s=30, interval=0.05)
        assert 0 < model["now_s"] < plan["makespan_s"]
        assert all(s["setup_start_s"] <= model["now_s"] for s in model["stations"])
        wait_for(lambda: c.get("/simulation").json()["state"] == "finished", timeout_s=60)
        r = c.get("/floor")
        done = r.json()
        again = c.get("/floor", headers={"If-None-Match": r.headers["etag"]})
        assert again.status_code == 304 and again.content == b""
    assert {s["id"] for s in done["stations"]} == {s["id"] for s in plan["stations"]}
    assert all(a["done_s"] is not None for a in done["assemblies"])
    assert done["now_s"] == pytest.approx(plan["makespan_s"])


def _moving(model: dict) -> dict | None:
    """The model when something has started and the run is not over."""
    now = model["now_s"]
    started = any(m["moves"] for m in model["movers"])
    return model if now is not None and now > 0 and started and model["stations"] else None
