"""The `station-sharing` bound: tight windows leave no room to share stations.

Two pumps R, each Z1 then Z2; only SA does Z1 and only SB does Z2, both need the one of
two fixtures (so at most two stations at once) and there are two station cells. The
optimum gives each pump a lane: SA formed (10 s travel, 30 s setup), Z1 (100 s), SB formed
in the same cell (30 s), Z2 (100 s): 270 s. Sharing a station makes one pump wait 100 s.
The other bounds see one set cover of setups (work: 240 s) or one change of station
(chain: 250 s); only counting the four stations that windows force reaches 270 s.
"""

from __future__ import annotations

import pytest
from test_checker import small_case_files

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.bounds import lower_bound
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.problem import PlanningProblem
from lmas_kg.planning.scheduler import plan

OPTIMUM = 270.0


def two_lane_files() -> dict:
    files = small_case_files()
    files["shop_floor.json"]["station_cells"] = [[0, 1], [1, 0]]
    files["assembly_type.json"] = [
        {"id": "R", "operations": [{"operation_type": "Z1", "base_time_s": 100.0},
                                   {"operation_type": "Z2", "base_time_s": 100.0}],
         "precedence": [["Z1", "Z2"]]},
    ]  # fmt: skip
    files["station_type.json"] = [
        {"id": kind, "setup_time_s": 30.0,
         "equipment": [{"equipment_type": "rt1", "count": 1},
                       {"equipment_type": robot, "count": 1}],
         "capabilities": [{"operation_type": op, "processing_time_s": 100.0}]}
        for kind, robot, op in [("SA", "rt2", "Z1"), ("SB", "rt3", "Z2")]
    ]  # fmt: skip
    files["assembly_equipment.json"] = [
        {"id": u, "equipment_type": u.rsplit("_", 1)[0], "location": [0, 0]}
        for u in ["rt1_1", "rt1_2", "rt2_1", "rt2_2", "rt3_1", "rt3_2", "TRANSPORTER_1"]
    ]
    files["customer_order.json"]["orders"] = [
        {"id": "ORDER_1", "items": [{"assembly_type": "R", "quantity": 2}], "earliest_start_s": 0.0}
    ]
    return files


def two_lane_case() -> Case:
    return Case.from_json_files(two_lane_files(), name="two-lanes")


def test_the_exact_model_proves_the_two_lane_optimum() -> None:
    case = two_lane_case()
    schedule = plan(case, time_limit_s=20, threads=1)
    assert check_schedule(case, schedule) == []
    assert schedule.makespan_s == pytest.approx(OPTIMUM)
    assert len(schedule.stations) == 4  # a lane per pump: nothing is shared


def test_sharing_counts_the_stations_the_windows_force() -> None:
    report = lower_bound(PlanningProblem.from_case(two_lane_case()), ceiling_s=2 * OPTIMUM)
    others = max(v for k, v in report.parts.items() if k != "station-sharing")
    assert others <= OPTIMUM - 19.0  # one set cover of setups, or one change of station
    assert report.parts["station-sharing"] == pytest.approx(OPTIMUM, abs=2.0)
    assert report.parts["station-sharing"] <= OPTIMUM + 1e-6


def test_with_a_spare_lane_the_bound_stays_below_the_optimum() -> None:
    # one pump: the second lane forms SB ahead in the other cell while Z1 runs, and the
    # pump is carried over (10 s): 40 + 100 + 10 + 100 = 250 s, the chain bound
    files = two_lane_files()
    files["customer_order.json"]["orders"][0]["items"][0]["quantity"] = 1
    case = Case.from_json_files(files, name="one-pump")
    schedule = plan(case, time_limit_s=20, threads=1)
    assert check_schedule(case, schedule) == []
    assert schedule.makespan_s == pytest.approx(250.0)
    report = lower_bound(PlanningProblem.from_case(case), ceiling_s=2 * OPTIMUM)
    assert report.parts["station-sharing"] <= schedule.makespan_s + 1e-6
    assert report.value == pytest.approx(250.0)
