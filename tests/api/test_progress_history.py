"""Orders' progress, a holon's detail and the planning history, against a real server (one
per module, restarted on the same store in the last test). The tests run in file order:
each starts from the state the one before left."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from support.server import Server, case_files, start_server, wait_job

DUE = {"ORDER_1": 10000.0, "ORDER_2": 100.0}  # ORDER_2 cannot be on time
COMMANDS = ("pause", "unpause", "replan", "update_schedule")  # an order holon's


@dataclass
class Run:
    """The module's server (replaced by a restart) and what the tests learn on the way."""

    tmp: Path
    server: Server
    job: str = ""
    seen: dict[str, object] = field(default_factory=dict)

    def client(self) -> httpx.Client:
        return self.server.client()


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    tmp = tmp_path_factory.mktemp("progress")
    state = Run(tmp, start_server(tmp))
    try:
        yield state
    finally:
        state.server.stop()


def two_orders_case() -> dict:
    files = case_files(without_orders=False)
    orders = files["customer_order.json"]
    first = orders["orders"][0]
    second = {**first, "id": "ORDER_2", "items": [{"assembly_type": "ASM_A", "quantity": 1}]}
    orders["orders"] = [
        first | {"latest_finish_s": DUE["ORDER_1"]},
        second | {"latest_finish_s": DUE["ORDER_2"]},
    ]
    orders["optimization"]["time_limit_s"] = 3
    return files


def problem_rule(r: httpx.Response, status: int) -> str:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    return r.json()["type"].rsplit("/", 1)[-1]


def ops_of(schedule: dict, order: str) -> list[dict]:
    return [o for o in schedule["operations"] if o["order"] == order]


def first_route(schedule: dict) -> tuple[str, str]:
    """ORDER_1's assembly whose operation ends first, with its order holon's id: in
    process at `mid` (one holon per assembly)."""
    first = min(ops_of(schedule, "ORDER_1"), key=lambda o: (o["end_s"], o["id"]))
    return first["assembly"], f"OH-ORDER_1-{first['assembly']}"


def progress(c: httpx.Client) -> dict[str, dict]:
    listed = {o["id"]: o["progress"] for o in c.get("/orders").json()}
    for order, shown in listed.items():  # one order's view says the same as the list
        assert c.get(f"/orders/{order}").json()["progress"] == shown
    return listed


def test_before_planning_progress_is_null_and_no_planning_history(run: Run):
    with run.client() as c:
        assert c.put("/knowledge", json=two_orders_case()).status_code == 200
        assert problem_rule(c.get("/planning/history"), 404) == "planning-history"
        for order, p in progress(c).items():
            assert p["latest_finish_s"] == DUE[order]
            assert {k for k, v in p.items() if v is not None} == {"latest_finish_s"}
        r = c.post("/jobs")
        assert r.status_code == 202, r.text
        job = wait_job(c, r.json()["id"])
        assert job["status"] == "done", job
        run.job = job["id"]


def test_progress_follows_the_plan_and_the_run(run: Run):
    with run.client() as c:
        schedule = c.get("/schedule").json()
        for order, p in progress(c).items():
            ops = ops_of(schedule, order)
            planned = max(o["end_s"] for o in ops)
            assert p["operations"] == len(ops) and p["operations_done"] == 0
            assert p["planned_completion_s"] == pytest.approx(planned)
            assert p["projected_completion_s"] == pytest.approx(planned)  # nothing late yet
            assert p["lateness_s"] == pytest.approx(planned - DUE[order])
            assert p["tardiness_s"] == pytest.approx(max(0.0, planned - DUE[order]))

        ends = sorted(o["end_s"] for o in ops_of(schedule, "ORDER_1"))
        mid = ends[0] + 1.0
        assert mid < ends[-1]
        assert c.put("/simulation/time", json={"time_s": mid}).status_code == 200
        record = c.get("/simulation/record").json()
        mine = {o["id"] for o in ops_of(schedule, "ORDER_1")}
        finished = [o for o in record["operations"] if o["id"] in mine and o["end_s"] is not None]
        p = progress(c)["ORDER_1"]
        assert 0 < p["operations_done"] < p["operations"]
        assert p["operations_done"] == len(finished)
        assert p["projected_completion_s"] >= p["planned_completion_s"]

        status = c.put("/simulation/time", json={"time_s": 1e6}).json()
        assert status["finished"], status
        record = c.get("/simulation/record").json()
        executed_end = {o["id"]: o["end_s"] for o in record["operations"]}
        for order, p in progress(c).items():
            done = max(executed_end[o["id"]] for o in ops_of(schedule, order))
            assert p["operations_done"] == p["operations"]
            assert p["projected_completion_s"] == pytest.approx(done)
            assert p["lateness_s"] == pytest.approx(done - DUE[order])
            assert p["tardiness_s"] == pytest.approx(max(0.0, done - DUE[order]))
        assert progress(c)["ORDER_2"]["tardiness_s"] > 0
        run.seen["mid"] = mid


def commands(c: httpx.Client, holon: str) -> list[str]:
    detail = c.get(f"/holons/{holon}").json()
    for command in detail["commands"]:
        assert command["method"] == "POST"
        assert command["path"] == f"/holons/{holon}/{command['name']}"
    return [command["name"] for command in detail["commands"]]


def assert_unlisted_are_refused(c: httpx.Client, holon: str) -> list[str]:
    """Every command the holon does not list is refused with 409 and changes nothing."""
    listed = commands(c, holon)
    state = c.get(f"/holons/{holon}").json()["state"]
    for name in set(COMMANDS) - set(listed):
        assert problem_rule(c.post(f"/holons/{holon}/{name}"), 409) == "illegal-transition"
        assert c.get(f"/holons/{holon}").json()["state"] == state
    return listed


def accept(c: httpx.Client, holon: str, name: str, state: str) -> None:
    r = c.post(f"/holons/{holon}/{name}")
    assert r.status_code == 200, r.text
    assert r.json()["state"] == state


def test_holon_detail_history_schedule_and_commands(run: Run):
    with run.client() as c:
        c.post("/simulation/reset")
        c.put("/simulation/time", json={"time_s": run.seen["mid"]})
        schedule = c.get("/schedule").json()
        assembly, route = first_route(schedule)
        order = c.get(f"/holons/{route}").json()
        assert order["state"] == "IN_PROCESS"
        assert order["controls"].endswith(f"/assembly/{assembly}")
        assert c.get("/orders/ORDER_1").json()["status"] == "IN_PROCESS"
        events = c.get("/events", params={"holon": route, "limit": 10000}).json()
        assert order["history"] == [{k: v for k, v in e.items() if k != "holon"} for e in events]
        assert order["history"][-1]["to"] == order["state"]
        assert [e["sequence"] for e in order["events"]] == [
            e["sequence"] for e in reversed(order["history"])
        ][:20]
        planned = sorted(  # its route: its assembly's operations
            (o for o in schedule["operations"] if o["assembly"] == assembly),
            key=lambda o: (o["start_s"], o["end_s"]),
        )
        assert [
            (a["kind"], a["id"], a["station"], a["start_s"], a["end_s"]) for a in order["schedule"]
        ] == [("operation", o["id"], o["station"], o["start_s"], o["end_s"]) for o in planned]

        st = schedule["stations"][0]
        station = c.get(f"/holons/SH-{st['id']}").json()
        by_state = c.get("/holons/commands").json()["StationHolon"]
        assert commands(c, f"SH-{st['id']}") == by_state.get(station["state"], [])
        assert station["schedule"][0] == {
            "kind": "setup", "id": None, "station": st["id"],
            "start_s": st["setup_start_s"], "end_s": st["ready_s"],
        }  # fmt: skip
        on_station = {o["id"] for o in schedule["operations"] if o["station"] == st["id"]}
        assert {a["id"] for a in station["schedule"][1:]} == on_station
        unit = st["equipment"][0]
        equipment = c.get(f"/holons/AEH-{unit}").json()
        moves = [m for m in schedule["equipment_moves"] if m["equipment"] == unit]
        assert [a for a in equipment["schedule"] if a["kind"] == "move"] == [
            {"kind": "move", "id": None, "station": m["station"], "start_s": m["start_s"],
             "end_s": m["end_s"]} for m in moves
        ]  # fmt: skip
        assert on_station <= {a["id"] for a in equipment["schedule"] if a["kind"] == "operation"}
        sub = c.get("/holons/SAH-AH-0").json()
        assert {a["id"] for a in sub["schedule"] if a["kind"] == "operation"} == {
            o["id"] for o in schedule["operations"] if o["assembly"] == "AH-0"
        }
        transports = [t for t in schedule["transports"] if t["assembly"] == "AH-0"]
        assert len([a for a in sub["schedule"] if a["kind"] == "transport"]) == len(transports)
        assert problem_rule(c.post(f"/holons/SH-{st['id']}/abort"), 409) == "holon-command"
        assert problem_rule(c.get("/holons/NOPE"), 404) == "holon"

        # each listed command is accepted, each other one refused: in every state met
        assert assert_unlisted_are_refused(c, route) == ["pause", "replan"]
        accept(c, route, "pause", "PAUSED")
        assert assert_unlisted_are_refused(c, route) == ["unpause", "replan"]
        accept(c, route, "unpause", "IN_PROCESS")
        accept(c, route, "replan", "IN_REPLAN")
        assert assert_unlisted_are_refused(c, route) == ["update_schedule"]
        accept(c, route, "update_schedule", "PLANNED")
        c.post("/simulation/reset")
        c.put("/simulation/time", json={"time_s": run.seen["mid"]})
        accept(c, route, "pause", "PAUSED")
        accept(c, route, "replan", "IN_REPLAN")
        c.post("/simulation/reset")


def assert_curve(history: dict, job: dict) -> None:
    curve = history["curve"]
    assert 1 <= len(curve) <= 300
    elapsed = [p["elapsed_s"] for p in curve]
    assert elapsed == sorted(elapsed)
    assert curve[-1]["incumbent_s"] == job["result"]["makespan_s"]
    for p in curve:
        if p["incumbent_s"] is not None and p["bound_s"] is not None:
            assert p["bound_s"] <= p["incumbent_s"] + 1e-6, p


def test_planning_history_survives_a_restart(run: Run):
    with run.client() as c:
        job = c.get(f"/jobs/{run.job}").json()
        history = c.get(f"/jobs/{run.job}/history").json()
        assert_curve(history, job)
        assert history["input"]["orders"] == ["ORDER_1", "ORDER_2"]
        assert history["input"]["time_limit_s"] == 3
        assert history["model"]["assemblies"] == 3 and history["model"]["operations"] == 9
        assert history["model"]["engine"].startswith("ortools-cpsat")
        assert history["solution"] == {k: job["result"][k] for k in history["solution"]}
        assert c.get("/planning/history").json() == history
        assert problem_rule(c.get("/jobs/nope/history"), 404) == "job"
    run.server.stop()
    run.server = start_server(run.tmp, store=run.server.store)
    with run.client() as c:
        assert c.get(f"/jobs/{run.job}/history").json() == history
        assert c.get("/planning/history").json() == history
