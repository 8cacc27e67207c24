"""A plan executed by the holons against the fleet simulator through a real broker, as
`lmas run --devices vda5050` does, with a recorder on `#` checking every message against
the schemas; shared by the device tests and `bench/devices.py`."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lmas_fleet.case_files import read_case
from lmas_fleet.fleet import Failure, Fleet, FleetOptions
from lmas_fleet.link import Broker as FleetBroker
from lmas_kg.devices.mqtt import MqttClient, MqttSettings
from lmas_kg.devices.vda5050.fleet_world import FleetWorld, VdaFleet, fleet_world
from lmas_kg.devices.vda5050.schema import validate
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.run_case import run_schedule
from lmas_kg.simulation.record import ExecutionRecord

Json = dict[str, Any]
# the rules on durations: message latency makes each activity a little longer than planned
# (as noise does in tests/test_execution.py); every other rule must hold
LATENCY_ONLY = {"duration", "station-ready", "unit-travel", "transport-duration", "makespan"}


class Recorder:
    """Everything published on the broker (`#`), each checked against the schema; the last
    payload per topic kept (what a test may replay)."""

    def __init__(self, url: str) -> None:
        self.client = MqttClient(MqttSettings.from_url(url, env={}, client_id="recorder"))
        self.lock = threading.Lock()
        self.count: dict[str, int] = {}
        self.problems: list[str] = []
        self.not_json: list[str] = []  # topics
        self.last: dict[str, Json] = {}  # topic -> payload

    def start(self) -> None:
        self.client.connect()
        self.client.subscribe("#", self.hear)

    def hear(self, topic: str, raw: bytes) -> None:
        name = topic.rsplit("/", 1)[-1]
        try:
            payload = json.loads(raw)
        except ValueError:
            with self.lock:
                self.not_json.append(topic)
            return
        problems = validate(name, payload)
        with self.lock:
            self.count[name] = self.count.get(name, 0) + 1
            self.problems += [f"{topic}: {p}" for p in problems]
            self.last[topic] = payload

    def total(self) -> int:
        with self.lock:
            return sum(self.count.values())

    def wait(self, until: Callable[[Recorder], bool], timeout_s: float = 30.0) -> None:
        """Poll until `until(self)` holds (TimeoutError after `timeout_s` real seconds)."""
        deadline = time.monotonic() + timeout_s
        while not until(self):
            if time.monotonic() > deadline:
                raise TimeoutError(f"the recorder did not see what was awaited: {self.count}")
            time.sleep(0.01)


def execute(
    url: str,
    case_dir: Path,
    schedule: Schedule,
    speed: float,
    failures: tuple[Failure, ...] = (),
    during: Callable[[Recorder], None] | None = None,
) -> tuple[ExecutionRecord, FleetWorld, Recorder, Case]:
    """`schedule` run by the holons against the fleet simulator, as `lmas run --devices
    vda5050` does (the service's `run_schedule` with the fleet's world factory);
    `during(recorder)` runs on its own thread meanwhile (a disturbance of the run)."""
    recorder = Recorder(url)
    recorder.start()
    fleet = Fleet(
        read_case(case_dir, "LMAS"),
        FleetOptions(FleetBroker.from_url(url, env={}), speed=speed, failures=failures),
    )
    fleet.start()
    store = KnowledgeStore()
    case = load_case(store, case_dir)
    master = VdaFleet(case, MqttSettings.from_url(url, env={}, client_id="lmas-master"))
    worlds: list[FleetWorld] = []
    errors: list[BaseException] = []

    def devices(plan: Schedule) -> Callable[[Any, Case], FleetWorld]:
        build = fleet_world(master, plan)

        def world(clock: Any, c: Case) -> FleetWorld:
            worlds.append(build(clock, c))
            return worlds[-1]

        return world

    def disturb() -> None:
        try:
            assert during is not None
            during(recorder)
        except BaseException as error:  # reported on the test's thread
            errors.append(error)

    thread = threading.Thread(target=disturb, daemon=True)
    try:
        master.connect()
        if during is not None:
            thread.start()
        record = run_schedule(
            store, case, schedule, speed=speed, devices=devices, disruption={"threads": 1}
        )
    finally:
        master.close()
        fleet.stop()
        recorder.client.close()
    if during is not None:
        thread.join(timeout=30)
    if errors:
        raise errors[0]
    return record, worlds[-1], recorder, case


def check_run(record: ExecutionRecord, world: FleetWorld, recorder: Recorder, case: Case) -> None:
    """Every message schema-valid, no unit failure, every operation done once, the executed
    record breaking only the rules on durations."""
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
