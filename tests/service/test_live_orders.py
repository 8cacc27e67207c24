"""Orders arriving while the plan runs (issue 14, items 1 and 7): planned from the state and
put in force inside the running execution, without a reset.

The tiny execution case (tests/fixtures/execution_tiny, its schedule: SH_1 sets up 20-50,
AH-0 is carried to SH_2 270-280, SH_2 stands idle from 360). In every run: the executed
record passes the checker, nothing executed or running before the arrival changed, every
ordered assembly is done.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import pytest

from lmas_kg.holons import hms
from lmas_kg.knowledge.loading import load_case, read_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.facade import Service
from lmas_kg.service.jobs import timestamp
from lmas_kg.service.live_replan import churn
from lmas_kg.service.run_case import (
    OrderArrival,
    RunError,
    parse_order_arrival,
    run_schedule,
)
from lmas_kg.simulation.record import ExecutionRecord
from support.paths import FIXTURES

CASE = FIXTURES / "execution_tiny"
SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
LIVE = {"time_limit_s": 2.0, "threads": 1, "charge_s": 5.0}


def order(order_id: str, quantity: int = 1, **optimization: object) -> dict:
    content: dict = {
        "orders": [
            {
                "id": order_id,
                "items": [{"assembly_type": "ASM_A", "quantity": quantity}],
                "earliest_start_s": 0.0,
            }
        ]
    }
    if optimization:
        content["optimization"] = dict(optimization)
    return content


def run(*arrivals: OrderArrival, **live: object) -> tuple[KnowledgeStore, ExecutionRecord]:
    store = KnowledgeStore()
    case = load_case(store, CASE)
    record = run_schedule(store, case, Schedule.read(SCHEDULE), orders=arrivals, live=LIVE | live)
    return store, record


@pytest.fixture(scope="module")
def without_orders() -> ExecutionRecord:
    return run()[1]


def begun_before(record: ExecutionRecord, t: float) -> dict[str, tuple[object, ...]]:
    """What had begun before `t` (operations, station setups, transports) and how it went."""
    ex = record.executed
    begun: dict[str, tuple[object, ...]] = {
        o.id: (o.station, o.start_s, o.end_s) for o in ex.operations if o.start_s < t
    }
    for s in ex.stations:
        if s.setup_start_s < t:
            begun[s.id] = (tuple(s.equipment), s.setup_start_s, s.ready_s)
    for tr in ex.transports:
        if tr.start_s < t:
            begun[f"{tr.assembly}@{tr.start_s}"] = (tr.transporter, tr.end_s)
    return begun


def audit(store: KnowledgeStore, record: ExecutionRecord, base: ExecutionRecord, t: float) -> None:
    """Valid, nothing begun before `t` changed, every ordered assembly done."""
    case = read_case(store)
    assert check_schedule(case, record.executed, allow_spares=True) == []
    before = begun_before(base, t)
    assert before and begun_before(record, t) == before
    wanted = {a.operation_id(op.operation_type) for a in case.assemblies() for op in
              case.assembly_type(a.assembly_type).operations}  # fmt: skip
    assert {o.id for o in record.executed.operations} == wanted
    snap = hms.snapshot(store)
    assert {v.state for v in snap.values() if v.kind == "OrderHolon"} == {"DONE"}
    assert record.executed_completion_s is not None


@pytest.mark.parametrize(
    ("t", "when"),
    [
        (30.0, "during a setup"),
        (275.0, "during a transport"),
        (365.0, "between operations"),
    ],
)
def test_an_order_during_the_run_is_planned_from_the_state(without_orders, t, when):
    store, record = run(OrderArrival("new.json", order("ORDER_2"), t))
    audit(store, record, without_orders, t)
    (replan,) = record.extra["live_replans"]
    assert replan["orders"] == ["ORDER_2"] and replan["mode"] == "replan"
    assert replan["commit_s"] == pytest.approx(t, abs=0.01)
    assert replan["charge_s"] == pytest.approx(5.0, abs=0.01)
    assert isinstance(replan["churn"], int)
    # nothing new starts before the planner's time is over
    new = [o for o in record.executed.operations if o.assembly == "AH-2"]
    assert len(new) == 3 and min(o.start_s for o in new) >= t + 5.0 - 0.01


def test_append_keeps_the_running_plan_and_plans_after_it(without_orders):
    store, record = run(OrderArrival("new.json", order("ORDER_2"), 30.0), mode="append")
    audit(store, record, without_orders, 30.0)
    (replan,) = record.extra["live_replans"]
    assert replan["churn"] == 0 and replan["charge_s"] == 0.0
    end = without_orders.executed_completion_s
    base = {o.id: (o.start_s, o.station) for o in without_orders.executed.operations}
    assert {o.id: (o.start_s, o.station) for o in record.executed.operations
            if o.id in base} == base  # fmt: skip
    assert min(o.start_s for o in record.executed.operations if o.assembly == "AH-2") >= end


def test_a_burst_of_20_orders_is_planned_once(without_orders):
    burst = [OrderArrival(f"o{i}.json", order(f"BURST_{i}"), 100.0) for i in range(20)]
    store, record = run(*burst, time_limit_s=5.0)
    audit(store, record, without_orders, 100.0)
    (replan,) = record.extra["live_replans"]
    assert sorted(replan["orders"]) == sorted(f"BURST_{i}" for i in range(20))


def test_orders_at_two_times(without_orders):
    store, record = run(
        OrderArrival("a.json", order("ORDER_2"), 30.0),
        OrderArrival("b.json", order("ORDER_3"), 400.0),
    )
    audit(store, record, without_orders, 30.0)
    assert [r["at_s"] for r in record.extra["live_replans"]] == [30.0, 400.0]


def test_churn_counts_unstarted_operations_that_moved():
    plan = Schedule.read(SCHEDULE)
    moved = copy.deepcopy(plan)
    for o in moved.operations:
        if o.id == "AH-1-OP-X_3":
            o.start_s += 61.0
        if o.id == "AH-1-OP-X_2":
            o.start_s += 59.0
    assert churn(plan, moved, frozen=set()) == 1
    assert churn(plan, moved, frozen={"AH-1-OP-X_3"}) == 0
    other = copy.deepcopy(plan)
    next(s for s in other.stations if s.id == "SH_3").equipment = ["rt1_2"]
    assert churn(plan, other, frozen=set()) == 1


def test_bad_order_arrivals_name_the_file_and_the_field(tmp_path: Path):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(order("ORDER_2")))
    assert parse_order_arrival(f"{good}@t=12.5").at_s == 12.5
    for text, says in (
        (f"{good}", "FILE@t=SECONDS"),
        (f"{good}@12", "t=SECONDS"),
        (f"{good}@t=-1", "SECONDS >= 0"),
        (f"{tmp_path / 'missing.json'}@t=1", "missing.json"),
    ):
        with pytest.raises(RunError, match=says):
            parse_order_arrival(text)
    unknown = order("ORDER_2")
    unknown["orders"][0]["items"][0]["assembly_type"] = "NOPE"
    with pytest.raises(RunError, match=r"^unknown\.json: /orders/0/items/0/assembly_type"):
        run(OrderArrival("unknown.json", unknown, 30.0))
    with pytest.raises(RunError, match=r"^dup\.json: /orders/0/id: .*ORDER_1"):
        run(OrderArrival("dup.json", order("ORDER_1"), 30.0))


# -- the service: POST /orders while the execution runs --------------------------------


def tiny_files() -> dict:
    files = {p.name: json.loads(p.read_text()) for p in CASE.glob("*.json")}
    files["customer_order.json"]["optimization"]["time_limit_s"] = 2
    return files


def wait(predicate, timeout_s: float = 60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = predicate()
        if found:
            return found
        time.sleep(0.05)
    raise AssertionError("timed out")


@pytest.fixture
def service(tmp_path: Path):
    svc = Service(KnowledgeStore(), ServiceConfig(plan_time_limit_s=2.0, plan_threads=1))
    svc.start()
    try:
        yield svc
    finally:
        svc.close()


def start_planned(svc: Service) -> None:
    svc.put_knowledge(tiny_files())
    job = svc.plan_now()
    assert svc.wait_for_job(job.id, 60).status == "done"


def test_orders_during_a_paced_run_are_put_in_force_without_a_reset(service: Service):
    start_planned(service)
    sim = service.simulation
    sim.start(20.0)
    wait(lambda: sim.now() > 60.0)
    with sim.exclusive() as ex:
        assert ex is not None
        transitions_before = ex.transitions
    job, _ = service.submit_orders(order("ORDER_2"))
    done = service.wait_for_job(job.id, 60)
    assert done.status == "done", done.error
    live = done.result["live"]
    assert live["mode"] == "replan" and live["charge_s"] == 0.0  # paced: planned ahead
    assert live["commit_s"] > live["now_s"] and isinstance(done.result["churn"], int)
    with sim.exclusive() as ex:
        assert ex is not None and ex.transitions >= transitions_before  # not reset
    in_force = service.schedule()
    assert {o.id for o in in_force.operations if o.assembly == "AH-2"}
    sim.pause()
    sim.set_time(10_000.0)  # on to the end
    with sim.exclusive() as ex:
        assert ex is not None and ex.finished
        case = read_case(service.store)
        record = service.execution_record()
    executed = Schedule.from_json(record["executed"])
    assert check_schedule(case, executed, allow_spares=True) == []
    assert {o.assembly for o in executed.operations} == {"AH-0", "AH-1", "AH-2"}


def test_a_burst_during_a_run_is_planned_together(service: Service):
    start_planned(service)
    sim = service.simulation
    sim.start(5.0)
    wait(lambda: sim.now() > 30.0)
    jobs, accepted = [], []
    for i in range(20):
        jobs.append(service.submit_orders(order(f"BURST_{i}"))[0])
        accepted.append(timestamp())  # queued by now
    finished = [service.wait_for_job(j.id, 120) for j in jobs]
    assert {j.status for j in finished} == {"done"}
    # accepting an order takes a while (the merged case is validated): the planner takes
    # every job queued when it starts, so no job waits while another run starts
    runs = sorted({j.started_at for j in finished if j.started_at is not None})
    assert len(runs) < 20
    for j, queued in zip(finished, accepted, strict=True):
        assert j.started_at is not None
        assert not [r for r in runs if queued < r < j.started_at]
    sim.pause()
    sim.set_time(100_000.0)
    executed = Schedule.from_json(service.execution_record()["executed"])
    assert check_schedule(read_case(service.store), executed, allow_spares=True) == []
    assert len({o.assembly for o in executed.operations}) == 22


def test_a_bad_live_mode_is_refused_and_nothing_stored(service: Service):
    start_planned(service)
    with pytest.raises(InvalidInput) as err:
        service.submit_orders(order("ORDER_2", live="sometimes"))
    assert err.value.violations[0].location == "/optimization/live"
    assert [o.id for o in read_case(service.store).orders.orders] == ["ORDER_1"]


def test_lmas_run_with_orders_arriving(tmp_path: Path, capsys):
    from lmas_kg.cli.main import main

    new = tmp_path / "new.json"
    new.write_text(json.dumps(order("ORDER_2")))
    out = tmp_path / "out"
    argv = ["run", str(CASE), "--schedule", str(SCHEDULE), "-o", str(out), "--threads", "1",
            "--replan-limit", "2", "--charge-s", "5", "--order", f"{new}@t=275"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "orders at 275.0 s    ORDER_2: replan" in printed
    record = json.loads((out / "execution.json").read_text())
    assert [r["orders"] for r in record["live_replans"]] == [["ORDER_2"]]
    assert {o["id"] for o in record["executed"]["operations"]} >= {"AH-2-OP-X_3"}
    assert main([*argv[:-1], f"{new}@t=soon"]) == 1
    assert "t=SECONDS" in capsys.readouterr().err
    dup = tmp_path / "dup.json"
    dup.write_text(json.dumps(order("ORDER_1")))
    assert main([*argv[:-1], f"{dup}@t=10"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"lmas run: {dup}: /orders/0/id:") and "\n" not in err
