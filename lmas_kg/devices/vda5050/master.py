"""Master control's end of the broker: what it sends is checked against the schema first
(a failure is our bug: ValueError), what the known vehicles send arrives read
(`inbox.receive`, stale states dropped), anything else is logged and dropped there."""

from __future__ import annotations

from collections.abc import Callable, Container
from typing import Any

from lmas_kg.devices.mqtt import MqttClient
from lmas_kg.devices.vda5050.inbox import HeaderIds, Received, receive
from lmas_kg.devices.vda5050.schema import validate
from lmas_kg.devices.vda5050.topics import (
    INTERFACE,
    MASTER_TOPICS,
    VehicleId,
    fleet_filter,
    topic_for,
)

READ_TOPICS = ("state", "connection", "factsheet")  # QoS as VDA 5050 6.2 asks
_QOS = {"connection": 1}


class MasterLink:
    def __init__(
        self,
        client: MqttClient,
        known: Container[VehicleId],
        on_message: Callable[[Received], None],
        interface: str = INTERFACE,
    ) -> None:
        self.client, self.known, self.interface = client, known, interface
        self._on_message = on_message
        self._header_ids = HeaderIds()

    def listen(self) -> None:
        """Subscribe to every vehicle's `state`, `connection` and `factsheet`."""
        for topic in READ_TOPICS:
            self.client.subscribe(
                fleet_filter(topic, self.interface), self.hear, _QOS.get(topic, 0)
            )

    def hear(self, topic: str, raw: bytes) -> None:
        """One message from the broker: read and handed on, or logged and dropped."""
        message = receive(topic, raw, self.known, self.interface, self._header_ids)
        if message is not None:
            self._on_message(message)

    def send(self, vehicle: VehicleId, topic: str, payload: dict[str, Any]) -> None:
        """Publish an `order` or `instantActions` to one vehicle, once it passes the schema."""
        if topic not in MASTER_TOPICS:
            raise ValueError(
                f"master control sends only {' and '.join(MASTER_TOPICS)}, not {topic}"
            )
        problems = validate(topic, payload)
        if problems:
            raise ValueError(f"{topic} to {vehicle.serial_number} breaks the schema: {problems}")
        self.client.publish(topic_for(vehicle, topic, self.interface), payload)
