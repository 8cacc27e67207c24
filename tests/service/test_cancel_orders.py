"""Cancelling and changing orders while the factory runs (issue 14, item 3): a cancel
removes the assemblies not begun and finishes the begun ones, re-planned live from the
state; an update of priority or due date is stored and re-planned; each change recorded.

The tiny execution case (tests/fixtures/execution_tiny) with ORDER_2 arriving at t = 30
(AH-2 then begins at about 275, on SH_1 after AH-1).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lmas_kg.holons import hms
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.loading import load_case, read_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.errors import Conflict, NotFound
from lmas_kg.service.facade import Service
from lmas_kg.service.order_changes import changes
from lmas_kg.service.run_case import (
    OrderArrival,
    OrderCancel,
    RunError,
    parse_order_cancel,
    run_schedule,
)
from lmas_kg.simulation.record import ExecutionRecord
from support.live import CASE, LIVE, SCHEDULE, audit, order, start_planned, wait

ARRIVES_S = 30.0


def run(
    quantity: int = 1, *cancels: OrderCancel, mode: str = "replan"
) -> tuple[KnowledgeStore, ExecutionRecord]:
    """The tiny plan run with ORDER_2 (`quantity` assemblies) arriving at 30 s."""
    store = KnowledgeStore()
    case = load_case(store, CASE)
    arrival = OrderArrival("new.json", order("ORDER_2", quantity), ARRIVES_S)
    record = run_schedule(
        store,
        case,
        Schedule.read(SCHEDULE),
        orders=[arrival],
        cancels=cancels,
        live=LIVE | {"mode": mode},
    )
    return store, record


@pytest.fixture(scope="module")
def one_more() -> ExecutionRecord:
    return run(1)[1]


@pytest.fixture(scope="module")
def two_more() -> ExecutionRecord:
    return run(2)[1]


def test_a_cancel_before_anything_of_the_order_began_removes_it(one_more):
    store, record = run(1, OrderCancel("ORDER_2", 40.0))
    audit(store, record, one_more, 40.0)
    assert read_case(store).orders.orders[1].cancelled_assemblies == ("AH-2",)
    assert not [o for o in record.executed.operations if o.assembly == "AH-2"]
    assert not [t for t in record.executed.transports if t.assembly == "AH-2"]
    holon = hms.snapshot(store)[ns.instance_iri("holon", "OH-ORDER_2-AH-2")]
    assert holon.state == "CANCELLED"
    _, cancel = record.extra["live_replans"]
    assert cancel["cancel"] == "ORDER_2" and cancel["removed"] == ["AH-2"] and not cancel["kept"]
    # planned from 40 s + the 5 s the run stands for the planner
    assert cancel["mode"] == "replan" and cancel["commit_s"] == pytest.approx(45.0, abs=0.01)
    assert record.executed_completion_s < one_more.executed_completion_s  # less to do
    (change,) = changes(store, "ORDER_2")
    assert change["kind"] == "cancel" and change["who"] == "cli"
    assert change["at_s"] == 40.0 and change["change"] == {"removed": ["AH-2"], "kept": []}


def test_a_cancel_replans_whatever_the_live_mode():
    base = run(1, mode="append")[1]
    store, record = run(1, OrderCancel("ORDER_2", 40.0), mode="append")
    audit(store, record, base, 40.0)
    arrival, cancel = record.extra["live_replans"]
    assert (arrival["mode"], cancel["mode"]) == ("append", "replan")


def test_a_begun_assembly_is_finished_and_the_rest_removed(two_more):
    begun_s = min(o.start_s for o in two_more.executed.operations if o.assembly == "AH-2")
    at = begun_s + 10.0
    assert not [o for o in two_more.executed.operations if o.assembly == "AH-3" and o.start_s < at]
    store, record = run(2, OrderCancel("ORDER_2", at))
    audit(store, record, two_more, at)
    assert {o.assembly for o in record.executed.operations} == {"AH-0", "AH-1", "AH-2"}
    cancel = record.extra["live_replans"][-1]
    assert (cancel["removed"], cancel["kept"]) == (["AH-3"], ["AH-2"])


def test_a_cancel_after_every_assembly_began_is_recorded_and_removes_nothing(one_more):
    begun_s = min(o.start_s for o in one_more.executed.operations if o.assembly == "AH-2")
    store, record = run(1, OrderCancel("ORDER_2", begun_s + 10.0))
    audit(store, record, one_more, begun_s + 10.0)
    cancel = record.extra["live_replans"][-1]
    assert (cancel["removed"], cancel["kept"]) == ([], ["AH-2"]) and "mode" not in cancel
    assert {o.id for o in record.executed.operations} == {
        o.id for o in one_more.executed.operations
    }
    assert [c["kind"] for c in changes(store, "ORDER_2")] == ["cancel"]


def test_bad_cancels_name_the_argument_and_the_order():
    assert parse_order_cancel("ORDER_2@t=12.5") == OrderCancel("ORDER_2", 12.5)
    for text, says in (("ORDER_2", "ORDER@t=SECONDS"), ("ORDER_2@t=-1", "SECONDS >= 0")):
        with pytest.raises(RunError, match=f"^--cancel {text}: .*{says}"):
            parse_order_cancel(text)
    with pytest.raises(RunError, match=r"^--cancel NOPE@t=40: There is no order 'NOPE'"):
        run(1, OrderCancel("NOPE", 40.0))
    with pytest.raises(RunError, match=r"already cancelled \(state CANCELLED\)"):
        run(1, OrderCancel("ORDER_2", 40.0), OrderCancel("ORDER_2", 50.0))


def test_lmas_run_with_a_cancel(tmp_path: Path, capsys):
    from lmas_kg.cli.main import main

    new = tmp_path / "new.json"
    new.write_text(json.dumps(order("ORDER_2")))
    out = tmp_path / "out"
    argv = ["run", str(CASE), "--schedule", str(SCHEDULE), "-o", str(out), "--threads", "1",
            "--replan-limit", "2", "--charge-s", "5", "--order", f"{new}@t=30",
            "--cancel", "ORDER_2@t=40"]  # fmt: skip
    assert main(argv) == 0
    assert "cancel at 40.0 s    ORDER_2: removed AH-2; replan" in capsys.readouterr().out
    record = json.loads((out / "execution.json").read_text())
    assert [r.get("cancel") for r in record["live_replans"]] == [None, "ORDER_2"]
    assert {o["assembly"] for o in record["executed"]["operations"]} == {"AH-0", "AH-1"}
    assert main([*argv[:-1], "ORDER_2@soon"]) == 1
    assert capsys.readouterr().err.startswith("lmas run: --cancel ORDER_2@soon: the time is")


# -- the service: DELETE and PATCH /orders/{id} ----------------------------------------


def running_with_order_2(svc: Service) -> None:
    """The tiny plan stepped to t = 40 with ORDER_2 planned into it at 30."""
    start_planned(svc)
    svc.simulation.set_time(ARRIVES_S)
    job, _ = svc.submit_orders(order("ORDER_2"))
    assert svc.wait_for_job(job.id, 60).status == "done"
    svc.simulation.set_time(40.0)


def finished_record(svc: Service) -> Schedule:
    svc.simulation.set_time(100_000.0)
    wait(lambda: svc.simulation.state == "finished")
    executed = Schedule.from_json(svc.execution_record()["executed"])
    assert check_schedule(read_case(svc.store), executed, allow_spares=True) == []
    return executed


def test_a_cancel_during_a_run_is_planned_live_and_recorded(service: Service):
    running_with_order_2(service)
    answer = service.cancel_order("ORDER_2", who="alice")
    assert answer["removed"] == ["AH-2"] and answer["kept"] == []
    assert answer["live"]["commit_s"] == pytest.approx(40.0, abs=0.01)
    assert answer["change"]["who"] == "alice" and answer["change"]["at_s"] == 40.0
    assert not [o for o in service.schedule().operations if o.assembly == "AH-2"]
    executed = finished_record(service)
    assert {o.assembly for o in executed.operations} == {"AH-0", "AH-1"}
    view = service.order("ORDER_2")
    assert view["status"] == "CANCELLED" and view["assemblies"] == []
    assert view["order"]["cancelled_assemblies"] == ["AH-2"]
    assert [c["kind"] for c in view["changes"]] == ["cancel"]
    assert service.order("ORDER_1")["status"] == "DONE"


def test_cancels_that_cannot_be_done_change_nothing(service: Service):
    running_with_order_2(service)
    with pytest.raises(NotFound, match="NOPE"):
        service.cancel_order("NOPE")
    service.cancel_order("ORDER_2")
    before = service.store.graph_size("https://w3id.org/lmas-kg/graph/knowledge")
    with pytest.raises(Conflict) as again:
        service.cancel_order("ORDER_2")
    assert again.value.fields == {"state": "CANCELLED"}
    finished_record(service)
    with pytest.raises(Conflict) as done:
        service.cancel_order("ORDER_1")
    assert done.value.rule == "order-done" and done.value.fields == {"state": "DONE"}
    assert service.store.graph_size("https://w3id.org/lmas-kg/graph/knowledge") == before


def test_a_priority_change_is_stored_and_planned_live(service: Service):
    running_with_order_2(service)
    answer = service.update_order("ORDER_2", {"priority": 5, "latest_finish_s": 900.0}, "bob")
    assert answer["change"]["change"] == {"priority": [None, 5], "latest_finish_s": [None, 900.0]}
    job = service.wait_for_job(answer["job"]["id"], 60)
    assert job.status == "done" and job.result["live"]["now_s"] >= 40.0
    stored = read_case(service.store).orders.orders[1]
    assert (stored.priority, stored.latest_finish_s) == (5, 900.0)
    assert [c["who"] for c in service.order("ORDER_2")["changes"]] == ["bob"]
    assert {o.assembly for o in finished_record(service).operations} == {"AH-0", "AH-1", "AH-2"}


@pytest.mark.parametrize(
    ("fields", "where", "rule"),
    [
        ({"quantity": 3}, "/quantity", "updatable-field"),
        ({"priority": "high"}, "/priority", "field-type"),
        ({"priority": True}, "/priority", "field-type"),
        ({"latest_finish_s": -5.0}, "/latest_finish_s", "due-after-release"),
        ({}, "/", "order-update"),
    ],
)
def test_a_bad_update_names_the_field_and_changes_nothing(service: Service, fields, where, rule):
    start_planned(service)
    before = read_case(service.store)
    with pytest.raises(InvalidInput) as err:
        service.update_order("ORDER_1", fields)
    (violation,) = err.value.violations
    assert (violation.location, violation.rule) == (where, rule)
    assert read_case(service.store) == before and changes(service.store) == []


def test_a_cancel_before_the_run_leaves_the_order_out_of_the_next_plan(service: Service):
    start_planned(service)
    service.submit_orders(order("ORDER_2"))
    answer = service.cancel_order("ORDER_2")
    assert answer["removed"] == ["AH-2"] and answer["live"] is None
    assert answer["change"]["at_s"] is None
    job = service.wait_for_job(answer["job"]["id"], 60)
    assert job.status == "done"
    assert {o.assembly for o in service.schedule().operations} == {"AH-0", "AH-1"}
    assert service.order("ORDER_2")["status"] == "CANCELLED"
