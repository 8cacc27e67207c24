"""`POST /orders` while a paced run runs (issue 14, item 1), through the real HTTP server:
accepted at once, planned from the state and put in force inside the execution, no reset."""

from __future__ import annotations

import time

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from support.server import (
    Server,
    paced_tiny_run,
    tiny_order,
    wait_for,
    wait_job,
)


def test_an_order_posted_while_a_paced_run_runs_is_executed_without_a_reset(server: Server):
    with server.client() as c:
        before = paced_tiny_run(c)

        t0 = time.perf_counter()
        r = c.post("/orders", json=tiny_order("ORDER_2", quantity=1))
        answered_s = time.perf_counter() - t0
        assert r.status_code == 202, r.text
        assert r.json()["job"]["status"] in ("queued", "running")  # not waiting for the planner
        assert answered_s < 2.0
        job = wait_job(c, r.json()["job"]["id"])
        assert job["status"] == "done", job
        assert job["result"]["live"]["mode"] == "replan"
        assert isinstance(job["result"]["churn"], int)

        status = c.get("/simulation").json()
        assert status["state"] == "running" and status["time_s"] > 60  # not reset
        events = c.get("/events", params={"limit": 10000}).json()
        assert events[: len(before)] == before  # the transitions before stay
        assert [e["sequence"] for e in events] == list(range(1, len(events) + 1))
        schedule = c.get("/schedule").json()
        assert {o["id"] for o in schedule["operations"] if o["assembly"] == "AH-2"} == {
            "AH-2-OP-X_1", "AH-2-OP-X_2", "AH-2-OP-X_3"}  # fmt: skip

        c.post("/simulation/pause")
        assert c.put("/simulation/time", json={"time_s": 10_000}).status_code == 200
        wait_for(lambda: c.get("/simulation").json()["state"] == "finished")
        record = c.get("/simulation/record").json()
        case = Case.from_json_files(c.get("/knowledge").json())
        executed = Schedule.from_json(record["executed"])
        assert check_schedule(case, executed, allow_spares=True) == []
        assert {o.assembly for o in executed.operations} == {"AH-0", "AH-1", "AH-2"}
        assert c.get("/orders/ORDER_2").json()["status"] == "DONE"
