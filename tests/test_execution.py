"""Executing a schedule: drift, the run record, noise, the clock's modes, `lmas run`."""

from __future__ import annotations

import json
import time

import pytest

from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.run_case import run_case, run_schedule
from lmas_kg.simulation.clock import Clock
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.noise import NoiseError, NoiseModel
from lmas_kg.simulation.record import build_record
from support.paths import FIXTURES

CASE = FIXTURES / "execution_tiny"
SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
# the rules about durations; with noise only durations differ (a unit that waits at a cell
# still held by a late station makes its move longer than the trip: unit-travel)
NOISE_ONLY = {"duration", "station-ready", "unit-travel", "transport-duration", "makespan"}


def case() -> Case:
    return Case.from_json_files(read_json_files(CASE), name=CASE.name)


def run(noise: str | None = None, seed: int = 0):
    store = KnowledgeStore()
    c = load_case(store, CASE)
    return run_schedule(store, c, Schedule.read(SCHEDULE), noise=noise, seed=seed)


def test_without_noise_the_plan_is_executed_exactly():
    record = run()
    assert record.drift_s == 0.0 and record.drift_pct == 0.0
    assert record.executed_completion_s == record.planned_completion_s == 590.0
    for op in record.operations:
        assert (op["start_s"], op["end_s"]) == (op["planned_start_s"], op["planned_end_s"])
    assert check_schedule(case(), record.executed) == []
    assert record.executed.to_json()["stations"] == record.schedule.to_json()["stations"]

    def key(m):
        return (m.start_s, m.equipment)

    assert sorted(record.executed.equipment_moves, key=key) == sorted(
        record.schedule.equipment_moves, key=key
    )
    assert record.executed.transports == record.schedule.transports


def test_the_record_has_the_execution_json_shape():
    out = run().to_json()
    for key in (
        "case", "planned_completion_s", "executed_completion_s", "drift_s", "drift_pct",
        "transitions", "wall_time_s", "operations", "disruptions", "schedule", "executed",
    ):  # fmt: skip
        assert key in out
    assert out["transitions"] == 94  # two order holons (one per assembly), 4 each
    assert set(out["operations"][0]) == {
        "id", "station", "planned_start_s", "planned_end_s", "start_s", "end_s",
    }  # fmt: skip
    Schedule.from_json(out["executed"])  # the schedule JSON's shape
    json.dumps(out)


def test_noise_makes_the_plan_drift_and_slip_without_breaking_the_rules():
    record = run("lognormal:0.1", seed=3)
    assert record.drift_s != 0.0
    late = [o for o in record.operations if o["start_s"] > o["planned_start_s"] + 1e-6]
    assert late, "a late operation makes its successors start late"
    early = [o for o in record.operations if o["start_s"] < o["planned_start_s"] - 1e-9]
    assert early == [], "never before the planned start"
    rules = {v.rule for v in check_schedule(case(), record.executed)}
    assert rules <= {"duration"}, rules  # only the noisy durations differ from nominal


def test_noise_on_every_kind_of_activity_keeps_the_structural_rules():
    for seed in range(4):
        record = run("lognormal:0.2:all", seed=seed)
        rules = {v.rule for v in check_schedule(case(), record.executed)}
        assert rules <= NOISE_ONLY, (seed, rules)


def test_noise_is_seeded():
    a, b = run("lognormal:0.05", seed=1), run("lognormal:0.05", seed=1)
    assert a.operations == b.operations
    assert run("lognormal:0.05", seed=2).operations != a.operations


def test_noise_specs():
    assert NoiseModel.parse(None) is None and NoiseModel.parse("none") is None
    m = NoiseModel.parse("delay:2,lognormal:0.0:all", 0)
    assert m.duration("processing", "x", 10.0) == 12.0
    assert m.duration("move", "x", 10.0) == 10.0
    for bad in ("gauss:1", "lognormal:x", "lognormal:0.1:teleport", "delay:-1"):
        with pytest.raises(NoiseError):
            NoiseModel.parse(bad)


def test_start_pause_set_time_and_reset(tiny_execution: Execution) -> None:
    ex = tiny_execution
    ex.run(until=100.0)
    assert ex.now == 100.0 and not ex.finished
    first = ex.transitions
    ex.set_time(300.0)  # forward
    assert ex.now == 300.0 and ex.transitions > first
    ex.set_time(100.0)  # backward: reset and replay
    assert ex.now == 100.0 and ex.transitions == first
    ex.reset()
    assert ex.now == 0.0 and ex.transitions == 0
    ex.run()
    assert ex.finished and build_record(ex, Schedule.read(SCHEDULE)).drift_s == 0.0


def test_pause_from_a_callback_stops_the_clock(tiny_execution: Execution) -> None:
    ex = tiny_execution
    ex.start()
    ex.clock.at(250.0, ex.pause)
    ex.run()
    assert ex.now == 250.0 and not ex.finished
    ex.run()
    assert ex.finished


def test_paced_mode_keeps_simulated_seconds_per_wall_second():
    clock = Clock(speed=2000.0)
    seen = []
    for t in (0.0, 100.0, 200.0, 400.0):
        clock.at(t, seen.append, t)
    t0 = time.perf_counter()
    clock.run()
    wall = time.perf_counter() - t0
    assert seen == [0.0, 100.0, 200.0, 400.0]
    assert 0.19 <= wall < 1.0


def test_lmas_run_writes_the_record_and_both_gantt_charts(tmp_path):
    from lmas_kg.cli.main import main

    out = tmp_path / "out"
    assert main(["run", str(CASE), "--schedule", str(SCHEDULE), "-o", str(out)]) == 0
    record = json.loads((out / "execution.json").read_text())
    assert record["drift_s"] == 0.0 and record["transitions"] == 94
    assert (out / "gantt.png").stat().st_size > 1000
    page = (out / "gantt.html").read_text()
    assert "<svg" in page and "AH-0-OP-X_1" in page
    assert "<script src" not in page and "<link" not in page  # self-contained
    assert Schedule.read(out / "schedule.json").makespan_s == 590.0


def test_a_generated_case_planned_and_executed_end_to_end(tmp_path):
    from lmas_kg.generator.cases import benchmark_case
    from lmas_kg.generator.generate import generate

    folder = tmp_path / "l4"
    generate(benchmark_case("l4").params(), 0, name="l4").write(folder)
    record = run_case(folder, time_limit_s=3.0)
    assert record.drift_s == 0.0
    c = Case.from_json_files(read_json_files(folder), name="l4")
    assert check_schedule(c, record.executed) == []
    assert record.wall_time_s < 5.0
