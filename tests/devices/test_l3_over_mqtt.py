"""The holons drive the fleet over VDA 5050: a plan executed end to end through a real
Mosquitto with the `lmas_fleet` vehicles, every message on the broker schema-valid, the
executed record checked, every operation done once, the drift measured and explained."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from lmas_fleet.fleet import Failure, Fleet
from lmas_kg.cli.main import main
from lmas_kg.generator.cases import CASES
from lmas_kg.generator.generate import generate
from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.query_files import local_id
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.schedule import Schedule
from lmas_kg.planning.scheduler import plan
from lmas_kg.service.run_case import run_schedule
from support.broker import Broker
from support.fleet_run import check_run, execute
from support.paths import TINY, TINY_SCHEDULE


def test_the_tiny_plan_runs_over_mqtt(broker: Broker) -> None:
    record, world, recorder, case = execute(broker.url, TINY, Schedule.read(TINY_SCHEDULE), 100.0)
    check_run(record, world, recorder, case)


@pytest.mark.parametrize(
    ("mode", "why"),
    [
        ("fatal", "FATAL error"),
        ("offline", "connection OFFLINE"),
        ("broken", "connection CONNECTIONBROKEN"),
    ],
)
def test_a_vehicle_lost_is_a_unit_failure_the_switch_mechanism_handles(
    broker: Broker, mode: str, why: str
) -> None:
    failure = (Failure("rt1_1", 200.0, mode),)
    schedule = Schedule.read(TINY_SCHEDULE)
    record, world, recorder, _ = execute(broker.url, TINY, schedule, 100.0, failure)
    assert [(local_id(f.unit), f.why.split(":")[0]) for f in world.failures] == [("rt1_1", why)]
    assert [d["unit"] for d in record.disruptions] == ["rt1_1"]
    assert record.disruptions[0]["strategy"] is not None
    assert recorder.problems == []


@pytest.fixture(scope="module")
def l3(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Schedule]]:
    folder = tmp_path_factory.mktemp("l3")
    generated = generate(CASES["l3"].params(), seed=0, name="l3")
    generated.write(folder)
    case = Case.from_json_files(read_json_files(folder), name="l3")
    schedule = plan(case, time_limit_s=5.0, threads=1, seed=0)
    yield folder, schedule


@pytest.mark.slow
def test_the_l3_plan_runs_over_mqtt(broker: Broker, l3: tuple[Path, Schedule]) -> None:
    folder, schedule = l3
    record, world, recorder, case = execute(broker.url, folder, schedule, 600.0)
    check_run(record, world, recorder, case)
    # the drift is the fleet's round trips, not the rules: simulated, the plan runs exactly
    store = KnowledgeStore()
    simulated = run_schedule(store, load_case(store, folder), schedule)
    assert simulated.drift_s == 0.0


def test_lmas_run_drives_the_fleet(
    broker: Broker, start_fleet: Callable[..., Fleet], tmp_path: Path
) -> None:
    start_fleet()
    out = tmp_path / "run"
    argv = ["run", str(TINY), "--schedule", str(TINY_SCHEDULE), "-o", str(out)]
    assert main([*argv, "--devices", "vda5050", "--mqtt", broker.url, "--speed", "100"]) == 0
    record = json.loads((out / "execution.json").read_text(encoding="utf-8"))
    assert all(o["end_s"] is not None for o in record["operations"])
    assert record["executed_completion_s"] >= record["planned_completion_s"]


def test_lmas_run_over_vda5050_needs_a_broker_and_a_speed(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["run", str(TINY), "--schedule", str(TINY_SCHEDULE), "--devices", "vda5050"]) == 1
    assert "--devices vda5050 needs --mqtt URL and --speed X" in capsys.readouterr().err
