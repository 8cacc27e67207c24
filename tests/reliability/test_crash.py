"""Crash safety: `kill -9` of a real server on an on-disk store in the middle of a paced
simulation and in the middle of order submissions, at several random moments.

After every kill the store the dead process left is opened as it is (before any recovery of
the service runs) and checked with SPARQL: no transition and no order is half-written.
Then the server is started again on it: the simulation resumes from its last committed
time with the same history, every order that was answered 2xx is still there with its
job, and an unanswered one retried with its Idempotency-Key is stored exactly once.
"""

from __future__ import annotations

import gc
import itertools
import os
import random
import threading
import time

import httpx
import pytest

from lmas_kg.holons.transitions import state_name
from lmas_kg.service import Service, ServiceConfig
from lmas_kg.simulation.clock import Clock
from reliability_support import (
    EXECUTION,
    KNOWLEDGE,
    OpenedStore,
    case_files,
    events,
    execution_violations,
    opened_store,
    order,
    order_violations,
    select,
    start_server,
    wait_for,
    wait_job,
)

SEED = int(os.environ.get("LMAS_RELIABILITY_SEED", "8"))
KILLS = int(os.environ.get("LMAS_RELIABILITY_KILLS", "5"))
OPS_PER_ASSEMBLY = 3  # ASM_A of the tiny case: X_1, X_2, X_3


class _Endpoint:
    """`select` over a live server, in the shape `execution_violations` takes."""

    def __init__(self, url: str) -> None:
        self.url = url

    def select(self, query: str):
        return select(self.url, query)


def _event_key(e: dict, ids: dict[str, str]) -> tuple:
    """An event of the graph as the REST API tells it: (sequence, holon id, from, to, t)."""
    return (e["seq"], ids[e["holon"]], state_name(e["from"]), state_name(e["to"]), round(e["t"], 6))


def _rest_event_key(e: dict) -> tuple:
    return (e["sequence"], e["holon"], e["from"], e["to"], round(e["time_s"], 6))


def _holon_ids(db) -> dict[str, str]:
    rows = db.select(
        "SELECT ?h ?id WHERE { GRAPH <https://w3id.org/lmas-kg/graph/execution> "
        "{ ?h dcterms:identifier ?id } }"
    )
    return {r["h"]: r["id"] for r in rows}


def _assert_snapshot_matches_log(c: httpx.Client) -> None:
    """The snapshot is one instant of the event log: its holon states are those the first
    `last_event` events leave (the simulation may run on meanwhile; earlier events stay)."""
    snap = c.get("/snapshot").json()
    n = snap["last_event"]
    history = c.get("/events", params={"limit": 10000}).json()[:n]
    assert [e["sequence"] for e in history] == list(range(1, n + 1))
    last = {}
    for e in history:
        last[e["holon"]] = e["to"]
    states = {h["id"]: h["state"] for h in snap["holons"]}
    for holon, to in last.items():
        assert states[holon] == to, (holon, states[holon], to)
    assert snap["simulation"]["transitions"] >= n


def test_the_consistency_rules_catch_half_written_transitions_and_orders():
    """The checks below can fail: a transition or an order missing a part is reported."""
    service = Service.open(None, ServiceConfig(plan_time_limit_s=2, plan_threads=1))
    service.start()
    try:
        service.put_knowledge(case_files())
        job, _ = service.submit_orders(order("ORDER_1", 2))
        assert service.wait_for_job(job.id, 60).status == "done"
        service.start_simulation(paced=False)
        wait_for(lambda: service.simulation_status()["state"] == "finished")
        db = OpenedStore(service.store._store)
        assert execution_violations(db) == [] and len(events(db)) > 10
        assert order_violations(db, OPS_PER_ASSEMBLY) == ([], {"ORDER_1"})

        hol, execution = "https://w3id.org/lmas-kg/hollonto#", EXECUTION
        e5 = "https://w3id.org/lmas-kg/id/event/5"
        service.store.update(f"DELETE WHERE {{ GRAPH <{execution}> {{ <{e5}> <{hol}cause> ?c }} }}")
        service.store.update(
            f"INSERT DATA {{ GRAPH <{execution}> {{ <urn:x> <{hol}toState> <{hol}Order_DONE> }} }}"
        )
        service.store.update(
            f"DELETE WHERE {{ GRAPH <{execution}> {{ ?h <{hol}hasState> ?s . "
            f"?h <http://purl.org/dc/terms/identifier> 'OH-ORDER_1-AH-0' }} }}"
        )
        service.store.update(
            f"INSERT DATA {{ GRAPH <{execution}> {{ "
            f"<https://w3id.org/lmas-kg/id/holon/SH-SH_1> <{hol}hasState> "
            f"<{hol}Station_IDLE> }} }}"
        )
        rules = {v.split(":", 1)[0] for v in execution_violations(db)}
        assert {"incomplete-event", "untyped-event", "states", "state-is-last-event"} <= rules
        service.store.update(
            f"DELETE WHERE {{ GRAPH <{KNOWLEDGE}> {{ "
            f"<https://w3id.org/lmas-kg/id/operation/AH-1-OP-X_2> ?p ?o }} }}"
        )
        bad, _ = order_violations(db, OPS_PER_ASSEMBLY)
        assert bad == ["ORDER_1: 5 operations for 2 assemblies"]
    finally:
        service.close()


def test_a_crash_during_the_recovery_replay_loses_no_progress(tmp_path, monkeypatch):
    """A restart replays the execution from the start, rewriting the execution graph; a
    crash half-way through that replay leaves a shorter history in the store. The next
    start must still resume at the original time, with the original history."""
    config = ServiceConfig(plan_time_limit_s=2, plan_threads=1)
    first = Service.open(tmp_path / "store", config)
    first.start()
    first.put_knowledge(case_files())
    job, _ = first.submit_orders(order("ORDER_1", 2))
    assert first.wait_for_job(job.id, 60).status == "done"
    first.set_simulation_time(300.0)
    history = first.events(limit=10000)
    first.close()
    del first
    gc.collect()

    advance_to = Clock.advance_to

    def dies_half_way(clock: Clock, t: float) -> None:
        advance_to(clock, t / 2)
        raise SystemExit("killed during the replay")

    monkeypatch.setattr(Clock, "advance_to", dies_half_way)
    second = Service.open(tmp_path / "store", config)
    with pytest.raises(SystemExit):
        second.start()
    assert 0 < len(second.events(limit=10000)) < len(history)  # a shorter history was left
    second.close()
    del second
    gc.collect()
    monkeypatch.undo()

    third = Service.open(tmp_path / "store", config)
    try:
        third.start()
        status = third.simulation_status()
        assert status["time_s"] == 300.0 and status["state"] == "paused", status
        assert third.events(limit=10000) == history
        assert execution_violations(OpenedStore(third.store._store)) == []
    finally:
        third.close()


@pytest.mark.slow
def test_kill_minus_9_during_a_paced_simulation(tmp_path):
    rng = random.Random(SEED)
    srv = start_server(tmp_path, plan_time_limit_s=3)
    try:
        with srv.client() as c:
            assert c.put("/knowledge", json=case_files()).status_code == 200
            r = c.post("/orders", json=order("ORDER_1", 2, time_limit_s=2))
            assert r.status_code == 202, r.text
            assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
            makespan = c.get("/schedule").json()["makespan_s"]
            # ~12 s of wall time for the whole run: every kill lands in the middle of it
            assert c.post("/simulation/start", json={"speed": 50}).json()["state"] == "running"

        for cycle in range(KILLS):
            time.sleep(rng.uniform(0.2, 1.5))
            with httpx.Client(base_url=srv.url, timeout=30) as c:
                seen = c.get("/events", params={"limit": 10000}).json()
            srv.kill()

            # the store as the crash left it: it opens, nothing is half-written
            with opened_store(srv.store) as db:
                bad = execution_violations(db)
                log = events(db)
                ids = _holon_ids(db)
            assert not bad, (cycle, bad)
            crashed = [_event_key(e, ids) for e in log]
            # nothing a client saw committed was lost; the run was still under way
            assert crashed[: len(seen)] == [_rest_event_key(e) for e in seen]
            assert log and log[-1]["t"] < makespan
            last_committed = log[-1]["t"]

            srv = start_server(tmp_path, store=srv.store, plan_time_limit_s=3)
            with srv.client() as c:
                status = c.get("/simulation").json()
                assert status["state"] in ("running", "finished"), status
                assert status["speed"] == 50
                assert status["time_s"] >= last_committed  # resumed, not restarted
                after = c.get("/events", params={"limit": 10000}).json()
                # the replay wrote the same history up to the last committed event
                assert [_rest_event_key(e) for e in after[: len(crashed)]] == crashed
                bad = execution_violations(_Endpoint(srv.url))
                assert not bad, (cycle, bad)
                _assert_snapshot_matches_log(c)

        with srv.client() as c:  # run to the end as fast as possible: the plan, executed
            c.post("/simulation/start", json={"paced": False})
            wait_for(lambda: c.get("/simulation").json()["state"] == "finished", 60)
            record = c.get("/simulation/record").json()
            assert record["executed_completion_s"] == pytest.approx(makespan)
            assert record["drift_s"] == 0.0
            assert not execution_violations(_Endpoint(srv.url))
            _assert_snapshot_matches_log(c)
            assert c.get("/holons/OH-ORDER_1-AH-0").json()["state"] == "DONE"
    finally:
        srv.stop()


@pytest.mark.slow
def test_kill_minus_9_during_order_submissions(tmp_path):
    rng = random.Random(SEED + 1)
    srv = start_server(tmp_path, plan_time_limit_s=1)
    sent: dict[str, tuple[str, dict]] = {}  # order id -> (Idempotency-Key, body)
    accepted: dict[str, str] = {}  # order id -> job id, for every 2xx answer
    unexpected: list[str] = []
    numbers = itertools.count()
    try:
        with srv.client() as c:
            assert c.put("/knowledge", json=case_files()).status_code == 200

        for cycle in range(KILLS):
            stop = threading.Event()

            def submit(url: str = srv.url, stop: threading.Event = stop) -> None:
                with httpx.Client(base_url=url, timeout=30) as c:
                    while not stop.is_set():
                        i = next(numbers)
                        oid, key = f"K{i}", f"key-{i}"
                        sent[oid] = (key, order(oid))
                        try:
                            r = c.post(
                                "/orders", json=sent[oid][1], headers={"Idempotency-Key": key}
                            )
                        except httpx.HTTPError:
                            return  # the server died under this request
                        if r.status_code == 202:
                            accepted[oid] = r.json()["job"]["id"]
                        else:
                            unexpected.append(f"{oid}: {r.status_code} {r.text[:200]}")

            clients = [threading.Thread(target=submit) for _ in range(3)]
            for t in clients:
                t.start()
            time.sleep(rng.uniform(0.3, 1.5))
            srv.kill()
            stop.set()
            for t in clients:
                t.join(30)
            assert not unexpected, unexpected

            with opened_store(srv.store) as db:
                bad, stored = order_violations(db, OPS_PER_ASSEMBLY)
            assert not bad, (cycle, bad)
            assert set(accepted) <= stored, set(accepted) - stored  # no accepted order lost
            assert stored <= set(sent)

            srv = start_server(tmp_path, store=srv.store, plan_time_limit_s=1)
            with srv.client() as c:
                for oid, job in accepted.items():
                    r = c.get(f"/orders/{oid}")
                    assert r.status_code == 200 and r.json()["job"] == job, (oid, r.text)
                for oid in sorted(set(sent) - set(accepted)):  # in flight at the kill
                    key, body = sent[oid]
                    r = c.post("/orders", json=body, headers={"Idempotency-Key": key})
                    assert r.status_code == 202, r.text
                    assert r.json()["replayed"] == (oid in stored), oid
                    accepted[oid] = r.json()["job"]["id"]
                ids = [o["id"] for o in c.get("/orders").json()]
                assert sorted(ids) == sorted(sent)  # every order exactly once
                bad, _ = order_violations(_Endpoint(srv.url), OPS_PER_ASSEMBLY)
                assert not bad, (cycle, bad)

        with srv.client() as c:  # the interrupted planning jobs are planned again
            jobs = {j["id"] for j in c.get("/jobs").json()}
            assert set(accepted.values()) <= jobs
            last = accepted[max(accepted, key=lambda oid: int(oid[1:]))]
            assert wait_job(c, last, 120)["status"] in ("done", "superseded")
    finally:
        srv.stop()


def test_kill_minus_9_during_a_live_replan(tmp_path):
    """An order posted while a paced run runs, the server killed while its live re-plan is
    planning: the last committed plan is in force after the kill, the restarted service
    resumes the run and plans the order into it; no order lost or planned twice."""
    planned = (
        "SELECT ?op WHERE { GRAPH <https://w3id.org/lmas-kg/graph/plan> "
        "{ ?op flermo:assignedTo ?station } }"
    )
    srv = start_server(tmp_path, plan_time_limit_s=3)
    try:
        with srv.client() as c:
            assert c.put("/knowledge", json=case_files()).status_code == 200
            r = c.post("/orders", json=order("ORDER_1", 2, time_limit_s=2))
            assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
            before = {o["id"] for o in c.get("/schedule").json()["operations"]}
            assert c.post("/simulation/start", json={"speed": 10}).json()["state"] == "running"
            wait_for(lambda: c.get("/simulation").json()["time_s"] > 40)
            r = c.post("/orders", json=order("ORDER_2", 1, time_limit_s=3))
            assert r.status_code == 202, r.text
            job_id = r.json()["job"]["id"]
            wait_for(lambda: c.get(f"/jobs/{job_id}").json()["status"] == "running", 10, 0.02)
        srv.kill()

        with opened_store(srv.store) as db:  # the plan committed last: without ORDER_2
            assert not execution_violations(db)
            ops = {row["op"].rsplit("/", 1)[-1] for row in db.select(planned)}
        assert ops == before

        srv = start_server(tmp_path, store=srv.store, plan_time_limit_s=3)
        with srv.client() as c:
            job = wait_job(c, job_id, 60)
            assert job["status"] == "done", job
            assert "live" in job["result"]  # planned into the resumed run, not from 0
            assert c.get("/simulation").json()["time_s"] > 40
            assert [o["id"] for o in c.get("/orders").json()] == ["ORDER_1", "ORDER_2"]
            ops = [o["id"] for o in c.get("/schedule").json()["operations"]]
            assert len(ops) == len(set(ops)) == len(before) + OPS_PER_ASSEMBLY
            c.post("/simulation/start", json={"paced": False})
            wait_for(lambda: c.get("/simulation").json()["state"] == "finished", 60)
            assert c.get("/orders/ORDER_2").json()["status"] == "DONE"  # its holons'
            assert not execution_violations(_Endpoint(srv.url))
    finally:
        srv.stop()
