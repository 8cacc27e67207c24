"""The weighted-tardiness objective: a two-machine flow shop where the makespan optimum
makes the urgent order late (Johnson's rule puts it last), real solves."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from lmas_kg.cli.main import main
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.loading import load_case, read_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.cpsat import is_small
from lmas_kg.planning.objective import completion_by_order
from lmas_kg.planning.plan_graph import read_schedule, store_schedule
from lmas_kg.planning.problem import PlanningProblem
from lmas_kg.planning.schedule import Schedule
from lmas_kg.planning.scheduler import plan
from support.paths import TINY_SCHEDULE

URGENT_DUE_S = 115.0


def flow_shop_files(*, low_quantity: int = 1, objective: str = "makespan") -> dict[str, Any]:
    """Stage 1 on S1, stage 2 on S2, one unit each. URGENT: 100 s then 10 s; LOW: 10 s
    then 100 s. The makespan wants LOW first (≈ 121 s), which makes URGENT (due 115 s)
    late; URGENT first meets its due date at ≈ 211 s makespan."""
    return {
        "shop_floor.json": {
            "id": "SF", "rows": 2, "cols": 3, "cell_size_m": 1.0,
            "resource_area": [0, 0], "station_cells": [[1, 1], [1, 2]],
        },
        "part_type.json": [{"id": "PART_1"}],
        "assembly_type.json": [
            {"id": "U_TYPE",
             "operations": [{"operation_type": "A1", "base_time_s": 100.0},
                            {"operation_type": "A2", "base_time_s": 10.0}],
             "precedence": [["A1", "A2"]]},
            {"id": "L_TYPE",
             "operations": [{"operation_type": "B1", "base_time_s": 10.0},
                            {"operation_type": "B2", "base_time_s": 100.0}],
             "precedence": [["B1", "B2"]]},
        ],
        "assembly_equipment_type.json": [
            {"id": "e1", "kind": "fixture", "speed_m_s": 1.0},
            {"id": "e2", "kind": "robot", "speed_m_s": 1.0},
            {"id": "TRANSPORTER", "kind": "transporter", "speed_m_s": 10.0},
        ],
        "station_type.json": [
            {"id": "S1", "setup_time_s": 1.0,
             "equipment": [{"equipment_type": "e1", "count": 1}],
             "capabilities": [{"operation_type": "A1", "processing_time_s": 100.0},
                              {"operation_type": "B1", "processing_time_s": 10.0}]},
            {"id": "S2", "setup_time_s": 1.0,
             "equipment": [{"equipment_type": "e2", "count": 1}],
             "capabilities": [{"operation_type": "A2", "processing_time_s": 10.0},
                              {"operation_type": "B2", "processing_time_s": 100.0}]},
        ],
        "assembly_equipment.json": [
            {"id": "e1_1", "equipment_type": "e1", "location": [1, 1]},
            {"id": "e2_1", "equipment_type": "e2", "location": [1, 2]},
            {"id": "T_1", "equipment_type": "TRANSPORTER", "location": [1, 1]},
        ],
        "customer_order.json": {
            "orders": [
                {"id": "LOW", "items": [{"assembly_type": "L_TYPE", "quantity": low_quantity}],
                 "priority": 1},
                {"id": "URGENT", "items": [{"assembly_type": "U_TYPE", "quantity": 1}],
                 "latest_finish_s": URGENT_DUE_S, "priority": 5},
            ],
            "optimization": {"objective": objective, "time_limit_s": 5.0},
        },
    }  # fmt: skip


def loaded_case(files: dict[str, Any]) -> Case:
    store = KnowledgeStore()
    load_case(store, files)
    return read_case(store)


def weighted_tardiness(case: Case, schedule: Schedule) -> float:
    """Σ priority × tardiness recomputed from the operations and the order file."""
    done = completion_by_order((o.order, o.end_s) for o in schedule.operations)
    total = 0.0
    for order in case.orders.orders:
        if order.latest_finish_s is not None:
            late = max(0.0, done[order.id] - order.latest_finish_s)
            total += (order.priority or 1) * late
    return total


def assert_orders_match_operations(case: Case, schedule: Schedule) -> None:
    done = completion_by_order((o.order, o.end_s) for o in schedule.operations)
    by_id = {o.id: o for o in case.orders.orders}
    assert {o.order for o in schedule.orders} == set(by_id)
    for out in schedule.orders:
        order = by_id[out.order]
        assert out.planned_completion_s == pytest.approx(done[out.order], abs=1e-3)
        assert out.latest_finish_s == order.latest_finish_s
        assert out.priority == (order.priority or 1)
        if order.latest_finish_s is None:
            assert out.lateness_s is None and out.tardiness_s == 0.0
        else:
            assert out.lateness_s == pytest.approx(
                done[out.order] - order.latest_finish_s, abs=1e-3
            )
            assert out.tardiness_s == pytest.approx(max(0.0, out.lateness_s), abs=1e-3)


def completion(schedule: Schedule, order: str) -> float:
    return next(o.planned_completion_s for o in schedule.orders if o.order == order)


@pytest.mark.parametrize(
    ("low_quantity", "small"), [(1, True), (6, False)], ids=["exact-model", "slot-model"]
)
def test_weighted_tardiness_finishes_the_urgent_order_first(low_quantity, small):
    case = loaded_case(flow_shop_files(low_quantity=low_quantity))
    assert is_small(PlanningProblem.from_case(case)) is small
    by_makespan = plan(case, time_limit_s=4.0, objective="makespan")
    by_tardiness = plan(case, time_limit_s=4.0, objective="weighted_tardiness")
    for sched in (by_makespan, by_tardiness):
        assert check_schedule(case, sched) == []
        assert_orders_match_operations(case, sched)
        assert sched.objective_bound is not None and sched.objective_value is not None
        assert sched.objective_bound <= sched.objective_value + 1e-6
    assert by_makespan.objective == "makespan"
    assert by_makespan.objective_value == by_makespan.makespan_s
    assert completion(by_makespan, "URGENT") > URGENT_DUE_S  # Johnson's order: URGENT last
    assert by_tardiness.objective == "weighted_tardiness"
    assert by_tardiness.objective_value == pytest.approx(weighted_tardiness(case, by_tardiness))
    assert weighted_tardiness(case, by_tardiness) < weighted_tardiness(case, by_makespan)
    assert completion(by_tardiness, "URGENT") <= URGENT_DUE_S
    # the makespan is the price, and the makespan's bound still holds for it
    assert by_makespan.makespan_s < by_tardiness.makespan_s
    assert by_tardiness.lower_bound_s <= by_makespan.makespan_s


def test_the_objective_comes_from_the_case_file_and_plan_overrides_it():
    case = loaded_case(flow_shop_files(objective="weighted_tardiness"))
    assert case.orders.optimization.objective == "weighted_tardiness"
    from_file = plan(case, time_limit_s=2.0)
    assert from_file.objective == "weighted_tardiness"
    assert completion(from_file, "URGENT") <= URGENT_DUE_S
    overridden = plan(case, time_limit_s=2.0, objective="makespan")
    assert overridden.objective == "makespan"
    assert completion(overridden, "URGENT") > URGENT_DUE_S
    with pytest.raises(ValueError, match="unknown objective"):
        plan(case, time_limit_s=1.0, objective="fastest")


def test_an_impossible_due_date_gives_a_positive_valid_tardiness_bound():
    files = flow_shop_files()
    files["customer_order.json"]["orders"][1]["latest_finish_s"] = 50.0
    case = loaded_case(files)
    sched = plan(case, time_limit_s=2.0, objective="weighted_tardiness")
    # URGENT needs S1 ready (1 s setup) and 110 s of work: done at 111 s at the earliest
    assert sched.objective_bound == pytest.approx(5 * (111.0 - 50.0))
    assert sched.objective_bound <= sched.objective_value
    assert sched.objective_value == pytest.approx(weighted_tardiness(case, sched))


def _write_case(folder: Path, files: dict[str, Any]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in files.items():
        (folder / name).write_text(json.dumps(content), encoding="utf-8")
    return folder


def test_lmas_plan_takes_the_objective_and_prints_each_order(tmp_path, capsys):
    case_dir = _write_case(tmp_path / "flow", flow_shop_files())
    out_wt, out_ms = tmp_path / "wt.json", tmp_path / "ms.json"
    args = ["plan", str(case_dir), "--time-limit", "2"]
    assert main([*args, "--objective", "weighted_tardiness", "-o", str(out_wt)]) == 0
    printed = capsys.readouterr().out
    assert "objective weighted_tardiness: 0.0 s" in printed
    assert "URGENT: done 111.1 s, due 115.0, lateness -3.9, tardiness 0.0 s, priority 5" in printed
    assert main([*args, "--quiet", "-o", str(out_ms)]) == 0
    quiet = capsys.readouterr().out
    assert len(quiet.strip().splitlines()) == 1 and "URGENT" not in quiet
    written = json.loads(out_wt.read_text(encoding="utf-8"))
    assert written["objective"] == "weighted_tardiness"
    assert [o["order"] for o in written["orders"]] == ["LOW", "URGENT"]
    assert set(written["orders"][1]) == {
        "order", "planned_completion_s", "latest_finish_s", "lateness_s", "tardiness_s",
        "priority",
    }  # fmt: skip
    for schedule in (out_wt, out_ms):
        assert main(["check-schedule", str(case_dir), str(schedule)]) == 0
    assert Schedule.read(out_ms).objective == "makespan"
    with pytest.raises(SystemExit):
        main([*args, "--objective", "fastest"])


def test_order_outcomes_round_trip_through_json_and_the_plan_graph():
    store = KnowledgeStore()
    load_case(store, flow_shop_files())
    sched = plan(read_case(store), time_limit_s=2.0, objective="weighted_tardiness")
    again = Schedule.from_json(json.loads(json.dumps(sched.to_json())))
    assert again.orders == sched.orders
    assert (again.objective_value, again.objective_bound) == (0.0, 0.0)
    assert "orders" not in again.extra
    store_schedule(store, sched)
    stored = read_schedule(store)
    assert stored is not None
    assert stored.orders == sched.orders and stored.objective == "weighted_tardiness"
    assert (stored.objective_value, stored.objective_bound) == (0.0, 0.0)
    assert stored.to_json() == sched.to_json()


def test_a_schedule_written_before_the_order_outcomes_still_loads():
    old = Schedule.read(TINY_SCHEDULE)
    assert "orders" not in json.loads(TINY_SCHEDULE.read_text(encoding="utf-8"))
    assert old.orders == [] and old.objective_value is None and old.objective_bound is None
    assert "orders" not in old.to_json()


@pytest.mark.parametrize(
    ("mutate", "rule", "location", "words"),
    [
        (
            lambda order: order["orders"][1].update(earliest_start_s=200.0),
            "time-window",
            "/orders/1/earliest_start_s",
            ("'URGENT'", "latest_finish_s", "release"),
        ),
        (
            lambda order: order["optimization"].update(objective="fastest"),
            "objective-allowed",
            "/optimization/objective",
            ("makespan", "weighted_tardiness", "fastest"),
        ),
    ],
    ids=["due-before-release", "unknown-objective"],
)
def test_bad_due_dates_and_objectives_are_refused_and_store_nothing(mutate, rule, location, words):
    files = flow_shop_files()
    mutate(files["customer_order.json"])
    store = KnowledgeStore()
    before = set(store.quads())
    with pytest.raises(InvalidInput) as caught:
        load_case(store, files)
    found = [v for v in caught.value.violations if v.rule == rule]
    assert [(v.file, v.location) for v in found] == [("customer_order.json", location)]
    assert all(w in found[0].message for w in words), found[0].message
    assert set(store.quads()) == before
