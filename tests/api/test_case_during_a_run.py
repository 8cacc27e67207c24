"""A whole new case (PUT /knowledge, an example, a generated case) would end the run of the
plan in force: refused with 409 while a run is under way, nothing changed; allowed again once
the simulation is reset."""

from __future__ import annotations

from support.server import Server, case_files


def test_a_new_case_is_refused_while_a_run_is_under_way(planned_server: Server):
    with planned_server.client() as c:
        assert c.post("/simulation/start", json={"speed": 5}).status_code == 200
        c.post("/simulation/pause")
        before = c.get("/events", params={"limit": 10000}).json()
        schedule = c.get("/schedule").json()
        for method, path, body in (
            ("PUT", "/knowledge", case_files()),
            ("POST", "/knowledge/examples/pump-c1", None),
            ("POST", "/knowledge/generate", {"case": "l1", "seed": 0}),
        ):
            r = c.request(method, path, json=body)
            assert r.status_code == 409, (path, r.text)
            problem = r.json()
            assert problem["type"].endswith("/run-in-progress")
            assert "POST /simulation/reset" in problem["detail"] and "paused" in problem["detail"]
        # nothing changed: the same plan, the same run, still paused
        assert c.get("/schedule").json() == schedule
        assert c.get("/events", params={"limit": 10000}).json() == before
        assert c.get("/simulation").json()["state"] == "paused"
        assert c.post("/simulation/reset").status_code == 200
        assert c.put("/knowledge", json=case_files()).status_code == 200
