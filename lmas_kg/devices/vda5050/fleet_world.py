"""The holons' device port over VDA 5050: each command becomes orders and instant actions
for the vehicles, each vehicle's `state` the bus event the simulation would publish.

- a unit's move, a transporter's empty trip: an `order` along the floor map's route;
- a transport: the transporter's order from the pick-up (`pick`) to the drop cell (`drop`);
- setup, each operation, dissolving: a one-node order at the unit's cell carrying the node
  action (`lmas:setup`, `lmas:process`, `lmas:dissolve`) with the station, operation and
  sub-assembly and the planned `duration_s`, sent to every unit of the station; it is done
  when all of them report it FINISHED;
- holding and releasing an operation: `startPause` / `stopPause` to the station's units;
  a stopped setup: `cancelOrder`.

A vehicle takes one order at a time, so each unit's orders wait in a queue and go out when
the previous one is done. MQTT delivers on its network thread; messages wait in the
fleet's inbox until the execution's thread takes them: a pump on the execution's clock
waits for them (never past the clock's next event) and stamps each with the simulated time
of its arrival, so the holons' guarded updates run on their own thread as they do with the
simulation. A vehicle's FATAL error, a FAILED action, or its connection OFFLINE or
CONNECTIONBROKEN is a unit failure: recorded in `failures` and handed to `on_failure`.

A lost broker connection loses what was said meanwhile (QoS 0). Once master control is
connected again, and whenever a vehicle announces itself ONLINE during the run, it sends
that vehicle a `stateRequest`; the answer (the state listing that request's actionId)
tells what happened meanwhile, and an order the vehicle never got is sent again, so
nothing is lost or done twice. A state listing an actionId master control never sent is
logged and that action state ignored.
"""

from __future__ import annotations

import logging
import math
import queue
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import datetime
from functools import partial
from typing import Any, Protocol

from lmas_kg.devices.mqtt import MqttClient, MqttSettings
from lmas_kg.devices.vda5050 import actions as act
from lmas_kg.devices.vda5050 import messages
from lmas_kg.devices.vda5050.floor_map import FloorMap
from lmas_kg.devices.vda5050.identity import MANUFACTURER, vehicle_ids
from lmas_kg.devices.vda5050.inbox import Received
from lmas_kg.devices.vda5050.master import MasterLink
from lmas_kg.devices.vda5050.parse import Connection, Factsheet, VehicleState, check_factsheet
from lmas_kg.devices.vda5050.topics import INTERFACE
from lmas_kg.holons.bus import (
    EmptyTravelDone,
    MoveArrived,
    SetupDone,
    TransportDone,
)
from lmas_kg.holons.floor_account import EmptyTrip, FloorAccount, StationRecord, cell_of
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case, Cell
from lmas_kg.knowledge.query_files import local_id
from lmas_kg.planning.schedule import Schedule

log = logging.getLogger(__name__)
WAIT_S = 0.25  # real seconds the pump waits at most before it lets the clock look again
WILL_GRACE_S = 0.5  # real seconds a CONNECTIONBROKEN waits: is the broker going down?
SILENCE_S = 60.0  # real seconds without a message while orders are open: the fleet is gone


class DeviceError(RuntimeError):
    """The fleet did not do what was asked (no answer, a refused order)."""


@dataclass(frozen=True)
class LinkChange:
    """Queued in the inbox when master control's broker connection was lost or came back."""

    up: bool


class PacedClock(Protocol):
    """What the adapter needs of the execution's clock (lmas_kg.simulation.clock.Clock)."""

    now: float
    speed: float | None

    def at(self, t: float, fn: Callable[..., Any], *args: Any) -> Any: ...
    def next_time(self) -> float | None: ...


class VdaFleet:
    """Master control's connection to the case's vehicles: one MQTT client, `MasterLink`
    (every message schema-checked both ways), and what the vehicles send queued in `inbox`
    for the execution's thread."""

    def __init__(
        self,
        case: Case,
        settings: MqttSettings,
        manufacturer: str = MANUFACTURER,
        interface: str = INTERFACE,
    ) -> None:
        self.case = case
        self.ids = vehicle_ids(case, manufacturer)  # unit id -> vehicle
        self.unit_of = {v: u for u, v in self.ids.items()}
        self.headers = {u: messages.Headers(v) for u, v in self.ids.items()}
        self.inbox: queue.Queue[Received | LinkChange] = queue.Queue()
        self.sent_actions: dict[str, set[str]] = {u: set() for u in self.ids}  # unit id -> ids
        self.client = MqttClient(settings)
        self.client.on_reconnect = lambda: self.inbox.put(LinkChange(up=True))
        self.client.on_disconnect = lambda: self.inbox.put(LinkChange(up=False))
        self.link = MasterLink(self.client, frozenset(self.ids.values()), self.inbox.put, interface)

    def connect(self, timeout_s: float = 30.0) -> None:
        """Connect, listen, and wait until every vehicle has told its state and a factsheet
        fitting its unit's type (ConnectionError naming those missing, ValueError naming
        what a factsheet lacks)."""
        self.client.connect()
        _no_delay(self.client)
        self.link.listen()
        for unit in self.ids:
            self.instant(unit, [messages.action(act.STATE_REQUEST, f"hello-{unit}")])
        heard: set[str] = set()
        sheets: dict[str, Factsheet] = {}
        deadline = time.monotonic() + timeout_s
        while len(heard) < len(self.ids) or len(sheets) < len(self.ids):
            try:
                message = self.inbox.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                missing = sorted(set(self.ids) - (heard & set(sheets)))
                raise ConnectionError(
                    f"no state or factsheet from {', '.join(missing)} in {timeout_s:g} s"
                ) from None
            if isinstance(message, LinkChange):
                continue
            unit = self.unit_of[message.vehicle]
            if isinstance(message, VehicleState):
                heard.add(unit)
            elif isinstance(message, Factsheet):
                sheets[unit] = message
        self._check_factsheets(sheets)

    def _check_factsheets(self, sheets: dict[str, Factsheet]) -> None:
        types = {t.id: t for t in self.case.equipment_types}
        problems = [
            p
            for u in self.case.equipment
            for p in check_factsheet(
                sheets[u.id], types[u.equipment_type].kind, types[u.equipment_type].speed_m_s
            )
        ]
        if problems:
            raise ValueError("the fleet does not fit the case: " + "; ".join(problems))

    def order(self, unit: str, payload: messages.Json) -> None:
        self.link.send(self.ids[unit], "order", payload)
        steps = payload["nodes"] + payload["edges"]
        self.sent_actions[unit].update(a["actionId"] for x in steps for a in x["actions"])

    def instant(self, unit: str, actions: list[messages.Json]) -> None:
        payload = messages.instant_actions(self.headers[unit], actions)
        self.link.send(self.ids[unit], "instantActions", payload)
        self.sent_actions[unit].update(a["actionId"] for a in actions)

    def close(self) -> None:
        self.client.close()


def _no_delay(client: MqttClient) -> None:
    """Small messages out at once: paho leaves Nagle's algorithm on, which holds a message
    sent within a round trip of the previous one until the broker's delayed ACK (~40 ms on
    Linux), e.g. the second of a station's orders: 4 simulated seconds at 100x."""
    sock = client._client.socket()  # paho has no option for it
    if isinstance(sock, socket.socket):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


@dataclass
class Job:
    """One order for one unit: where it drives, the actions at its start and end, what to
    do once the vehicle reports it done, and its nominal duration (the drift's yardstick)."""

    unit: str  # unit IRI
    kind: str
    to_cell: Cell | None  # None: it stays where it is
    start_actions: list[messages.Json]
    end_actions: list[messages.Json]
    done: Callable[[], None]
    action_s: float = 0.0
    order_id: str = ""
    last_seq: int = 0
    sent_at: float = 0.0
    nominal_s: float = 0.0
    cancelled: bool = False
    shared: bool = False  # one unit's part of its station's setup, operation or dissolving
    route: tuple[list[messages.RouteNode], list[messages.RouteEdge]] = field(
        default_factory=lambda: ([], [])
    )

    @property
    def action_ids(self) -> list[str]:
        return [a["actionId"] for a in self.start_actions + self.end_actions]


@dataclass
class Overrun:
    """How much longer than nominal an order took on the execution's clock."""

    kind: str
    unit: str
    nominal_s: float
    observed_s: float

    @property
    def extra_s(self) -> float:
        return self.observed_s - self.nominal_s


@dataclass
class UnitFailure:
    unit: str  # unit IRI
    at_s: float
    why: str


@dataclass
class _Group:
    """Done when each of `left` units reported its part done."""

    left: int
    then: Callable[[], None]

    def one_done(self) -> None:
        self.left -= 1
        if self.left == 0:
            self.then()


class FleetWorld(FloorAccount):
    def __init__(self, clock: PacedClock, case: Case, fleet: VdaFleet, plan: Schedule) -> None:
        super().__init__(case)
        if not clock.speed:
            raise ValueError("the fleet runs in real time: give the execution a speed")
        self.clock, self.fleet = clock, fleet
        self.speed: float = clock.speed
        self.floor = FloorMap(case.shop_floor)
        self.station_type = {s.id: s.station_type for s in plan.stations}
        self.operation_type = {o.id: o.operation_type for o in plan.operations}
        self.cell = {ns.instance_iri("equipment", u.id): u.location for u in case.equipment}
        self.queues: dict[str, list[Job]] = {}
        self.halted: set[str] = set()
        self.failures: list[UnitFailure] = []
        self.overruns: list[Overrun] = []
        self.delivery_s: list[float] = []  # real s from an order's last state to its event
        self._resync: dict[str, tuple[str, str]] = {}  # unit -> (stateRequest id, order open)
        self._broken: dict[str, float] = {}  # unit -> real time its CONNECTIONBROKEN came
        self._unknown: set[str] = set()  # action ids already logged as unknown
        self._orders = 0
        self._armed = False
        self._heard = time.monotonic()
        self._anchor: tuple[float, float] | None = None  # (real, simulated) time

    @property
    def now(self) -> float:
        return self.clock.now

    # -- orders out ------------------------------------------------------------

    def _queue(self, job: Job) -> None:
        if job.unit in self.halted:
            return
        jobs = self.queues.setdefault(job.unit, [])
        jobs.append(job)
        if len(jobs) == 1:
            self._send(job)
        self._arm()

    def _send(self, job: Job) -> None:
        self._orders += 1
        job.order_id = f"{job.kind}-{self._orders}"
        for i, a in enumerate(job.start_actions + job.end_actions):
            a["actionId"] = f"{job.order_id}-{i}"
        here = self.cell[job.unit]
        there = job.to_cell or here
        nodes, edges = self.floor.move(here, there, job.end_actions)
        if job.start_actions:
            first = nodes[0]
            nodes[0] = replace(first, actions=tuple(job.start_actions) + first.actions)
        job.last_seq = 2 * (len(nodes) - 1)
        job.sent_at = self.now
        travel = sum(e.length_m for e in edges) / self.speed_of(job.unit)
        job.nominal_s = travel + job.action_s
        job.route = (nodes, edges)
        self._publish_order(job)

    def _publish_order(self, job: Job) -> None:
        unit = local_id(job.unit)
        headers = self.fleet.headers[unit]
        self.fleet.order(unit, messages.order(headers, job.order_id, 0, *job.route))

    def _action(self, kind: str, duration_s: float | None = None, **params: str) -> messages.Json:
        values: dict[str, messages.ParameterValue] = dict(params)
        if duration_s is not None:
            values["duration_s"] = round(max(0.0, duration_s), 6)
        return messages.action(kind, "", values)

    def _members(self, station: str) -> list[str]:
        rec = self.stations.get(station)
        members = rec.members if rec is not None and rec.members else []
        return list(dict.fromkeys(members or self.local.stations[station].members))

    def _on_members(
        self,
        station: str,
        kind: str,
        action: Callable[[], messages.Json],
        s: float,
        then: Callable[[], None],
    ) -> None:
        members = [u for u in self._members(station) if u not in self.halted]
        group = _Group(len(members), then)
        for unit in members:
            self._queue(Job(unit, kind, None, [], [action()], group.one_done, s, shared=True))
        if not members:
            then()

    # -- the commands of the device port -----------------------------------------

    def process(self, op: str) -> None:
        o = self.local.ops[op]
        self.where[o.sub] = o.cell
        st = self.local.stations[o.station]
        duration = max(0.0, o.end - o.start)
        self.running[op] = (None, self.now + duration)

        def action() -> messages.Json:
            return self._action(
                act.PROCESS, duration, station=st.id, station_type=self.station_type.get(st.id, ""),
                operation=o.id, operation_type=self.operation_type.get(o.id, ""),
                subassembly=local_id(o.sub),
            )  # fmt: skip

        self._on_members(o.station, "process", action, duration, lambda: self._processed(op))

    def hold(self, op: str) -> bool:
        if op not in self.running:
            return False
        _, end = self.running.pop(op)
        self.held[op] = max(0.0, end - self.now)
        self._instant_to(self.local.ops[op].station, act.START_PAUSE)
        return True

    def release(self, op: str) -> bool:
        if op not in self.held:
            return False
        self.running[op] = (None, self.now + self.held.pop(op))
        self._instant_to(self.local.ops[op].station, act.STOP_PAUSE)
        return True

    def _instant_to(self, station: str, kind: str) -> None:
        self._orders += 1
        for unit in self._members(station):
            if unit not in self.halted:
                self.fleet.instant(
                    local_id(unit), [messages.action(kind, f"{kind}-{self._orders}")]
                )

    def setup(self, station: str) -> None:
        rec = self.stations.setdefault(station, StationRecord())
        rec.setup_start = self.now
        self._set_up(station, self._setup_done)

    def _set_up(self, station: str, then: Callable[[str], None]) -> None:
        st = self.local.stations[station]
        self.setting_up.add(station)
        duration = max(0.0, st.ready - st.setup_start)
        station_type = self.station_type.get(st.id, "")

        def action() -> messages.Json:
            return self._action(act.SETUP, duration, station=st.id, station_type=station_type)

        self._on_members(station, "setup", action, duration, lambda: then(station))

    def _setup_done(self, station: str) -> None:
        if station not in self.setting_up:
            return  # stopped meanwhile
        self.setting_up.discard(station)
        self.stations[station].ready = self.now
        self.publish(SetupDone(station))

    def resetup(self, station: str) -> None:
        rec = self.stations.setdefault(station, StationRecord())
        rec.resetups.append((self.now, None))
        self._set_up(station, self._resetup_done)

    def _resetup_done(self, station: str) -> None:
        if station not in self.setting_up:
            return
        self.setting_up.discard(station)
        rec = self.stations[station]
        rec.resetups[-1] = (rec.resetups[-1][0], self.now)
        self.publish(SetupDone(station))

    def stop_setup(self, station: str) -> bool:
        if station not in self.setting_up:
            return False
        self.setting_up.discard(station)
        for unit in self._members(station):
            jobs = self.queues.get(unit, [])
            if jobs and jobs[0].kind == "setup" and unit not in self.halted:
                jobs[0].cancelled = True
                self.fleet.instant(
                    local_id(unit),
                    [messages.action(act.CANCEL_ORDER, f"cancel-{jobs[0].order_id}")],
                )
        return True

    def dissolve(self, station: str) -> None:
        super().dissolve(station)
        st = self.local.stations[station]

        def action() -> messages.Json:
            return self._action(act.DISSOLVE, station=st.id)

        self._on_members(station, "dissolve", action, 0.0, _nothing)

    def move(self, move: str) -> None:
        m = self.local.moves[move]
        self.moves[move] = (self.now, None)
        self.where.pop(m.unit, None)
        self.in_motion.add(m.unit)
        done = partial(self.publish, MoveArrived(m.unit, move))
        self._queue(Job(m.unit, "move", cell_of(m.to_cell), [], [], done))

    def halt_unit(self, unit: str) -> None:
        """The unit broke down: nothing more is asked of it, its open orders never end."""
        self.halted.add(unit)
        self.queues.pop(unit, None)
        self.in_motion.discard(unit)

    def transport(self, transport: str) -> None:
        t = self.local.transports[transport]
        self.transports[transport] = (self.now, None)
        for thing in (t.unit, t.sub):
            self.where.pop(thing, None)
            self.in_motion.add(thing)
        a, b = cell_of(t.from_cell), cell_of(t.to_cell)
        travel = self.case.shop_floor.distance_m(a, b) / self.speed_of(t.unit)
        handling = max(0.0, (t.end - t.start) - travel)  # what the plan adds to the drive
        load, where_to = local_id(t.sub), local_id(t.to_cell)
        pick = self._action(act.PICK, 0.0, loadId=load, stationName=local_id(t.from_cell))
        drop = self._action(act.DROP, handling, loadId=load, stationName=where_to)
        done = partial(self._transported, transport)
        self._queue(Job(t.unit, "transport", b, [pick], [drop], done, handling))

    def _transported(self, transport: str) -> None:
        t = self.local.transports[transport]
        self.transports[transport] = (self.transports[transport][0], self.now)
        for thing in (t.unit, t.sub):
            self.in_motion.discard(thing)
            self.where[thing] = t.to_cell
        self.publish(TransportDone(transport))

    def travel_empty(self, unit: str, from_cell: str | None, to_cell: str) -> None:
        b = cell_of(to_cell)
        a = cell_of(from_cell) if from_cell else self.cell[unit]
        self.where.pop(unit, None)
        self.in_motion.add(unit)
        trip = EmptyTrip(unit, a, b, self.now)
        self.empty_trips.append(trip)
        self._queue(Job(unit, "trip", b, [], [], lambda: self._travelled(trip, to_cell)))

    def _travelled(self, trip: EmptyTrip, cell: str) -> None:
        trip.end = self.now
        self.in_motion.discard(trip.unit)
        self.where[trip.unit] = cell
        self.publish(EmptyTravelDone(trip.unit, cell))

    # -- reports in, on the execution's thread ---------------------------------

    def _open(self) -> bool:
        return any(self.queues.values()) or bool(self._broken)

    def _arm(self) -> None:
        if not self._armed:
            self._armed = True
            self.clock.at(self.now, self._pump)

    def _pump(self) -> None:
        """Wait for the vehicles' messages until the clock's next event is due (or
        WAIT_S), advance the clock to the real time passed, handle what came."""
        self._armed = False
        self._sim_at(time.perf_counter())  # anchored on the first call
        nxt = self.clock.next_time()
        limit = math.inf if nxt is None else nxt
        wait = min(WAIT_S, max(0.0, self._wall_at(limit) - time.perf_counter()))
        try:
            first: Received | LinkChange | None = self.fleet.inbox.get(timeout=wait)
        except queue.Empty:
            first = None
        self.clock.now = min(limit, max(self.now, self._sim_at(time.perf_counter())))
        if first is not None:
            self._heard = time.monotonic()
            self._handle(first)
            while not self.fleet.inbox.empty():
                self._handle(self.fleet.inbox.get_nowait())
        elif self._open() and time.monotonic() - self._heard > SILENCE_S:
            waiting = ", ".join(
                f"{local_id(u)} ({j[0].order_id})" for u, j in self.queues.items() if j
            )
            raise DeviceError(
                f"no message from the fleet for {SILENCE_S:g} s; waiting for {waiting}"
            )
        self._broken_off()
        if self._open():
            self._arm()

    def _broken_off(self) -> None:
        """A CONNECTIONBROKEN not followed by our own connection's loss within
        WILL_GRACE_S: the vehicle's connection broke, a unit failure."""
        for unit, at in list(self._broken.items()):
            if time.monotonic() - at > WILL_GRACE_S:
                del self._broken[unit]
                self._failed(unit, "connection CONNECTIONBROKEN")

    def _sim_at(self, wall: float) -> float:
        """The simulated time of a real moment: one anchor for the whole run, so the time
        the holons take to react passes as on the floor (re-anchored when the clock was
        moved ahead, e.g. by `set_time`)."""
        if (
            self._anchor is None
            or self.now > self._anchor[1] + (wall - self._anchor[0]) * self.speed + self.speed
        ):
            self._anchor = (wall, self.now)
        return self._anchor[1] + (wall - self._anchor[0]) * self.speed

    def _wall_at(self, t: float) -> float:
        if self._anchor is None or math.isinf(t):
            return time.perf_counter() + WAIT_S
        return self._anchor[0] + (t - self._anchor[1]) / self.speed

    def _handle(self, message: Received | LinkChange) -> None:
        if isinstance(message, LinkChange):
            self._link_changed(message.up)
            return
        unit = ns.instance_iri("equipment", self.fleet.unit_of[message.vehicle])
        if isinstance(message, Connection):
            if message.state == "CONNECTIONBROKEN":
                self._broken.setdefault(unit, time.monotonic())
            elif message.lost:
                self._failed(unit, f"connection {message.state}")
            else:  # back after a lost connection: what did it miss?
                self._ask_state(unit)
        elif isinstance(message, VehicleState):
            self._state(unit, message)

    def _link_changed(self, up: bool) -> None:
        """Down: the last wills that just came are the broker's as it went down, not the
        vehicles' failures. Up: ask every vehicle what happened meanwhile."""
        if not up:
            if self._broken:
                log.warning(
                    "ignored CONNECTIONBROKEN of %s: the broker went down",
                    ", ".join(sorted(local_id(u) for u in self._broken)),
                )
            self._broken.clear()
            return
        for unit in self.cell:
            self._ask_state(unit)

    def _ask_state(self, unit: str) -> None:
        """A `stateRequest`, remembering which order was open when it went out."""
        if unit in self.halted:
            return
        self._orders += 1
        request = f"resync-{self._orders}"
        jobs = self.queues.get(unit)
        self._resync[unit] = (request, jobs[0].order_id if jobs else "")
        self.fleet.instant(local_id(unit), [messages.action(act.STATE_REQUEST, request)])

    def _resend_missed(self, unit: str, s: VehicleState) -> None:
        """The answer to our `stateRequest`: the order open when it went out was sent
        before it, so a vehicle naming another order never got ours: send it again."""
        request, open_order = self._resync.get(unit, ("", ""))
        if not request or s.action_status(request) is None:
            return
        del self._resync[unit]
        jobs = self.queues.get(unit)
        if open_order and jobs and jobs[0].order_id == open_order and s.order_id != open_order:
            log.warning("%s missed order %s: sent again", local_id(unit), open_order)
            self._publish_order(jobs[0])

    def _ignore_unknown_actions(self, unit: str, s: VehicleState) -> VehicleState:
        """The state without action states master control never asked for (each logged
        once: a vehicle repeats its action states in every state)."""
        sent = self.fleet.sent_actions[local_id(unit)]
        logged = sent | self._unknown
        unknown = [a for a in s.actions if a.action_id not in logged]
        self._unknown.update(a.action_id for a in unknown)
        for a in unknown:
            log.warning(
                "ignored an action state of %s/%s: $.actionStates[].actionId: unknown %r",
                s.vehicle.manufacturer, s.vehicle.serial_number, a.action_id,
            )  # fmt: skip
        return replace(s, actions=tuple(a for a in s.actions if a.action_id in sent))

    def _state(self, unit: str, s: VehicleState) -> None:
        if unit in self.halted:
            return
        s = self._ignore_unknown_actions(unit, s)
        self._resend_missed(unit, s)
        if s.fatal:
            why = "; ".join(e.description or e.error_type for e in s.errors if e.level == "FATAL")
            self._failed(unit, f"FATAL error: {why}")
            return
        jobs = self.queues.get(unit)
        if not jobs or s.order_id != jobs[0].order_id:
            self._refused(unit, s, jobs[0] if jobs else None)
            return
        job = jobs[0]
        statuses = [s.action_status(a) for a in job.action_ids]
        if "FAILED" in statuses and not job.cancelled:
            self._failed(unit, f"action of {job.order_id} FAILED")
            return
        cancelled_out = job.cancelled and not s.remaining_nodes and "FAILED" in statuses
        reached = s.last_node_sequence_id == job.last_seq and not s.remaining_nodes
        if not (cancelled_out or (reached and all(x == "FINISHED" for x in statuses))):
            return
        jobs.pop(0)
        if not job.cancelled:
            self.cell[unit] = job.to_cell or self.cell[unit]
        if jobs:  # the next order goes out before the holons hear of this one
            self._send(jobs[0])
        if not job.cancelled:
            observed = self.now - job.sent_at
            self.overruns.append(Overrun(job.kind, local_id(unit), job.nominal_s, observed))
            sent_at = _epoch_s(s.timestamp)
            if sent_at is not None:
                self.delivery_s.append(time.time() - sent_at)
            job.done()

    def _refused(self, unit: str, s: VehicleState, job: Job | None) -> None:
        """A state naming another order than ours: fine, unless it tells ours was refused."""
        if job is None:
            return
        refused = [e for e in s.errors if job.order_id in (e.description or "")]
        if refused:
            raise DeviceError(
                f"{local_id(unit)} refused order {job.order_id}: {refused[0].description}"
            )

    def _failed(self, unit: str, why: str) -> None:
        if unit in self.halted:
            return
        log.warning("unit %s failed at %.1f s: %s", local_id(unit), self.now, why)
        self.failures.append(UnitFailure(unit, self.now, why))
        jobs = self.queues.get(unit, [])
        if jobs and jobs[0].shared and jobs[0].order_id:
            # its station's running operation finishes without it, as planned (SA21)
            self.clock.at(max(self.now, jobs[0].sent_at + jobs[0].nominal_s), jobs[0].done)
        self.halt_unit(unit)
        if self.on_failure is not None:
            self.on_failure(unit, why)


def _epoch_s(timestamp: str) -> float | None:
    """A header's timestamp (`2026-12-22T04:18:18.123Z`) in seconds since the epoch (None
    when it is not one: the figure is left out, the run goes on)."""
    try:
        return datetime.fromisoformat(timestamp.replace("Z", "+00:00")).timestamp()
    except ValueError:
        return None


def _nothing() -> None:
    """Dissolving ends nothing the holons wait for."""


def fleet_world(fleet: VdaFleet, plan: Schedule) -> Callable[[PacedClock, Case], FleetWorld]:
    """The `Execution`'s world factory for the fleet: every (re)build talks to `fleet`."""

    def build(clock: PacedClock, case: Case) -> FleetWorld:
        return FleetWorld(clock, case, fleet, plan)

    return build
