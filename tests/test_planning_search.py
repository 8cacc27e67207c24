"""The scheduler holon's search side: CP-SAT plans that pass every validity rule.

Small hand-made cases (a pump P with a diamond-shaped precedence DAG) and one generated
benchmark case; every schedule goes through `check_schedule`.
"""

from __future__ import annotations

import copy
import dataclasses
import time

import pytest
from ortools.sat.python import cp_model

from lmas_kg.generator.cases import benchmark_case
from lmas_kg.generator.generate import generate
from lmas_kg.generator.params import DEFAULT_SPEEDS
from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.cpsat import realised_or_none, tighten
from lmas_kg.planning.greedy import greedy, greedy_exact
from lmas_kg.planning.instance import Instance
from lmas_kg.planning.interval_model import fits, solve_interval
from lmas_kg.planning.problem import PlanningProblem, PlanningState
from lmas_kg.planning.progress import Progress
from lmas_kg.planning.realise import Unrealisable, realise
from lmas_kg.planning.scheduler import plan
from lmas_kg.planning.slot_model import PlanningModel
from lmas_kg.planning.slot_pool import exact_in_ticks, map_hint, slot_pool
from support.paths import FIXTURES


def _files(n_asm: int = 2, earliest: float = 0.0, slow_setup: float = 40.0) -> dict:
    return {
        "shop_floor.json": {
            "id": "SF", "rows": 6, "cols": 6, "cell_size_m": 5.0, "resource_area": [0, 0],
        },
        "part_type.json": [],
        "assembly_type.json": [
            {
                "id": "P",
                "operations": [
                    {"operation_type": "O1", "base_time_s": 100.0},
                    {"operation_type": "O2", "base_time_s": 200.0},
                    {"operation_type": "O3", "base_time_s": 150.0},
                    {"operation_type": "O4", "base_time_s": 0.0},
                ],
                "precedence": [["O1", "O2"], ["O1", "O3"], ["O2", "O4"], ["O3", "O4"]],
            }
        ],
        "assembly_equipment_type.json": [
            {"id": "rt1", "kind": "fixture", "speed_m_s": 0.5},
            {"id": "rt2", "kind": "robot", "speed_m_s": 1.0},
            {"id": "rt2_SPARE", "kind": "robot", "speed_m_s": 1.0, "spare_for": "rt2"},
            {"id": "TR", "kind": "transporter", "speed_m_s": 1.0},
        ],
        "station_type.json": [
            {
                "id": "ST1", "setup_time_s": 30.0,
                "equipment": [
                    {"equipment_type": "rt1", "count": 1}, {"equipment_type": "rt2", "count": 1},
                ],
                "capabilities": [
                    {"operation_type": "O1", "processing_time_s": 100.0},
                    {"operation_type": "O3", "processing_time_s": 150.25},
                    {"operation_type": "O4", "processing_time_s": 0.0},
                ],
            },
            {
                "id": "ST2", "setup_time_s": slow_setup,
                "equipment": [{"equipment_type": "rt1", "count": 1}],
                "capabilities": [
                    {"operation_type": "O2", "processing_time_s": 190.5},
                    {"operation_type": "O3", "processing_time_s": 160.0},
                ],
            },
        ],
        "assembly_equipment.json": [
            {"id": "rt1_1", "equipment_type": "rt1", "location": [0, 0]},
            {"id": "rt1_2", "equipment_type": "rt1", "location": [0, 0]},
            {"id": "rt2_1", "equipment_type": "rt2", "location": [0, 0]},
            {"id": "rt2_2", "equipment_type": "rt2", "location": [0, 0]},
            {"id": "rt2_S1", "equipment_type": "rt2_SPARE", "location": [0, 0]},
            {"id": "T_1", "equipment_type": "TR", "location": [0, 0]},
        ],
        "customer_order.json": {
            "orders": [
                {
                    "id": "ORD",
                    "items": [{"assembly_type": "P", "quantity": n_asm}],
                    "earliest_start_s": earliest,
                }
            ]
        },
    }  # fmt: skip


def _case(**kw) -> Case:
    return Case.from_json_files(_files(**kw), name="small")


def _valid(case: Case, schedule, **kw) -> None:
    violations = check_schedule(case, schedule, **kw)
    assert not violations, "\n".join(map(str, violations))


def test_a_small_case_gets_a_valid_schedule_above_its_lower_bound() -> None:
    case = _case()
    seen: list[Progress] = []
    s = plan(case, time_limit_s=4, progress=seen.append)
    assert s.status in ("optimal", "feasible")
    _valid(case, s)
    assert s.makespan_s >= s.lower_bound_s - 1e-6
    assert s.gap == pytest.approx((s.makespan_s - s.lower_bound_s) / s.makespan_s, abs=1e-5)
    assert s.solver["name"] == "ortools-cpsat" and s.solver["version"]
    assert seen and seen[-1].incumbent_s == pytest.approx(s.makespan_s, abs=1.0)
    # the progress names the engine holding the incumbent and the bound that holds
    assert seen[-1].incumbent_by in ("greedy", "restarts", "search", "exact-travel", "exact")
    sources = s.extra["search"]["bounds"]
    assert sources[seen[-1].bound_by] == pytest.approx(s.lower_bound_s, abs=1e-3)
    assert len(s.operations) == 8
    # spares never build stations
    assert all("rt2_S1" not in st.equipment for st in s.stations)


def test_the_precedence_dag_allows_another_order_than_the_files() -> None:
    # ST2 (the only station for O2) takes long to set up: O3 should go first, on ST1
    case = _case(n_asm=1, slow_setup=600.0)
    s = plan(case, time_limit_s=4)
    _valid(case, s)
    start = {o.operation_type: o.start_s for o in s.operations}
    assert start["O1"] < start["O3"] < start["O2"] < start["O4"] + 1e-9


def test_order_release_is_respected() -> None:
    case = _case(earliest=500.0)
    s = plan(case, time_limit_s=3)
    _valid(case, s)
    assert min(o.start_s for o in s.operations) >= 500.0


def test_an_impossible_case_is_reported_with_a_reason() -> None:
    files = _files()
    files["station_type.json"][1]["equipment"] = [{"equipment_type": "rt1", "count": 3}]
    case = Case.from_json_files(files, name="bad")
    s = plan(case, time_limit_s=2)
    assert s.status == "infeasible"
    reasons = " ".join(s.extra["reasons"])
    assert "O2" in reasons and "rt1" in reasons


def test_planning_from_a_state_keeps_frozen_operations_and_drops_failed_units() -> None:
    case = _case(n_asm=2)
    first = plan(case, time_limit_s=3)
    _valid(case, first)
    now = sorted(o.end_s for o in first.operations)[2]
    running = {o.id for o in first.operations if o.start_s < now}
    # a unit of a station that is standing at `now` fails
    standing = [st for st in first.stations if st.setup_start_s < now < st.dissolve_s]
    failed = standing[0].equipment[0] if standing else first.stations[0].equipment[0]
    state = PlanningState.from_schedule(case, first, now, failed_units=[failed])
    assert running <= set(state.operations)
    second = plan(case, time_limit_s=3, state=state)
    assert second.status in ("optimal", "feasible")
    _valid(case, second, allow_spares=True)
    before = {o.id: o for o in first.operations}
    for o in second.operations:
        if o.id in state.operations:
            assert (o.station, o.start_s, o.end_s) == (
                before[o.id].station, before[o.id].start_s, before[o.id].end_s,
            )  # fmt: skip
        else:
            assert o.start_s >= now - 1e-9
    for st in second.stations:
        if st.id not in state.stations:
            assert failed not in st.equipment
            assert st.setup_start_s >= now - 1e-9
    problem = PlanningProblem.from_case(case, state)
    assert failed not in {u.id for u in problem.units}


def test_a_replan_state_keeps_the_greedy_plan_a_point_of_the_cp_model() -> None:
    """Re-plans after a failure: the greedy plan (the CP-SAT hint) satisfies the slot model.
    A unit released by a kept station used to be counted busy twice (its station's interval
    and a [0, release) block), which made the model infeasible for most states, so CP-SAT
    never helped a re-plan."""
    case = Case.from_json_files(read_json_files(FIXTURES / "planning_case8"), name="case8")
    first = plan(case, time_limit_s=2, seed=0)
    fixtures = sorted({u for st in first.stations for u in st.equipment if u.startswith("rt1")})
    states = 0
    for now in (0.25 * first.makespan_s, 0.5 * first.makespan_s, 0.75 * first.makespan_s):
        for failed in fixtures:
            state = PlanningState.from_schedule(case, first, now, failed_units=[failed])
            inst = Instance.build(PlanningProblem.from_case(case, state))
            hint = greedy(inst)
            assert hint is not None
            slots = slot_pool(inst, hint)
            model = PlanningModel(inst, slots, horizon=hint.makespan)
            model.add_hint(hint, map_hint(inst, slots, hint))
            solver = cp_model.CpSolver()
            solver.parameters.max_time_in_seconds = 10
            solver.parameters.num_workers = 1
            assert solver.Solve(model.m) != cp_model.INFEASIBLE, (now, failed)
            states += 1
    assert states >= 6


def test_the_empty_state_is_planning_from_scratch() -> None:
    case = _case()
    a = PlanningProblem.from_case(case)
    b = PlanningProblem.from_case(case, PlanningState())
    assert a.operations == b.operations and a.units == b.units
    assert PlanningState().is_empty


def test_a_generated_benchmark_case_is_planned_validly() -> None:
    case = generate(benchmark_case("l4").params(), 0, name="l4")
    s = plan(case, time_limit_s=12)
    _valid(case, s)
    assert s.status in ("optimal", "feasible")
    assert s.extra["search"]["first_solution_s"] < 5.0
    assert s.makespan_s >= s.lower_bound_s


def test_the_search_does_not_mutate_its_case() -> None:
    case = _case()
    before = copy.deepcopy(case.to_json_files())
    plan(case, time_limit_s=1)
    assert case.to_json_files() == before


def test_small_cases_use_the_exact_model_and_prove_their_optimum() -> None:
    # 8 operations, planned from scratch: every allowed cell, explicit unit and
    # transporter routing; with all durations in whole ticks (0.1 s) its bound is a true
    # bound (150.25 s is not, so it becomes 150.2 s here)
    files = _files()
    files["station_type.json"][0]["capabilities"][1]["processing_time_s"] = 150.2
    case = Case.from_json_files(files, name="whole-ticks")
    s = plan(case, time_limit_s=20, threads=2)  # proved in ~4 s on a loaded machine
    _valid(case, s)
    assert any("exact model" in n for n in s.extra["search"]["notes"])
    assert s.status == "optimal"
    assert s.lower_bound_s == pytest.approx(s.makespan_s)


def test_a_non_whole_tick_duration_gives_no_exact_bound() -> None:
    files = _files()
    files["shop_floor.json"]["cell_size_m"] = 5.03  # trips of 10.06 s: not whole ticks
    case = Case.from_json_files(files, name="odd")
    inst = Instance.build(PlanningProblem.from_case(case))
    assert not exact_in_ticks(inst)
    s = plan(case, time_limit_s=5, threads=1)
    _valid(case, s)
    assert "exact-cpsat" not in s.extra["search"]["bounds"]


def test_the_exact_list_scheduler_gives_valid_plans_on_a_generated_case() -> None:
    import random

    case = generate(benchmark_case("l7").params(), 0, name="l7")
    inst = Instance.build(PlanningProblem.from_case(case))
    rng = random.Random(1)
    for kw in ({}, {"noise": 0.3, "window": 5000}, {"noise": 0.6, "penalty": 1.0}):
        sol = greedy_exact(inst, rng, **kw)
        assert sol is not None and sol.unit_seq is not None
        _valid(case, realise(inst, sol).schedule)


def test_a_candidate_that_cannot_have_exact_times_is_dropped_not_fatal():
    """A re-plan's candidates are timed with travel allowances; one whose stations set up
    before their units can be there is dropped with a note, not the end of the search."""
    case = Case.from_json_files(read_json_files(FIXTURES / "planning_case8"), name="case8")
    inst = Instance.build(PlanningProblem.from_case(case))
    sol = greedy(inst)
    assert sol is not None and realise(inst, sol).schedule.operations
    too_early = copy.deepcopy(sol)
    for st in too_early.stations:
        st.setup = 0  # no unit leaves the resource area before 0
    with pytest.raises(Unrealisable):
        realise(inst, too_early)
    notes: list[str] = []
    assert realised_or_none(inst, too_early, notes) is None
    assert notes and notes[0].startswith("a restart's plan dropped")
    assert tighten(inst, too_early, time.monotonic() + 1.0, 1, None) is None


def _job_shop(pumps: int = 2) -> Case:
    """A classic job shop from the generator: 16 one-unit machines (`dedicated`), each
    offering one of pump A_1's 16 operation types; no setup, trips under 0.1 s."""
    params = dataclasses.replace(
        benchmark_case("l3").params(products=(("PUMP_TYPE_A_1", pumps),)),
        station_types=16, max_ops_per_station=1, max_stations=16, equipment="dedicated",
        setup_time_min_s=0.0, setup_time_max_s=0.0,
        speeds=tuple((kind, 100_000.0) for kind, _ in DEFAULT_SPEEDS),
    )  # fmt: skip
    return generate(params, 0, name="jobshop16")


def test_the_interval_model_plans_a_job_shop_at_least_as_well_as_the_slot_model() -> None:
    """Up to a tick per transport: the interval model charges every hop between two
    machines at least one tick (0.1 s), where the slot model may put two stations on one
    cell in turn and need no transport."""
    case = _job_shop()
    inst = Instance.build(PlanningProblem.from_case(case))
    hint = greedy(inst)
    assert hint is not None
    sol, status = solve_interval(inst, hint, 5.0, 1)
    assert sol is not None and status in ("OPTIMAL", "FEASIBLE")
    interval = realise(inst, sol).schedule
    _valid(case, interval)
    slots = slot_pool(inst, hint)
    model = PlanningModel(inst, slots, horizon=hint.makespan)
    mapping = map_hint(inst, slots, hint)
    assert mapping is not None
    model.add_hint(hint, mapping)
    res = model.solve(2.0, 1)
    assert res.solution is not None
    slot = realise(inst, res.solution).schedule
    hops = max(len(a.operations) for a in inst.problem.assemblies)
    assert interval.makespan_s <= slot.makespan_s + 0.1 * hops
    assert interval.makespan_s <= realise(inst, hint).schedule.makespan_s


def test_the_search_races_the_interval_model_on_job_shops_only() -> None:
    job_shop = _job_shop()
    assert fits(PlanningProblem.from_case(job_shop))
    s = plan(job_shop, time_limit_s=3, threads=1)
    _valid(job_shop, s)
    assert any(n.startswith("interval model") for n in s.extra["search"]["notes"])
    for cid in ("l3", "h3"):  # every station type needs rt1: units move between types
        thesis = PlanningProblem.from_case(generate(benchmark_case(cid).params(), 0, name=cid))
        assert not fits(thesis)
    s = plan(_case(), time_limit_s=1)
    assert not any(n.startswith("interval model") for n in s.extra["search"]["notes"])
