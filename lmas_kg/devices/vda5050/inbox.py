"""What master control does with a message a vehicle sent: parse the topic, drop unknown
vehicles, check the schema, read it. Anything wrong is logged with the vehicle and the field
and the message ignored: a bad message never stops the controller."""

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


def receive(
    topic: str, raw: bytes, known: Container[VehicleId], interface: str = INTERFACE
) -> Received | None:
    """The message read, or None (logged) when its topic is not ours, its vehicle unknown,
    it is not JSON, breaks the schema, or its header names another vehicle than its topic."""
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
    return result


def _names(vehicle: VehicleId) -> tuple[str, str]:
    return vehicle.manufacturer, vehicle.serial_number


def _vehicle_of(payload: Any) -> VehicleId:
    return VehicleId(payload["manufacturer"], payload["serialNumber"])
