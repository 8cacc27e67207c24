"""One simulated vehicle: it follows VDA 5050 orders node by node at its unit's speed, runs
the node actions for their duration, obeys instant actions and reports its `state`.

All of it runs on one asyncio loop: messages arrive through `on_message` (handed over
from the MQTT thread), the order is driven by `run`. Simplifications, all allowed by the
specification: node actions run one after the other whatever their blocking type; a
cancelled order ends at the next node (section 6.8.2, cancelOrder RUNNING).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
from collections.abc import Callable
from typing import Any

from lmas_fleet import checks, protocol
from lmas_fleet.case_files import FleetCase, UnitSpec
from lmas_fleet.protocol import Headers, Json
from lmas_fleet.timing import Clock, Noise

log = logging.getLogger(__name__)
Publish = Callable[[str, Json, int, bool], None]
TICK_S = 0.05  # real seconds between position updates while driving or acting
REACH_M = 0.5  # how near the first node of an order must be when it gives no deviation
OPEN = frozenset({"WAITING", "INITIALIZING", "RUNNING", "PAUSED"})


class Vehicle:
    def __init__(
        self, unit: UnitSpec, case: FleetCase, clock: Clock, noise: Noise, publish: Publish
    ) -> None:
        self.unit, self.case, self.clock, self.noise = unit, case, clock, noise
        self.headers = Headers(unit)
        self._publish = publish
        self.order_id, self.order_update_id = "", 0
        self.last_node_id, self.last_sequence_id = "", 0
        self.nodes: list[Json] = []  # what is left of the order, in driving order
        self.edges: list[Json] = []
        self.actions: dict[str, Json] = {}  # actionId -> actionState
        self._instant_ids: set[str] = set()
        self.errors: list[Json] = []
        self.x, self.y = unit.start
        self.theta = 0.0
        self.driving = self.paused = self.failed = self.stopped = False
        self._cancel: Json | None = None  # the cancelOrder action being carried out
        self._busy = False
        self._work = asyncio.Event()
        self._wake = asyncio.Event()
        self.supported = protocol.node_actions(unit.kind)

    # -- reporting --------------------------------------------------------------------
    def send(self, name: str, payload: Json, qos: int = 0, retain: bool = False) -> None:
        if not self.stopped:
            self._publish(name, payload, qos, retain)

    def state(self) -> Json:
        return self.headers.header("state") | {
            "orderId": self.order_id,
            "orderUpdateId": self.order_update_id,
            "lastNodeId": self.last_node_id,
            "lastNodeSequenceId": self.last_sequence_id,
            "nodeStates": [_node_state(n) for n in self.nodes],
            "edgeStates": [
                {k: e[k] for k in ("edgeId", "sequenceId", "released")} for e in self.edges
            ],
            "driving": self.driving,
            "paused": self.paused,
            "agvPosition": {
                "x": self.x,
                "y": self.y,
                "theta": self.theta,
                "mapId": self.case.map_id,
                "positionInitialized": True,
            },
            "actionStates": list(self.actions.values()),
            "batteryState": {"batteryCharge": 100.0, "charging": False},
            "operatingMode": "AUTOMATIC",
            "errors": self.errors,
            "safetyState": {"eStop": "NONE", "fieldViolation": False},
        }

    def report(self) -> None:
        self.send("state", self.state())

    def announce(self) -> None:
        """On (re)connecting: `connection` ONLINE and the factsheet (both retained, 6.14 and
        6.15), then the state."""
        self.send("connection", protocol.connection(self.headers, "ONLINE"), 1, True)
        self.send("factsheet", protocol.factsheet(self.headers), 0, True)
        self.report()

    def _set(self, action_id: str, status: str, result: str | None = None) -> None:
        self.actions[action_id]["actionStatus"] = status
        if result is not None:
            self.actions[action_id]["resultDescription"] = result
        self.report()

    def _warn(self, kind: str, description: str, **references: str) -> None:
        log.warning("%s: %s", self.unit.serial_number, description)
        self.errors.append(protocol.error(kind, "WARNING", description, **references))
        self.report()

    # -- messages ---------------------------------------------------------------------
    def on_message(self, name: str, raw: bytes) -> None:
        """A message on our `order` or `instantActions` topic; a bad one is reported as a
        warning and otherwise ignored."""
        if self.stopped:
            return
        try:
            payload: Any = json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            self._warn("validationError", f"{name}: not JSON ({error})", topic=name)
            return
        check = checks.order_problems if name == "order" else checks.instant_problems
        problems = check(payload, self.unit.serial_number)
        if problems:
            self._warn("validationError", f"{name}: {'; '.join(problems)}", topic=name)
        elif name == "order":
            self._on_order(payload)
        else:
            for action in payload["actions"]:
                self._instant(action)

    def _on_order(self, order: Json) -> None:
        if self.failed:
            self._warn("orderError", "a FATAL error stands: no order is accepted")
            return
        unsupported = [
            a["actionType"] for n in order["nodes"] for a in n["actions"]
            if a["actionType"] not in self.supported
        ]  # fmt: skip
        if unsupported or any(e["actions"] for e in order["edges"]):
            what = ", ".join(unsupported) or "edge actions"
            self._warn("orderError", f"order {order['orderId']}: cannot perform {what}")
        elif order["orderId"] == self.order_id:
            self._update(order)
        elif self._has_base() or self._running():
            self._warn("orderError", f"order {order['orderId']}: still busy with {self.order_id}")
        elif not self._reachable(order["nodes"][0]):
            self._warn("noRouteError", f"order {order['orderId']}: its first node is not here")
        else:
            self.order_id, self.order_update_id = order["orderId"], order["orderUpdateId"]
            self.actions = {  # section 6.10.6: only running instant actions stay
                k: v
                for k, v in self.actions.items()
                if k in self._instant_ids and v["actionStatus"] in OPEN
            }
            self.errors = [e for e in self.errors if e["errorLevel"] == "FATAL"]
            self._take(order["nodes"], order["edges"])

    def _update(self, order: Json) -> None:
        """An order update (section 6.6.2): it starts at the end of our base."""
        update_id = order["orderUpdateId"]
        if update_id <= self.order_update_id:
            if update_id < self.order_update_id:
                self._warn("orderUpdateError", f"order update {update_id} is older than ours")
            return
        base = [n for n in self.nodes if n["released"]]
        end = (base[-1]["nodeId"], base[-1]["sequenceId"]) if base else None
        end = end or (self.last_node_id, self.last_sequence_id)
        first = order["nodes"][0]
        if (first["nodeId"], first["sequenceId"]) != end:
            self._warn("orderUpdateError", f"order update {update_id} does not start at {end[0]}")
            return
        self.order_update_id = update_id
        self.nodes = [n for n in self.nodes if n["released"]][:-1] if base else []
        self.edges = [e for e in self.edges if e["released"]]
        self._take(order["nodes"] if base else order["nodes"][1:], order["edges"])

    def _take(self, nodes: list[Json], edges: list[Json]) -> None:
        self.nodes += nodes
        self.edges += edges
        wanted = {a["actionId"] for n in self.nodes for a in n["actions"]}
        self.actions = {
            k: v
            for k, v in self.actions.items()
            if k in wanted or v["actionStatus"] != "WAITING" or k in self._instant_ids
        }
        for node in nodes:
            for a in node["actions"]:
                self.actions.setdefault(
                    a["actionId"],
                    {
                        "actionId": a["actionId"],
                        "actionType": a["actionType"],
                        "actionStatus": "WAITING",
                    },
                )
        self.report()
        self._work.set()

    def _instant(self, action: Json) -> None:
        action_id, kind = action["actionId"], action["actionType"]
        self._instant_ids.add(action_id)
        self.actions[action_id] = {
            "actionId": action_id,
            "actionType": kind,
            "actionStatus": "RUNNING",
        }
        if kind == "startPause" or kind == "stopPause":
            self._pause(kind == "startPause")
            self._set(action_id, "FINISHED")
        elif kind == "cancelOrder":
            self._start_cancel(action)
        elif kind == "stateRequest":
            self._set(action_id, "FINISHED")
        elif kind == "factsheetRequest":
            self.send("factsheet", protocol.factsheet(self.headers), retain=True)
            self._set(action_id, "FINISHED")
        else:
            self.actions[action_id]["actionStatus"] = "FAILED"
            self._warn(
                "actionError", f"instant action {kind!r} is not supported", actionId=action_id
            )

    def _pause(self, on: bool) -> None:
        self.paused = on
        for state in self.actions.values():
            mine = state["actionId"] not in self._instant_ids
            if mine and state["actionStatus"] == ("RUNNING" if on else "PAUSED"):
                state["actionStatus"] = "PAUSED" if on else "RUNNING"
        self.driving = False if on else self.driving
        self._wake.set()

    def _start_cancel(self, action: Json) -> None:
        if not (self.nodes or self._running()):
            self.actions[action["actionId"]]["actionStatus"] = "FAILED"
            self._warn(
                "noOrderToCancel", "cancelOrder without an order", actionId=action["actionId"]
            )
            return
        self._cancel = action
        self._wake.set()
        if self._busy:
            self.report()
        else:
            self._end_cancel()

    def _end_cancel(self) -> None:
        assert self._cancel is not None
        self.nodes, self.edges = [], []
        for state in self.actions.values():
            if state["actionStatus"] in OPEN and state["actionId"] != self._cancel["actionId"]:
                state["actionStatus"] = "FAILED"
        self.driving = False
        self._set(self._cancel["actionId"], "FINISHED")
        self._cancel = None

    # -- failures ---------------------------------------------------------------------
    def fail(self, description: str) -> None:
        """A FATAL error: the vehicle stops where it is and needs a human."""
        self.failed = True
        self.driving = False
        self.errors.append(protocol.error("lmas:unitFailure", "FATAL", description))
        self._wake.set()
        self.report()

    def stop(self) -> None:
        self.stopped = True
        self._wake.set()
        self._work.set()

    # -- driving ----------------------------------------------------------------------
    def _has_base(self) -> bool:
        return any(n["released"] for n in self.nodes)

    def _running(self) -> bool:
        """An action of the order (not an instant one) under way."""
        return any(
            s["actionStatus"] in OPEN - {"WAITING"} and k not in self._instant_ids
            for k, s in self.actions.items()
        )

    def _reachable(self, node: Json) -> bool:
        position = node.get("nodePosition")
        if not isinstance(position, dict) or "x" not in position or "y" not in position:
            return True
        reach = float(position.get("allowedDeviationXY") or REACH_M)
        return math.hypot(position["x"] - self.x, position["y"] - self.y) <= reach

    async def run(self) -> None:
        while not self.stopped:
            await self._work.wait()
            self._work.clear()
            self._busy = True
            try:
                await self._follow()
            except Exception:  # a bug of ours must not leave a vehicle silently stuck
                log.exception("%s: the simulator failed", self.unit.serial_number)
                self.fail("internal error of the simulator")
            finally:
                self._busy = False

    async def _follow(self) -> None:
        while self.nodes and self.nodes[0]["released"] and not self._halted():
            if self._cancel is not None:
                break
            node = self.nodes[0]
            if self.edges and self.edges[0]["sequenceId"] < node["sequenceId"]:
                if not await self._drive(self.edges[0], node):
                    return
                self.edges.pop(0)
            self.nodes.pop(0)
            self.last_node_id, self.last_sequence_id = node["nodeId"], node["sequenceId"]
            self.driving = bool(self.edges and self.edges[0]["released"] and not node["actions"])
            self.report()
            if self._cancel is None:
                for action in node["actions"]:
                    if not await self._act(action):
                        break
        if self._cancel is not None and not self._halted():
            self._end_cancel()
        elif self.driving:
            self.driving = False
            self.report()

    def _halted(self) -> bool:
        return self.failed or self.stopped

    async def _drive(self, edge: Json, node: Json) -> bool:
        position = node.get("nodePosition") or {"x": self.x, "y": self.y}
        x0, y0, x1, y1 = self.x, self.y, float(position["x"]), float(position["y"])
        length = math.hypot(x1 - x0, y1 - y0)
        speed = min(self.unit.speed_m_s, float(edge.get("maxSpeed") or math.inf))
        if length > 0:
            self.theta = math.atan2(y1 - y0, x1 - x0)

        def move(fraction: float) -> None:
            self.x, self.y = x0 + (x1 - x0) * fraction, y0 + (y1 - y0) * fraction

        if not self.driving:
            self.driving = True
            self.report()
        return await self._elapse(length / speed * self.noise.factor(), move, cancellable=False)

    async def _act(self, action: Json) -> bool:
        action_id = action["actionId"]
        self._set(action_id, "INITIALIZING")
        self._set(action_id, "PAUSED" if self.paused else "RUNNING")
        done = await self._elapse(self._duration(action) * self.noise.factor(), None, True)
        self._set(action_id, "FINISHED" if done else "FAILED")
        return done

    def _duration(self, action: Json) -> float:
        """`duration_s` if the action gives it, else the case's setup or processing time."""
        params = {p["key"]: p.get("value") for p in action.get("actionParameters", [])}
        given = params.get("duration_s")
        if isinstance(given, int | float) and not isinstance(given, bool) and given >= 0:
            return float(given)
        station_type = str(params.get("station_type", ""))
        if action["actionType"] == "lmas:setup":
            return self.case.setup_s.get(station_type, 0.0)
        if action["actionType"] == "lmas:process":
            key = (station_type, str(params.get("operation_type", "")))
            return self.case.processing_s.get(key, 0.0)
        return 0.0

    async def _elapse(
        self, sim_s: float, progress: Callable[[float], None] | None, cancellable: bool
    ) -> bool:
        """Let `sim_s` simulated seconds pass, not counting paused time; False when a
        failure (or, if `cancellable`, a cancel) cut it short."""
        loop = asyncio.get_running_loop()
        done = 0.0
        while done < sim_s:
            if self._halted() or (cancellable and self._cancel is not None):
                return False
            if self.paused:
                self._wake.clear()
                await self._wake.wait()
                if not self.paused and progress is not None:
                    self.driving = True
                    self.report()
                continue
            start = loop.time()
            await asyncio.sleep(min(TICK_S, (sim_s - done) / self.clock.speed))
            if self.paused:  # paused meanwhile: that tick does not count, nothing moved
                continue
            done += (loop.time() - start) * self.clock.speed
            if progress is not None:
                progress(min(1.0, done / sim_s))
        return not self._halted()


def _node_state(node: Json) -> Json:
    out = {k: node[k] for k in ("nodeId", "sequenceId", "released")}
    if isinstance(node.get("nodePosition"), dict):
        out["nodePosition"] = node["nodePosition"]
    return out
