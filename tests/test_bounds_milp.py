"""Lower bounds and the exact MILP, on the hand-made case of test_checker.py.

The small case (two pumps, 7 operations, 3 station types, 2 station cells, one robot
that station types ST1 and ST3 both need) has the optimum 405 s, proven by the MILP; the
pump P alone (4 operations) has the optimum 355 s.
"""

from __future__ import annotations

import pytest
from test_checker import small_case, small_case_files, valid_schedule

from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.planning.bound_facts import max_coexisting_stations
from lmas_kg.planning.bounds import lower_bound
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.milp import MilpTooLarge, solve_milp
from lmas_kg.planning.problem import PlanningProblem
from lmas_kg.planning.schedule import Schedule
from lmas_kg.planning.scheduler import plan
from support.paths import FIXTURES

SMALL_OPTIMUM = 405.0
P_OPTIMUM = 355.0


def pump_p_case() -> Case:
    files = small_case_files()
    files["customer_order.json"]["orders"] = files["customer_order.json"]["orders"][:1]
    return Case.from_json_files(files, name="pump-p")


@pytest.fixture(scope="module")
def small_optimum() -> Schedule:
    """The MILP on the small case, warm-started from the hand-built schedule (510 s)."""
    problem = PlanningProblem.from_case(small_case())
    return solve_milp(problem, time_limit_s=60, warm_start=valid_schedule())


@pytest.fixture(scope="module")
def p_optimum() -> Schedule:
    return solve_milp(PlanningProblem.from_case(pump_p_case()), time_limit_s=60)


# ------------------------------------------------------------------------- bounds


def test_every_bound_is_below_the_hand_schedule_and_the_optimum() -> None:
    report = lower_bound(PlanningProblem.from_case(small_case()))
    assert report.value == max(report.parts.values())
    assert set(report.parts) == {"release", "chain", "work", "equipment-limited",
                                 "scarce-equipment", "assignment-lp",
                                 "station-sharing"}  # fmt: skip
    for name, value in report.parts.items():
        assert 0 < value <= SMALL_OPTIMUM + 1e-6, name
    assert report.value <= valid_schedule().makespan_s


def test_the_assignment_lp_beats_the_chain_bound_when_station_capacity_binds() -> None:
    # ST1 and ST3 both need the only robot: at most one of them at a time, so their
    # work and setups queue on it, which no single assembly's chain sees.
    problem = PlanningProblem.from_case(small_case())
    report = lower_bound(problem)
    assert report.parts["assignment-lp"] >= report.parts["chain"] + 50.0
    # three stations' worth of fixtures, robots and tools, but only two station cells
    assert max_coexisting_stations(problem, list(problem.buildable_kinds)) == 2


def test_the_chain_bound_counts_first_formation_and_a_station_change() -> None:
    # P: first station ready at 20 s (fixture 10 m at 0.5 m/s) + 30 s setup = 50 s;
    # shortest work 100 + 45 + 40 + 80 = 265 s; ST1 and ST3 both needed: one change,
    # at least min(20 s transport, 20 s setup).
    report = lower_bound(PlanningProblem.from_case(pump_p_case()))
    assert report.parts["chain"] == pytest.approx(50 + 265 + 20)


def test_bounds_stay_below_the_optimum_of_pump_p(p_optimum: Schedule) -> None:
    report = lower_bound(PlanningProblem.from_case(pump_p_case()))
    assert report.value <= p_optimum.makespan_s + 1e-6


def test_float_of_a_report_is_its_value() -> None:
    report = lower_bound(PlanningProblem.from_case(pump_p_case()), use_lp=False)
    assert float(report) == report.value


# ------------------------------------------------------------------------- MILP


def test_the_milp_proves_the_optimum_of_a_tiny_case(p_optimum: Schedule) -> None:
    assert p_optimum.status == "optimal"
    assert p_optimum.makespan_s == pytest.approx(P_OPTIMUM)
    assert p_optimum.lower_bound_s == pytest.approx(P_OPTIMUM, abs=1e-3)
    assert check_schedule(pump_p_case(), p_optimum) == []


def test_the_warm_started_milp_improves_the_hand_schedule(small_optimum: Schedule) -> None:
    assert small_optimum.status == "optimal"
    assert small_optimum.makespan_s == pytest.approx(SMALL_OPTIMUM)
    assert small_optimum.makespan_s < valid_schedule().makespan_s
    assert check_schedule(small_case(), small_optimum) == []


def test_a_warm_start_that_is_already_optimal_is_kept(p_optimum: Schedule) -> None:
    again = solve_milp(
        PlanningProblem.from_case(pump_p_case()), time_limit_s=30, warm_start=p_optimum
    )
    assert again.status == "optimal"
    assert again.makespan_s == pytest.approx(P_OPTIMUM)
    assert check_schedule(pump_p_case(), again) == []


def test_the_milp_refuses_cases_beyond_its_size() -> None:
    with pytest.raises(MilpTooLarge):
        solve_milp(PlanningProblem.from_case(small_case()), max_operations=5)


# ---------------------------------------------------- CP-SAT against the proven optimum


def _plan(case: Case, time_limit_s: float) -> Schedule:
    return plan(case, time_limit_s=time_limit_s, threads=1)


def test_cpsat_reaches_the_milp_optimum_on_a_tiny_case(p_optimum: Schedule) -> None:
    schedule = _plan(pump_p_case(), 5)
    assert check_schedule(pump_p_case(), schedule) == []
    assert schedule.makespan_s == pytest.approx(p_optimum.makespan_s, abs=0.05)


def test_cpsat_reaches_the_milp_optimum_on_the_small_case(small_optimum: Schedule) -> None:
    schedule = _plan(small_case(), 10)
    assert check_schedule(small_case(), schedule) == []
    assert schedule.makespan_s == pytest.approx(small_optimum.makespan_s, abs=0.05)
    # the exact model proves it too: all durations are whole ticks
    assert schedule.status == "optimal"


# Two random tiny variants where the earlier restricted model missed the MILP optimum
# (tests/fixtures/planning_case8, planning_case12). In case12 the optimum forms two
# stations one after the other in cell [0, 3], next to where the units start.
REPRODUCERS = {"planning_case8": 304.0, "planning_case12": 332.0}


def _fixture_case(name: str) -> Case:
    return Case.from_json_files(read_json_files(FIXTURES / name), name=name)


@pytest.mark.parametrize("name", sorted(REPRODUCERS))
def test_cpsat_reaches_the_milp_optimum_on_the_reproducers(name: str) -> None:
    case = _fixture_case(name)
    optimum = solve_milp(PlanningProblem.from_case(case), time_limit_s=60)
    assert optimum.status == "optimal"
    assert optimum.makespan_s == pytest.approx(REPRODUCERS[name])
    schedule = _plan(case, 10)
    assert check_schedule(case, schedule) == []
    assert schedule.makespan_s == pytest.approx(optimum.makespan_s, abs=0.05)
    report = lower_bound(PlanningProblem.from_case(case))
    for part, value in report.parts.items():
        assert value <= optimum.makespan_s + 1e-6, part


def test_scarce_equipment_serialises_the_first_operations_of_h7() -> None:
    # h7: both A_3 pumps start with an operation only STATION_TYPE_2 offers, and every
    # station of that type needs the only unit of one equipment type: one machine. One
    # of the two first operations (1173.4 s each) waits for the other, and the rest of
    # its pump (38797.6 s of shortest work) follows: 575.3 + 2 x 1173.4 + 38797.6 s.
    from lmas_kg.generator import cases, generate

    case = generate.generate(cases.benchmark_case("h7").params(), 0, name="h7")
    report = lower_bound(PlanningProblem.from_case(case), use_lp=False)
    assert report.parts["scarce-equipment"] == pytest.approx(41719.7, abs=0.1)
    assert report.parts["scarce-equipment"] > report.parts["chain"] + 1000.0


def test_scarce_equipment_stays_below_the_optimum_of_p_and_q(small_optimum: Schedule) -> None:
    # ST1 and ST3 both need the only robot: their operations form one machine
    report = lower_bound(PlanningProblem.from_case(small_case()), use_lp=False)
    assert report.parts["scarce-equipment"] >= report.parts["chain"]
    assert report.parts["scarce-equipment"] <= small_optimum.makespan_s + 1e-6
