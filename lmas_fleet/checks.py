"""What a vehicle checks on a message before it acts on it (VDA 5050 6.6.4: a malformed
order is rejected with a `validationError` warning; the vehicle goes on as before).

The vehicle's own reading of the order and instantActions structure of sections 6.6.6 and
6.9, not the schema files: each problem names the field."""

from __future__ import annotations

from itertools import pairwise
from typing import Any

Json = dict[str, Any]


def _typed(obj: Any, key: str, kind: type | tuple[type, ...], where: str) -> list[str]:
    if not isinstance(obj, dict) or key not in obj:
        return [f"{where}.{key}: missing"]
    value = obj[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is int):
        return [f"{where}.{key}: wrong type {type(value).__name__}"]
    return []


def _header(payload: Any, serial: str) -> list[str]:
    problems = [
        p
        for key, kind in (("headerId", int), ("timestamp", str), ("version", str))
        for p in _typed(payload, key, kind, "$")
    ]
    problems += _typed(payload, "serialNumber", str, "$")
    if not problems and payload["serialNumber"] != serial:
        problems.append(f"$.serialNumber: {payload['serialNumber']!r} is not this vehicle")
    return problems


def _action(action: Any, where: str) -> list[str]:
    problems = [
        p
        for key in ("actionId", "actionType", "blockingType")
        for p in _typed(action, key, str, where)
    ]
    if not problems and action["blockingType"] not in ("NONE", "SOFT", "HARD"):
        problems.append(f"{where}.blockingType: not NONE, SOFT or HARD")
    params = action.get("actionParameters", []) if isinstance(action, dict) else []
    if not isinstance(params, list) or any(
        not isinstance(p, dict) or "key" not in p for p in params
    ):
        problems.append(f"{where}.actionParameters: not a list of key/value pairs")
    return problems


def _number(obj: Any, key: str, where: str, positive: bool = False) -> list[str]:
    """An optional number field (a bool is not one); `positive`: more than 0."""
    value = obj.get(key) if isinstance(obj, dict) else None
    if value is None:
        return []
    if not isinstance(value, int | float) or isinstance(value, bool):
        return [f"{where}.{key}: not a number"]
    return [f"{where}.{key}: must be more than 0"] if positive and value <= 0 else []


def _position(node: Json, where: str) -> list[str]:
    position = node.get("nodePosition")
    if position is None:
        return []
    where = f"{where}.nodePosition"
    if not isinstance(position, dict) or "x" not in position or "y" not in position:
        return [f"{where}: x and y are required"]
    return [p for key in ("x", "y", "allowedDeviationXY") for p in _number(position, key, where)]


def _element(obj: Any, where: str, id_key: str) -> list[str]:
    problems = _typed(obj, id_key, str, where) + _typed(obj, "sequenceId", int, where)
    problems += _typed(obj, "released", bool, where) + _typed(obj, "actions", list, where)
    if not problems:
        problems += [
            p for i, a in enumerate(obj["actions"]) for p in _action(a, f"{where}.actions[{i}]")
        ]
    return problems


def order_problems(payload: Any, serial: str) -> list[str]:
    problems = _header(payload, serial) + _typed(payload, "orderId", str, "$")
    problems += _typed(payload, "orderUpdateId", int, "$")
    problems += _typed(payload, "nodes", list, "$") + _typed(payload, "edges", list, "$")
    if problems:
        return problems
    nodes, edges = payload["nodes"], payload["edges"]
    if not nodes:
        return ["$.nodes: an order has at least one node"]
    if len(edges) != len(nodes) - 1:
        return [f"$.edges: {len(edges)} edges for {len(nodes)} nodes (one fewer is required)"]
    problems = [
        p
        for i, n in enumerate(nodes)
        for p in _element(n, f"$.nodes[{i}]", "nodeId") or _position(n, f"$.nodes[{i}]")
    ]
    for i, e in enumerate(edges):
        where = f"$.edges[{i}]"
        found = _element(e, where, "edgeId") + _typed(e, "startNodeId", str, where)
        found += _typed(e, "endNodeId", str, where) + _number(e, "maxSpeed", where, positive=True)
        if (
            not found
            and not problems
            and (e["startNodeId"], e["endNodeId"])
            != (
                nodes[i]["nodeId"],
                nodes[i + 1]["nodeId"],
            )
        ):
            found.append(f"{where}: does not join nodes {i} and {i + 1}")
        problems += found
    return problems or _release_problems(nodes, edges)


def _release_problems(nodes: list[Json], edges: list[Json]) -> list[str]:
    """Section 6.6.1: after an unreleased node or edge nothing released may follow."""
    sequence = [
        x for pair in zip(nodes, [*edges, None], strict=True) for x in pair if x is not None
    ]
    flags = [x["released"] for x in sequence]
    if not flags[0]:
        return ["$.nodes[0].released: the first node must be released"]
    if any(later and not earlier for earlier, later in pairwise(flags)):
        return ["$.nodes: a released node or edge follows an unreleased one"]
    return []


def instant_problems(payload: Any, serial: str) -> list[str]:
    problems = _header(payload, serial) + _typed(payload, "actions", list, "$")
    if problems:
        return problems
    return [p for i, a in enumerate(payload["actions"]) for p in _action(a, f"$.actions[{i}]")]
