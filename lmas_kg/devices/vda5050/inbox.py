"""What master control does with a message a vehicle sent: parse the topic, drop unknown
vehicles, check the schema, read it. Anything wrong is logged with the vehicle and the field
and the message ignored: a bad message never stops the controller. A `state` whose
`headerId` is not newer than the last one heard from its vehicle (`HeaderIds`) is stale, a
replay or overtaken by a newer one, and dropped the same way."""

from __future__ import annotations

import json
import logging
from collections.abc import Container
from typing import Any

from lmas_kg.devices.vda5050.parse import (
    Connection,
    Factsheet,
    VehicleState,
    parse_connection,
    parse_factsheet,
    parse_state,
)
from lmas_kg.devices.vda5050.schema import validate
from lmas_kg.devices.vda5050.topics import INTERFACE, VehicleId, parse_topic

log = logging.getLogger(__name__)
Received = VehicleState | Connection | Factsheet
_PARSERS: dict[str, Any] = {
    "state": parse_state,
    "connection": parse_connection,
    "factsheet": parse_factsheet,
}


class HeaderIds:
    """The last `state` headerId heard from each vehicle (VDA 5050 counts it up per topic).
    A `connection` ONLINE starts a vehicle's count afresh: a restarted vehicle counts from
    0 again. Used on the MQTT client's one network thread."""

    def __init__(self) -> None:
        self._last: dict[VehicleId, int] = {}

    def stale(self, message: Received) -> str | None:
        """Why `message` is stale, or None (and it is the newest now)."""
        if isinstance(message, Connection) and not message.lost:
            self._last.pop(message.vehicle, None)
        if not isinstance(message, VehicleState):
            return None
        last = self._last.get(message.vehicle)
        if last is not None and message.header_id <= last:
            return f"$.headerId: not newer ({message.header_id}, the last one heard {last})"
        self._last[message.vehicle] = message.header_id
        return None


def receive(
    topic: str,
    raw: bytes,
    known: Container[VehicleId],
    interface: str = INTERFACE,
    header_ids: HeaderIds | None = None,
) -> Received | None:
    """The message read, or None (logged) when its topic is not ours, its vehicle unknown,
    it is not JSON, breaks the schema, its header names another vehicle than its topic, or
    (with `header_ids`) it is a state older than one already heard."""
    parsed = parse_topic(topic, interface)
    if parsed is None or parsed.topic not in _PARSERS:
        log.warning("ignored a message on %r: not a vehicle topic of %s/v2", topic, interface)
        return None
    vehicle = parsed.vehicle
    if vehicle not in known:
        log.warning("dropped %s from unknown vehicle %s/%s", parsed.topic, *_names(vehicle))
        return None
    try:
        payload = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        log.warning("ignored %s of %s/%s: not JSON (%s)", parsed.topic, *_names(vehicle), error)
        return None
    problems = validate(parsed.topic, payload)
    if not problems and _vehicle_of(payload) != vehicle:
        problems = ["$.serialNumber: const (the header names another vehicle than the topic)"]
    if problems:
        for problem in problems:
            log.warning("ignored %s of %s/%s: %s", parsed.topic, *_names(vehicle), problem)
        return None
    result: Received = _PARSERS[parsed.topic](payload)
    why = header_ids.stale(result) if header_ids is not None else None
    if why is not None:
        log.warning("ignored %s of %s/%s: %s", parsed.topic, *_names(vehicle), why)
        return None
    return result


def _names(vehicle: VehicleId) -> tuple[str, str]:
    return vehicle.manufacturer, vehicle.serial_number


def _vehicle_of(payload: Any) -> VehicleId:
    return VehicleId(payload["manufacturer"], payload["serialNumber"])
