"""MQTT topics of VDA 5050 (section 6.3):
`<interfaceName>/<majorVersion>/<manufacturer>/<serialNumber>/<topic>`, e.g.
`uagv/v2/LMAS/rt1_1/state`. The interface name is configurable (default `uagv`)."""

from __future__ import annotations

from dataclasses import dataclass

from lmas_kg.devices.vda5050.schema import TOPICS
from lmas_kg.knowledge.json_shape import VDA_NAME

INTERFACE = "uagv"
MAJOR_VERSION = "v2"
MASTER_TOPICS = ("order", "instantActions")  # published by master control
VEHICLE_TOPICS = ("state", "connection", "factsheet", "visualization")  # by the vehicles

# The characters section 6.3 allows in a serial number (and so in any level we build).
_LEVEL = VDA_NAME


@dataclass(frozen=True)
class VehicleId:
    """A vehicle as VDA 5050 names it: manufacturer and serial number."""

    manufacturer: str
    serial_number: str


@dataclass(frozen=True)
class Topic:
    interface: str
    major_version: str
    vehicle: VehicleId
    topic: str


def _level(name: str, value: str) -> str:
    if not _LEVEL.fullmatch(value):
        raise ValueError(f"{name} {value!r}: only A-Z a-z 0-9 _ . : - are allowed (VDA 5050 6.3)")
    return value


def topic_for(vehicle: VehicleId, topic: str, interface: str = INTERFACE) -> str:
    """The topic one vehicle's `topic` messages travel on."""
    if topic not in TOPICS:
        raise ValueError(f"unknown VDA 5050 topic {topic!r}; one of {', '.join(TOPICS)}")
    return "/".join(
        (
            _level("interface name", interface),
            MAJOR_VERSION,
            _level("manufacturer", vehicle.manufacturer),
            _level("serial number", vehicle.serial_number),
            topic,
        )
    )


def fleet_filter(topic: str, interface: str = INTERFACE) -> str:
    """The subscription for one topic of every vehicle, e.g. `uagv/v2/+/+/state`."""
    return f"{_level('interface name', interface)}/{MAJOR_VERSION}/+/+/{topic}"


def parse_topic(text: str, interface: str = INTERFACE) -> Topic | None:
    """The parts of a VDA 5050 topic of our interface and major version; None otherwise."""
    parts = text.split("/")
    if len(parts) != 5 or parts[0] != interface or parts[1] != MAJOR_VERSION:
        return None
    _, major, manufacturer, serial, topic = parts
    if topic not in TOPICS or not (_LEVEL.fullmatch(manufacturer) and _LEVEL.fullmatch(serial)):
        return None
    return Topic(interface, major, VehicleId(manufacturer, serial), topic)
