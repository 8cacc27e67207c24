"""Runs changed while they run (orders arriving or cancelled, equipment changes) on the tiny
execution case: its files, its schedule, the live re-plan options of the tests, and the
audit of what the live re-plans promise, checked on the run record."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any, TypeVar

from lmas_kg.holons import hms
from lmas_kg.knowledge.loading import read_case
from lmas_kg.knowledge.query_files import local_id
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.service.facade import Service
from lmas_kg.simulation.record import ExecutionRecord
from support.paths import FIXTURES

CASE = FIXTURES / "execution_tiny"
SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
#: live re-plans in the tests: short, one thread, a fixed charge (deterministic)
LIVE: dict[str, Any] = {"time_limit_s": 2.0, "threads": 1, "charge_s": 5.0}
T = TypeVar("T")


def order(order_id: str, quantity: int = 1, **optimization: object) -> dict[str, Any]:
    """A customer_order.json content: one order of `quantity` ASM_A."""
    content: dict[str, Any] = {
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


def tiny_files() -> dict[str, Any]:
    """The tiny case's seven files, planned within 2 s."""
    files = {p.name: json.loads(p.read_text()) for p in CASE.glob("*.json")}
    files["customer_order.json"]["optimization"]["time_limit_s"] = 2
    return files


def wait(predicate: Callable[[], T], timeout_s: float = 60.0) -> T:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = predicate()
        if found:
            return found
        time.sleep(0.05)
    raise AssertionError("timed out")


def start_planned(svc: Service) -> None:
    """The tiny case put into the service and planned (its plan in force)."""
    svc.put_knowledge(tiny_files())
    job = svc.plan_now()
    assert svc.wait_for_job(job.id, 60).status == "done"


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
    """Valid, nothing begun before `t` changed, every ordered assembly done (its order
    holon DONE), every cancelled one not executed (its order holon, if any, CANCELLED)."""
    case = read_case(store)
    assert check_schedule(case, record.executed, allow_spares=True) == []
    before = begun_before(base, t)
    assert before and begun_before(record, t) == before
    wanted = {a.operation_id(op.operation_type) for a in case.assemblies() for op in
              case.assembly_type(a.assembly_type).operations}  # fmt: skip
    assert {o.id for o in record.executed.operations} == wanted
    states = {
        local_id(v.controls): v.state
        for v in hms.snapshot(store).values()
        if v.kind == "OrderHolon" and v.controls
    }
    cancelled = {a for o in case.orders.orders for a in o.cancelled_assemblies}
    assert {a: s for a, s in states.items() if a not in cancelled} == {
        a.id: "DONE" for a in case.assemblies()
    }
    assert {states[a] for a in cancelled if a in states} <= {"CANCELLED"}
    assert record.executed_completion_s is not None
