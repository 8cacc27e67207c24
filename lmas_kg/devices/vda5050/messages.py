"""Building the messages master control sends: the header, `order` and `instantActions`.

Timestamps are UTC ISO 8601 with milliseconds (`2026-12-22T04:18:18.123Z`); the header id
counts per topic and per vehicle, from 0 (section 6.4).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from lmas_kg.devices.vda5050.actions import ACTION_TYPES
from lmas_kg.devices.vda5050.topics import VehicleId

VERSION = "2.1.0"
Json = dict[str, Any]
ParameterValue = str | float | int | bool


def timestamp(moment: datetime | None = None) -> str:
    moment = (moment or datetime.now(UTC)).astimezone(UTC)
    return moment.strftime("%Y-%m-%dT%H:%M:%S.") + f"{moment.microsecond // 1000:03d}Z"


@dataclass
class Headers:
    """The header of every message to one vehicle, its id counted per topic."""

    vehicle: VehicleId
    _next: dict[str, int] = field(default_factory=dict)

    def header(self, topic: str) -> Json:
        header_id = self._next.get(topic, 0)
        self._next[topic] = header_id + 1
        return {
            "headerId": header_id,
            "timestamp": timestamp(),
            "version": VERSION,
            "manufacturer": self.vehicle.manufacturer,
            "serialNumber": self.vehicle.serial_number,
        }


def action(
    action_type: str,
    action_id: str,
    parameters: Mapping[str, ParameterValue] | None = None,
    blocking: str | None = None,
) -> Json:
    """One action; its blocking type is ours for our action types, else given or `NONE`."""
    known = ACTION_TYPES.get(action_type)
    out: Json = {
        "actionType": action_type,
        "actionId": action_id,
        "blockingType": blocking or (known.blocking if known else "NONE"),
    }
    if parameters:
        out["actionParameters"] = [{"key": k, "value": v} for k, v in parameters.items()]
    return out


@dataclass(frozen=True)
class RouteNode:
    """A node of an order's route: its id, position (metres) and the actions there."""

    node_id: str
    x: float
    y: float
    map_id: str
    actions: tuple[Json, ...] = ()


@dataclass(frozen=True)
class RouteEdge:
    edge_id: str
    start: str
    end: str
    length_m: float
    actions: tuple[Json, ...] = ()


def order(
    headers: Headers,
    order_id: str,
    order_update_id: int,
    nodes: Sequence[RouteNode],
    edges: Sequence[RouteEdge],
    released: int | None = None,
    first_sequence_id: int = 0,
) -> Json:
    """An `order` (or order update): nodes and edges in driving order, sequence ids 0, 1, 2 …
    alternating node, edge, node (from `first_sequence_id`, for an update the base's last
    node's). The first `released` nodes and the edges between them are the base; the rest
    is the horizon (default: all released)."""
    if len(edges) != len(nodes) - 1:
        raise ValueError(f"an order has one edge fewer than nodes: {len(nodes)}, {len(edges)}")
    base = len(nodes) if released is None else released
    return headers.header("order") | {
        "orderId": order_id,
        "orderUpdateId": order_update_id,
        "nodes": [_node(n, first_sequence_id + 2 * i, i < base) for i, n in enumerate(nodes)],
        "edges": [
            _edge(e, first_sequence_id + 2 * i + 1, i + 1 < base) for i, e in enumerate(edges)
        ],
    }


def _node(node: RouteNode, sequence_id: int, released: bool) -> Json:
    return {
        "nodeId": node.node_id,
        "sequenceId": sequence_id,
        "released": released,
        "nodePosition": {"x": node.x, "y": node.y, "mapId": node.map_id},
        "actions": list(node.actions),
    }


def _edge(edge: RouteEdge, sequence_id: int, released: bool) -> Json:
    return {
        "edgeId": edge.edge_id,
        "sequenceId": sequence_id,
        "released": released,
        "startNodeId": edge.start,
        "endNodeId": edge.end,
        "length": edge.length_m,
        "actions": list(edge.actions),
    }


def instant_actions(headers: Headers, actions: Sequence[Json]) -> Json:
    """`instantActions`: e.g. `[action(START_PAUSE, "pause-1")]`."""
    return headers.header("instantActions") | {"actions": list(actions)}
