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
import shutil
from pathlib import Path

import pytest

from lmas_kg.disruption import parse_failure
from lmas_kg.knowledge.loading import load_case, read_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.facade import Service
from lmas_kg.service.jobs import timestamp
from lmas_kg.service.live_replan import check_live_mode, churn
from lmas_kg.service.run_case import (
    OrderArrival,
    RunError,
    parse_order_arrival,
    run_schedule,
)
from lmas_kg.simulation.record import ExecutionRecord
from support.live import CASE, LIVE, SCHEDULE, audit, order, start_planned, wait


def run(*arrivals: OrderArrival, **live: object) -> tuple[KnowledgeStore, ExecutionRecord]:
    store = KnowledgeStore()
    case = load_case(store, CASE)
    record = run_schedule(store, case, Schedule.read(SCHEDULE), orders=arrivals, live=LIVE | live)
    return store, record


@pytest.fixture(scope="module")
def without_orders() -> ExecutionRecord:
    return run()[1]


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
    # the run stands while the planner works, charged 5 s: planned from t + 5 s, so the plan
    # is put in force as planned (nothing left to shift)
    assert replan["commit_s"] == pytest.approx(t + 5.0, abs=0.01)
    assert replan["charge_s"] == 0.0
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
    renamed = copy.deepcopy(plan)  # the same station under a new id is no change
    for s in renamed.stations:
        s.id = s.id.replace("SH_", "SN_")
    for o in renamed.operations:
        o.station = o.station.replace("SH_", "SN_")
    assert churn(plan, renamed, frozen=set()) == 0


def kept_as_planned(base: ExecutionRecord, record: ExecutionRecord) -> None:
    """Every activity of the run without the order went exactly as then (by content: a
    station's id may differ)."""
    where = {s.id: (s.station_type, tuple(s.cell), tuple(s.equipment), s.setup_start_s,
                    s.dissolve_s) for s in record.executed.stations}  # fmt: skip
    old = {s.id: (s.station_type, tuple(s.cell), tuple(s.equipment), s.setup_start_s,
                  s.dissolve_s) for s in base.executed.stations}  # fmt: skip
    ops = {o.id: (where[o.station], o.start_s, o.end_s) for o in record.executed.operations}
    assert {o.id: (old[o.station], o.start_s, o.end_s) for o in base.executed.operations} == {
        i: ops[i] for i in (o.id for o in base.executed.operations)
    }
    trips = {(t.assembly, t.transporter, t.start_s, t.end_s) for t in record.executed.transports}
    assert {(t.assembly, t.transporter, t.start_s, t.end_s) for t in base.executed.transports} <= (
        trips
    )


@pytest.mark.parametrize("t", [30.0, 275.0, 365.0])
def test_insert_keeps_the_running_plan_and_fills_its_gaps(without_orders, t):
    store, record = run(OrderArrival("new.json", order("ORDER_2", 2), t), mode="insert")
    audit(store, record, without_orders, t)
    kept_as_planned(without_orders, record)
    (replan,) = record.extra["live_replans"]
    assert replan["mode"] == replan["chosen"] == "insert" and replan["churn"] == 0
    new = [o for o in record.executed.operations if o.order == "ORDER_2"]
    assert len(new) == 6 and min(o.start_s for o in new) >= t + 5.0 - 0.01  # the charge
    # the new work starts before the running plan ends (append's start): in its gaps
    # and on the units it has set free
    assert min(o.start_s for o in new) < without_orders.executed_completion_s
    _, appended = run(OrderArrival("new.json", order("ORDER_2", 2), t), mode="append")
    assert record.executed_completion_s < appended.executed_completion_s


def test_auto_takes_the_better_prediction_of_insert_and_replan(without_orders):
    store, record = run(OrderArrival("new.json", order("ORDER_2", 2), 30.0), mode="auto")
    audit(store, record, without_orders, 30.0)
    (replan,) = record.extra["live_replans"]
    predicted = replan["predicted"]
    assert set(predicted) == {"insert", "replan"}
    better = min(predicted, key=lambda m: (predicted[m], m != "insert"))
    assert replan["chosen"] == better
    # a stability weight makes changes cost: insert changes nothing
    calm = run(OrderArrival("new.json", order("ORDER_2", 2), 30.0), mode="auto",
               stability_weight_s=1000.0)[1].extra["live_replans"][0]  # fmt: skip
    assert calm["chosen"] == "insert" and calm["churn"] == 0


def test_a_stability_weight_trades_makespan_for_fewer_changes(without_orders):
    churns, ends = [], []
    for weight in (0.0, 100.0):
        store, record = run(OrderArrival("new.json", order("ORDER_2", 2), 30.0),
                            stability_weight_s=weight)  # fmt: skip
        audit(store, record, without_orders, 30.0)
        (replan,) = record.extra["live_replans"]
        churns.append(replan["churn"])
        ends.append(record.executed_completion_s)
    assert churns[0] > churns[1] and ends[0] <= ends[1]


def test_an_order_during_a_disruptions_replan(tmp_path: Path):
    """rt1_1 fails at the end of AH-0-OP-X_1 (150 s); REORGANIZATION re-plans without it,
    charged 5 s. The order arrives at 152 s, while that re-plan's time runs: it is planned
    from the state the reorganisation left, still without the failed unit."""
    folder = tmp_path / "tiny_plus"
    shutil.copytree(CASE, folder)
    units = json.loads((folder / "assembly_equipment.json").read_text())
    units += [{"id": "rt1_3", "equipment_type": "rt1", "location": [0, 0]},
              {"id": "rt2_2", "equipment_type": "rt2", "location": [0, 0]}]  # fmt: skip
    (folder / "assembly_equipment.json").write_text(json.dumps(units))

    def go(*orders: OrderArrival) -> tuple[KnowledgeStore, ExecutionRecord]:
        store = KnowledgeStore()
        case = load_case(store, folder)
        failure = parse_failure("rt1_1@AH-0-OP-X_1:REORGANIZATION")
        disruption = {"replan_limit_s": 2.0, "threads": 1, "charge_s": 5.0}
        return store, run_schedule(store, case, Schedule.read(SCHEDULE), failures=[failure],
                                   disruption=disruption, orders=orders, live=LIVE)  # fmt: skip

    _, base = go()
    (failure,) = base.disruptions
    assert failure["at_s"] == 150.0 and failure["strategy"] == "REORGANIZATION"
    store, record = go(OrderArrival("new.json", order("ORDER_2"), 152.0))
    audit(store, record, base, 152.0)
    (replan,) = record.extra["live_replans"]
    assert replan["orders"] == ["ORDER_2"] and replan["now_s"] == 152.0
    assert record.disruptions[0]["strategy"] == "REORGANIZATION"
    after = [s for s in record.executed.stations if s.setup_start_s > 150.0]
    assert after and all("rt1_1" not in s.equipment for s in after)


@pytest.mark.parametrize("weight", [-1, "high", True])
def test_a_bad_stability_weight_is_refused(weight):
    with pytest.raises(InvalidInput) as err:
        check_live_mode(order("ORDER_2", stability_weight_s=weight))
    (v,) = err.value.violations
    assert (v.location, v.rule) == ("/optimization/stability_weight_s", "stability-weight")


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
    # the planner waits until the queue has been quiet for 0.25 s (orders here come a few
    # tens of ms apart): one run, two when a slow machine spaces two orders more widely;
    # no job waits while another run starts
    runs = sorted({j.started_at for j in finished if j.started_at is not None})
    assert len(runs) <= 2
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
