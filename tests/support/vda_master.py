"""A master control for the device tests, built from the project's own VDA 5050 code
(`lmas_kg.devices`): it sends orders and instant actions through `MasterLink` (schema
checked), records every message the vehicles publish, each checked against the official
schemas as it arrives, and what `MasterLink` made of it (`received`)."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Container
from dataclasses import dataclass, field
from typing import Any

from lmas_kg.devices.mqtt import MqttClient, MqttSettings
from lmas_kg.devices.vda5050 import messages
from lmas_kg.devices.vda5050.identity import vehicle_ids
from lmas_kg.devices.vda5050.inbox import Received
from lmas_kg.devices.vda5050.master import MasterLink
from lmas_kg.devices.vda5050.schema import validate
from lmas_kg.devices.vda5050.topics import VEHICLE_TOPICS, VehicleId, fleet_filter, topic_for
from lmas_kg.knowledge.case import Case, read_json_files
from support.paths import TINY

Json = dict[str, Any]
SPEED = 100.0  # simulated seconds per real second in the fleet tests
KNOWN = frozenset(vehicle_ids(Case.from_json_files(read_json_files(TINY))).values())


@dataclass(frozen=True)
class Seen:
    at: float  # time.monotonic() on arrival
    topic: str
    serial: str
    payload: Json
    problems: tuple[str, ...]  # schema violations (none expected)


@dataclass
class Master:
    client: MqttClient
    link: MasterLink
    seen: list[Seen] = field(default_factory=list)
    received: list[Received] = field(default_factory=list)
    headers: dict[str, messages.Headers] = field(default_factory=dict)
    _changed: threading.Condition = field(default_factory=threading.Condition)

    def _on_message(self, topic: str, raw: bytes) -> None:
        parts = topic.split("/")
        payload = json.loads(raw) if raw else {}
        problems = tuple(validate(parts[4], payload)) if raw else ()
        with self._changed:
            self.seen.append(Seen(time.monotonic(), parts[4], parts[3], payload, problems))
            self._changed.notify_all()
        self.link.hear(topic, raw)

    def send(self, vehicle: VehicleId, topic: str, payload: Json) -> None:
        self.link.send(vehicle, topic, payload)

    def send_raw(self, vehicle: VehicleId, topic: str, raw: bytes) -> None:
        self.client._client.publish(topic_for(vehicle, topic), raw)

    def headers_for(self, vehicle: VehicleId) -> messages.Headers:
        return self.headers.setdefault(vehicle.serial_number, messages.Headers(vehicle))

    def wait_for(
        self,
        what: str,
        serial: str,
        test: Callable[[Json], bool],
        timeout_s: float = 20.0,
        since: int = 0,
    ) -> Seen:
        """The first message on topic `what` of `serial` passing `test`, of those seen from
        the `since`-th on (AssertionError naming what was awaited when none came)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for s in self.seen[since:]:
                    if s.topic == what and s.serial == serial and test(s.payload):
                        return s
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no {what} of {serial} as awaited in {timeout_s} s")
                self._changed.wait(left)

    def of(self, what: str, serial: str) -> list[Seen]:
        with self._changed:
            return [s for s in self.seen if s.topic == what and s.serial == serial]


def connect_master(url: str, known: Container[VehicleId] = KNOWN, **options: Any) -> Master:
    """A master connected to `url` that knows the vehicles `known` (the tiny case's units)."""
    client = MqttClient(MqttSettings.from_url(url, env={}, client_id="lmas-master", **options))
    client.connect()
    received: list[Received] = []
    master = Master(client, MasterLink(client, known, received.append), received=received)
    for topic in VEHICLE_TOPICS:
        client.subscribe(fleet_filter(topic), master._on_message)
    return master
