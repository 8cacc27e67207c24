"""The vehicle side's own message code (VDA 5050 2.1.0, sections 6.3, 6.4, 6.10, 6.14,
6.15): topics, headers, and the `state`, `connection` and `factsheet` payloads."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from lmas_fleet.case_files import UnitSpec

VERSION = "2.1.0"
Json = dict[str, Any]

# The actions these vehicles perform (the master's names, docs/devices.md): node actions by
# kind, with their parameters, and the predefined instant actions (section 6.8.1).
UNIT_ACTIONS: dict[str, tuple[str, ...]] = {
    "lmas:setup": ("station", "station_type"),
    "lmas:process": ("station", "station_type", "operation", "operation_type", "subassembly"),
    "lmas:dissolve": ("station",),
}
TRANSPORTER_ACTIONS: dict[str, tuple[str, ...]] = {
    "pick": ("loadId", "stationName"),
    "drop": ("loadId", "stationName"),
}
INSTANT_ACTIONS = ("startPause", "stopPause", "cancelOrder", "stateRequest", "factsheetRequest")


def node_actions(kind: str) -> dict[str, tuple[str, ...]]:
    return TRANSPORTER_ACTIONS if kind == "transporter" else UNIT_ACTIONS


def timestamp() -> str:
    now = datetime.now(UTC)
    return now.strftime("%Y-%m-%dT%H:%M:%S.") + f"{now.microsecond // 1000:03d}Z"


def topic(interface: str, unit: UnitSpec, name: str) -> str:
    """`<interfaceName>/v2/<manufacturer>/<serialNumber>/<topic>` (section 6.3)."""
    return f"{interface}/v2/{unit.manufacturer}/{unit.serial_number}/{name}"


@dataclass
class Headers:
    unit: UnitSpec
    _next: dict[str, int] = field(default_factory=dict)

    def header(self, name: str) -> Json:
        """The header of the next message on topic `name`: its id counts per topic."""
        header_id = self._next.get(name, 0)
        self._next[name] = header_id + 1
        return {
            "headerId": header_id,
            "timestamp": timestamp(),
            "version": VERSION,
            "manufacturer": self.unit.manufacturer,
            "serialNumber": self.unit.serial_number,
        }


def connection(headers: Headers, state: str) -> Json:
    return headers.header("connection") | {"connectionState": state}


def error(kind: str, level: str, description: str, **references: str) -> Json:
    out: Json = {"errorType": kind, "errorLevel": level, "errorDescription": description}
    if references:
        out["errorReferences"] = [
            {"referenceKey": k, "referenceValue": v} for k, v in references.items()
        ]
    return out


def _action_feature(action_type: str, parameters: tuple[str, ...], scope: str) -> Json:
    params = [{"key": p, "valueDataType": "STRING", "isOptional": False} for p in parameters]
    if scope == "NODE":
        params.append({"key": "duration_s", "valueDataType": "NUMBER", "isOptional": True})
    return {"actionType": action_type, "actionScopes": [scope], "actionParameters": params}


def factsheet(headers: Headers) -> Json:
    """The vehicle's factsheet (section 6.15): its type as series name, the case's speed as
    top speed, the actions it performs. The case gives no size or mass: those are nominal."""
    unit = headers.unit
    actions = [_action_feature(t, p, "NODE") for t, p in node_actions(unit.kind).items()]
    actions += [_action_feature(t, (), "INSTANT") for t in INSTANT_ACTIONS]
    return headers.header("factsheet") | {
        "typeSpecification": {
            "seriesName": unit.equipment_type,
            "seriesDescription": f"simulated {unit.kind} (lmas_fleet)",
            "agvKinematic": "OMNI",
            "agvClass": "CARRIER",
            "maxLoadMass": 0.0,
            "localizationTypes": ["GRID"],
            "navigationTypes": ["AUTONOMOUS"],
        },
        "physicalParameters": {
            "speedMin": 0.0,
            "speedMax": unit.speed_m_s,
            "accelerationMax": 1.0,
            "decelerationMax": 1.0,
            "heightMax": 1.0,
            "width": 1.0,
            "length": 1.0,
        },
        "protocolLimits": {
            "maxStringLens": {},
            "maxArrayLens": {},
            "timing": {"minOrderInterval": 0.0, "minStateInterval": 0.0},
        },
        "protocolFeatures": {"optionalParameters": [], "agvActions": actions},
        "agvGeometry": {},
        "loadSpecification": {},
    }
