"""The holons drive the fleet over VDA 5050: a plan executed end to end through a real
Mosquitto with the `lmas_fleet` vehicles, every message on the broker schema-valid, the
executed record checked, every operation done once, the drift measured and explained."""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from lmas_fleet.case_files import read_case
from lmas_fleet.fleet import Failure, Fleet, FleetOptions
from lmas_fleet.link import Broker as FleetBroker
from lmas_kg.cli.main import main
from lmas_kg.devices.mqtt import MqttClient, MqttSettings
from lmas_kg.devices.vda5050.fleet_world import FleetWorld, VdaFleet, fleet_world
from lmas_kg.devices.vda5050.schema import validate
from lmas_kg.generator.cases import CASES
from lmas_kg.generator.generate import generate
from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.query_files import local_id
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.planning.scheduler import plan
from lmas_kg.service.run_case import run_schedule
from lmas_kg.simulation.record import ExecutionRecord
from support.broker import Broker
from support.paths import TINY, TINY_SCHEDULE

# the rules on durations: message latency makes each activity a little longer than planned
# (as noise does in tests/test_execution.py); every other rule must hold
LATENCY_ONLY = {"duration", "station-ready", "unit-travel", "transport-duration", "makespan"}


class Recorder:
    """Everything published on the broker (`#`), each checked against the schema."""

    def __init__(self, url: str) -> None:
        self.client = MqttClient(MqttSettings.from_url(url, env={}, client_id="recorder"))
        self.lock = threading.Lock()
        self.count: dict[str, int] = {}
        self.problems: list[str] = []

    def start(self) -> None:
        self.client.connect()
        self.client.subscribe("#", self.hear)

    def hear(self, topic: str, raw: bytes) -> None:
        name = topic.rsplit("/", 1)[-1]
        problems = validate(name, json.loads(raw))
        with self.lock:
            self.count[name] = self.count.get(name, 0) + 1
            self.problems += [f"{topic}: {p}" for p in problems]


def execute(
    broker: Broker,
    case_dir: Path,
    schedule: Schedule,
    speed: float,
    failures: tuple[Failure, ...] = (),
) -> tuple[ExecutionRecord, FleetWorld, Recorder, Case]:
    """`schedule` run by the holons against the fleet simulator, as `lmas run --devices
    vda5050` does (the service's `run_schedule` with the fleet's world factory)."""
    recorder = Recorder(broker.url)
    recorder.start()
    fleet = Fleet(
        read_case(case_dir, "LMAS"),
        FleetOptions(FleetBroker.from_url(broker.url, env={}), speed=speed, failures=failures),
    )
    fleet.start()
    store = KnowledgeStore()
    case = load_case(store, case_dir)
    master = VdaFleet(case, MqttSettings.from_url(broker.url, env={}, client_id="lmas-master"))
    worlds: list[FleetWorld] = []

    def devices(plan: Schedule) -> Callable[[Any, Case], FleetWorld]:
        build = fleet_world(master, plan)

        def world(clock: Any, c: Case) -> FleetWorld:
            worlds.append(build(clock, c))
            return worlds[-1]

        return world

    try:
        master.connect()
        record = run_schedule(
            store, case, schedule, speed=speed, devices=devices, disruption={"threads": 1}
        )
    finally:
        master.close()
        fleet.stop()
        recorder.client.close()
    return record, worlds[-1], recorder, case


def check_run(record: ExecutionRecord, world: FleetWorld, recorder: Recorder, case: Case) -> None:
    assert recorder.problems == []
    assert recorder.count.get("order", 0) > 0 and recorder.count.get("state", 0) > 0
    assert world.failures == []
    done = [o["id"] for o in record.operations if o["end_s"] is not None]
    assert sorted(done) == sorted(o.id for o in record.schedule.operations)
    assert len(record.executed.operations) == len(record.schedule.operations)
    violations = check_schedule(case, record.executed)
    assert [v for v in violations if v.rule not in LATENCY_ONLY] == []
    assert record.drift_s is not None and record.drift_s >= 0.0
    extra = [o.extra_s for o in world.overruns]
    print(
        f"\n{record.case}: planned {record.planned_completion_s:.1f} s, executed "
        f"{record.executed_completion_s:.1f} s, drift {record.drift_s:.1f} s "
        f"({record.drift_pct:.3f} %); {len(extra)} orders, each {sum(extra) / len(extra):.2f} s "
        f"(max {max(extra):.2f} s) longer than nominal: message latency; "
        f"{sum(recorder.count.values())} messages {recorder.count}"
    )


def test_the_tiny_plan_runs_over_mqtt(broker: Broker) -> None:
    record, world, recorder, case = execute(broker, TINY, Schedule.read(TINY_SCHEDULE), 100.0)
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
    record, world, recorder, _ = execute(broker, TINY, Schedule.read(TINY_SCHEDULE), 100.0, failure)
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
    record, world, recorder, case = execute(broker, folder, schedule, 600.0)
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
