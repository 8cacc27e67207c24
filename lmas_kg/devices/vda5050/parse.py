"""Reading what the vehicles send: `state`, `connection` and `factsheet`, into small typed
objects. Each parser takes a payload the schema check (`schema.validate`) has passed."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lmas_kg.devices.vda5050.actions import action_types_for
from lmas_kg.devices.vda5050.topics import VehicleId

Json = dict[str, Any]
FINAL_ACTION_STATUSES = frozenset({"FINISHED", "FAILED"})
LOST_CONNECTION = frozenset({"OFFLINE", "CONNECTIONBROKEN"})


def _vehicle(payload: Json) -> VehicleId:
    return VehicleId(payload["manufacturer"], payload["serialNumber"])


@dataclass(frozen=True)
class ActionState:
    action_id: str
    action_type: str | None
    status: str  # WAITING, INITIALIZING, RUNNING, PAUSED, FINISHED, FAILED
    result: str | None


@dataclass(frozen=True)
class VehicleError:
    error_type: str
    level: str  # WARNING or FATAL
    description: str | None
    references: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Position:
    x: float
    y: float
    theta: float
    map_id: str


@dataclass(frozen=True)
class VehicleState:
    """One `state` message: where the vehicle is in its order and what its actions do."""

    vehicle: VehicleId
    header_id: int
    order_id: str
    order_update_id: int
    last_node_id: str
    last_node_sequence_id: int
    driving: bool
    paused: bool
    remaining_nodes: tuple[str, ...]
    remaining_edges: tuple[str, ...]
    actions: tuple[ActionState, ...]
    errors: tuple[VehicleError, ...]
    position: Position | None
    timestamp: str = ""  # the header's, when the vehicle sent it

    @property
    def fatal(self) -> bool:
        """A FATAL error: the vehicle needs a human, a failure of its unit."""
        return any(e.level == "FATAL" for e in self.errors)

    def action_status(self, action_id: str) -> str | None:
        return next((a.status for a in self.actions if a.action_id == action_id), None)


def parse_state(payload: Json) -> VehicleState:
    position = payload.get("agvPosition")
    return VehicleState(
        vehicle=_vehicle(payload),
        header_id=payload["headerId"],
        timestamp=payload["timestamp"],
        order_id=payload["orderId"],
        order_update_id=payload["orderUpdateId"],
        last_node_id=payload["lastNodeId"],
        last_node_sequence_id=payload["lastNodeSequenceId"],
        driving=payload["driving"],
        paused=bool(payload.get("paused", False)),
        remaining_nodes=tuple(n["nodeId"] for n in payload["nodeStates"]),
        remaining_edges=tuple(e["edgeId"] for e in payload["edgeStates"]),
        actions=tuple(
            ActionState(
                a["actionId"], a.get("actionType"), a["actionStatus"], a.get("resultDescription")
            )
            for a in payload["actionStates"]
        ),
        errors=tuple(
            VehicleError(
                e["errorType"],
                e["errorLevel"],
                e.get("errorDescription"),
                tuple(
                    (r["referenceKey"], r["referenceValue"]) for r in e.get("errorReferences", [])
                ),
            )
            for e in payload["errors"]
        ),
        position=None
        if position is None
        else Position(position["x"], position["y"], position["theta"], position["mapId"]),
    )


@dataclass(frozen=True)
class Connection:
    vehicle: VehicleId
    header_id: int
    state: str  # ONLINE, OFFLINE, CONNECTIONBROKEN

    @property
    def lost(self) -> bool:
        """OFFLINE or CONNECTIONBROKEN: the unit is gone, a failure of it."""
        return self.state in LOST_CONNECTION


def parse_connection(payload: Json) -> Connection:
    return Connection(_vehicle(payload), payload["headerId"], payload["connectionState"])


@dataclass(frozen=True)
class Factsheet:
    vehicle: VehicleId
    series_name: str
    speed_max_m_s: float
    actions: dict[str, frozenset[str]]  # action type -> its scopes (INSTANT, NODE, EDGE)


def parse_factsheet(payload: Json) -> Factsheet:
    features = payload["protocolFeatures"]
    return Factsheet(
        vehicle=_vehicle(payload),
        series_name=payload["typeSpecification"]["seriesName"],
        speed_max_m_s=float(payload["physicalParameters"]["speedMax"]),
        actions={a["actionType"]: frozenset(a["actionScopes"]) for a in features["agvActions"]},
    )


def check_factsheet(factsheet: Factsheet, kind: str, speed_m_s: float) -> list[str]:
    """What the vehicle lacks to serve as a unit of `kind` moving at `speed_m_s`: each of the
    node actions that kind needs, and a top speed at least the case's. Empty when it fits."""
    problems = [
        f"{factsheet.vehicle.serial_number}: no node action {t!r} in its factsheet"
        for t in action_types_for(kind)
        if "NODE" not in factsheet.actions.get(t, frozenset())
    ]
    if factsheet.speed_max_m_s < speed_m_s:
        problems.append(
            f"{factsheet.vehicle.serial_number}: speedMax {factsheet.speed_max_m_s} m/s is below "
            f"the case's {speed_m_s} m/s"
        )
    return problems
