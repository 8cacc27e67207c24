"""`DELETE` and `PATCH /orders/{id}` while a run is under way (issue 14, item 3), through the
real HTTP server: the cancel re-planned live, each change recorded with who and when, the
errors answered as problems that name the order, its state or the field."""

from __future__ import annotations

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from support.server import (
    Server,
    planned_tiny,
    tiny_order,
    wait_for,
    wait_job,
)


def test_cancel_and_update_orders_during_a_run(server: Server):
    with server.client() as c:
        planned_tiny(c)
        assert c.put("/simulation/time", json={"time_s": 30}).status_code == 200
        for order_id in ("ORDER_2", "ORDER_3"):
            r = c.post("/orders", json=tiny_order(order_id, quantity=1))
            assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
        assert c.put("/simulation/time", json={"time_s": 40}).status_code == 200

        r = c.delete("/orders/ORDER_2", headers={"X-Operator": "alice"})
        assert r.status_code == 200, r.text
        answer = r.json()
        assert answer["removed"] == ["AH-2"] and answer["kept"] == []
        assert answer["change"]["who"] == "alice" and answer["change"]["at_s"] == 40.0
        assert answer["live"]["mode"] == "replan"
        planned = {o["assembly"] for o in c.get("/schedule").json()["operations"]}
        assert planned == {"AH-0", "AH-1", "AH-3"}

        r = c.patch("/orders/ORDER_3", json={"priority": 3})
        assert r.status_code == 200, r.text
        assert r.json()["change"]["who"] == "api"
        assert wait_job(c, r.json()["job"]["id"])["status"] == "done"

        problems = [
            (c.delete("/orders/NOPE"), 404, "NOPE"),
            (c.delete("/orders/ORDER_2"), 409, "CANCELLED"),
            (c.patch("/orders/ORDER_3", json={"due": 5}), 422, "/due"),
            (c.patch("/orders/ORDER_3", json={"latest_finish_s": "soon"}), 422, "latest_finish_s"),
        ]
        for response, status, names in problems:
            assert response.status_code == status, response.text
            assert response.headers["content-type"].startswith("application/problem+json")
            assert names in response.text
        order_3 = c.get("/orders/ORDER_3").json()
        assert order_3["order"]["priority"] == 3 and len(order_3["changes"]) == 1

        assert c.put("/simulation/time", json={"time_s": 100_000}).status_code == 200
        wait_for(lambda: c.get("/simulation").json()["state"] == "finished")
        r = c.delete("/orders/ORDER_1")
        assert r.status_code == 409 and r.json()["state"] == "DONE"
        record = c.get("/simulation/record").json()
        case = Case.from_json_files(c.get("/knowledge").json())
        executed = Schedule.from_json(record["executed"])
        assert check_schedule(case, executed, allow_spares=True) == []
        assert {o.assembly for o in executed.operations} == {"AH-0", "AH-1", "AH-3"}
        order_2 = c.get("/orders/ORDER_2").json()
        assert order_2["status"] == "CANCELLED"
        assert [ch["kind"] for ch in order_2["changes"]] == ["cancel"]
