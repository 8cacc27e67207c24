"""The fleet simulator (`lmas_fleet`, written from the VDA 5050 text apart from our master
code) driven by a master built from `lmas_kg.devices` over a real Mosquitto broker: every
message is checked against the official schemas, orders are driven node by node at the
case's speed, actions run for their time, pause, cancel and failures behave as the
specification says, and a malformed message leaves the vehicle running."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from datetime import datetime
from itertools import pairwise
from pathlib import Path
from typing import Any

from lmas_fleet.case_files import read_case
from lmas_fleet.fleet import Failure, Fleet, FleetOptions
from lmas_fleet.link import Broker as FleetBroker
from lmas_kg.devices.vda5050 import actions as act
from lmas_kg.devices.vda5050.floor_map import FloorMap
from lmas_kg.devices.vda5050.messages import action, instant_actions, order
from lmas_kg.devices.vda5050.parse import (
    check_factsheet,
    parse_connection,
    parse_factsheet,
    parse_state,
)
from lmas_kg.devices.vda5050.topics import VehicleId
from lmas_kg.knowledge.case import Case, read_json_files
from support.broker import mosquitto
from support.paths import TINY
from support.server import free_port
from support.vda_master import SPEED, Master, Seen, connect_master

CASE = Case.from_json_files(read_json_files(TINY))
MAP = FloorMap(CASE.shop_floor)
RT1_1 = VehicleId("LMAS", "rt1_1")  # a fixture unit, 0.5 m/s, starts at the resource area
SLOW = 20.0  # for tests that act while the vehicle drives: 0.5 s a cell, time to react
Json = dict[str, Any]


def _process(action_id: str, duration_s: float) -> Json:
    return action(
        act.PROCESS,
        action_id,
        {
            "station": "SH_1",
            "station_type": "ST_1",
            "operation": "AH-0-OP-X_1",
            "operation_type": "X_1",
            "subassembly": "AH-0",
            "duration_s": duration_s,
        },
    )


def _send_move(master: Master, to: tuple[int, int], order_id: str, *actions: Json) -> Json:
    nodes, edges = MAP.move(CASE.shop_floor.resource_area, to, actions)
    message = order(master.headers_for(RT1_1), order_id, 0, nodes, edges)
    master.send(RT1_1, "order", message)
    return message


def _instant(master: Master, kind: str, action_id: str) -> None:
    master.send(
        RT1_1,
        "instantActions",
        instant_actions(master.headers_for(RT1_1), [action(kind, action_id)]),
    )


def _status(action_id: str, status: str) -> Callable[[Json], bool]:
    return lambda p: parse_state(p).action_status(action_id) == status


def _no_schema_problems(master: Master) -> None:
    bad = [(s.topic, s.serial, s.problems) for s in master.seen if s.problems]
    assert bad == []


def test_every_unit_comes_online_with_a_factsheet_that_fits_its_type(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet()
    for unit in CASE.equipment:
        online = master.wait_for("connection", unit.id, lambda p: True)
        assert parse_connection(online.payload).state == "ONLINE"
        sheet = master.wait_for("factsheet", unit.id, lambda p: True)
        master.wait_for("state", unit.id, lambda p: True)
        kind = CASE.equipment_type(unit.equipment_type)
        assert check_factsheet(parse_factsheet(sheet.payload), kind.kind, kind.speed_m_s) == []
        assert parse_factsheet(sheet.payload).series_name == unit.equipment_type
    _no_schema_problems(master)
    # what MasterLink made of it: each unit's connection, factsheet and state, read
    kinds = {(type(m).__name__, m.vehicle.serial_number) for m in master.received}
    assert kinds == {
        (k, u.id) for u in CASE.equipment for k in ("Connection", "Factsheet", "VehicleState")
    }


def _sent_at(message: Json) -> float:
    """When the vehicle sent a message, by its header (seconds, millisecond precision)."""
    return datetime.fromisoformat(message["timestamp"]).timestamp()


def _last_nodes(states: list[Seen]) -> list[tuple[str, float]]:
    """The nodes a vehicle reported reaching, in order, with the time of the first report."""
    out: list[tuple[str, float]] = []
    for s in states:
        node = s.payload["lastNodeId"]
        if node and (not out or out[-1][0] != node):
            out.append((node, _sent_at(s.payload)))
    return out


def test_an_order_is_driven_node_by_node_at_the_case_speed_then_its_action_runs(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet()
    master.wait_for("connection", "rt1_1", lambda p: True)
    sent = _send_move(master, (2, 1), "move-1", _process("op-1", 20.0))
    running = master.wait_for("state", "rt1_1", _status("op-1", "RUNNING"))
    finished = master.wait_for("state", "rt1_1", _status("op-1", "FINISHED"))
    reached = _last_nodes(master.of("state", "rt1_1"))
    assert [n for n, _ in reached] == [n["nodeId"] for n in sent["nodes"]]
    # 3 cells of 5 m at 0.5 m/s: 30 simulated seconds from the first node to the last
    travel_s = CASE.shop_floor.distance_m((0, 0), (2, 1)) / 0.5
    assert travel_s == 30.0
    driven = reached[-1][1] - reached[0][1]
    ms = 0.001  # the timestamps' precision
    assert travel_s / SPEED - ms <= driven < travel_s / SPEED + 3.0  # + a busy machine's delays
    assert _sent_at(finished.payload) - _sent_at(running.payload) >= 20.0 / SPEED - ms
    for (_, a), (_, b) in pairwise(reached):
        assert b - a >= 5.0 / 0.5 / SPEED - ms  # one cell: 10 simulated seconds
    end = parse_state(finished.payload)
    assert end.last_node_id == "CELL_2_1" and not end.driving and end.remaining_nodes == ()
    assert end.position is not None and (end.position.x, end.position.y) == MAP.position((2, 1))
    statuses = [
        a["actionStatus"] for s in master.of("state", "rt1_1") for a in s.payload["actionStates"]
    ]
    assert statuses[0] == "WAITING" and statuses.index("RUNNING") < statuses.index("FINISHED")
    _no_schema_problems(master)


def test_a_paused_vehicle_stands_still_and_goes_on_when_resumed(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet(speed=SLOW)
    master.wait_for("connection", "rt1_1", lambda p: True)
    _send_move(master, (3, 0), "move-2", _process("op-2", 10.0))
    master.wait_for("state", "rt1_1", lambda p: p["lastNodeId"] == "CELL_1_0")
    _instant(master, act.START_PAUSE, "pause-1")
    paused = parse_state(master.wait_for("state", "rt1_1", _status("pause-1", "FINISHED")).payload)
    assert paused.paused and not paused.driving
    time.sleep(0.5)  # 10 simulated seconds: it would have driven a cell
    standing = master.of("state", "rt1_1")[-1].payload
    assert standing["lastNodeId"] == paused.last_node_id and standing["paused"]
    assert parse_state(standing).position == paused.position
    _instant(master, act.STOP_PAUSE, "resume-1")
    resumed = master.wait_for("state", "rt1_1", _status("resume-1", "FINISHED"))
    assert resumed.payload["paused"] is False
    done = master.wait_for("state", "rt1_1", _status("op-2", "FINISHED"))
    assert done.payload["lastNodeId"] == "CELL_3_0"
    _no_schema_problems(master)


def test_a_cancelled_order_ends_at_the_next_node_and_fails_its_actions(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet(speed=SLOW)
    master.wait_for("connection", "rt1_1", lambda p: True)
    sent = _send_move(master, (3, 0), "move-3", _process("op-3", 10.0))
    master.wait_for("state", "rt1_1", lambda p: p["lastNodeId"] == "CELL_1_0")
    _instant(master, act.CANCEL_ORDER, "cancel-1")
    cancelled = parse_state(
        master.wait_for("state", "rt1_1", _status("cancel-1", "FINISHED")).payload
    )
    assert cancelled.remaining_nodes == () and cancelled.remaining_edges == ()
    assert cancelled.action_status("op-3") == "FAILED" and not cancelled.driving
    route = [n["nodeId"] for n in sent["nodes"]]
    assert cancelled.last_node_id in route[1:-1]  # a node on the way: it never arrived
    assert cancelled.position is not None
    assert (cancelled.position.x, cancelled.position.y) == MAP.position(
        MAP.cell_of(cancelled.last_node_id)
    )
    # with no order left, another cancel fails with a warning
    _instant(master, act.CANCEL_ORDER, "cancel-2")
    again = parse_state(master.wait_for("state", "rt1_1", _status("cancel-2", "FAILED")).payload)
    assert any(e.error_type == "noOrderToCancel" and e.level == "WARNING" for e in again.errors)
    _no_schema_problems(master)


def test_a_malformed_message_is_reported_and_ignored_the_vehicle_runs_on(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet()
    master.wait_for("connection", "rt1_1", lambda p: True)
    master.send_raw(RT1_1, "order", b"{not json")
    nodes, edges = MAP.move((0, 0), (1, 0))
    bad = order(master.headers_for(RT1_1), "bad", 0, nodes, edges)
    del bad["nodes"][1]["released"]
    master.send_raw(RT1_1, "order", json.dumps(bad).encode())
    warned = master.wait_for(
        "state",
        "rt1_1",
        lambda p: any("nodes[1].released" in e.get("errorDescription", "") for e in p["errors"]),
    )
    errors = parse_state(warned.payload).errors
    assert [e.error_type for e in errors] == ["validationError", "validationError"]
    assert all(e.level == "WARNING" for e in errors)
    assert warned.payload["orderId"] == ""  # neither was taken
    _send_move(master, (1, 0), "move-4", _process("op-4", 1.0))
    done = parse_state(master.wait_for("state", "rt1_1", _status("op-4", "FINISHED")).payload)
    assert done.last_node_id == "CELL_1_0" and done.errors == ()  # a new order clears warnings
    _no_schema_problems(master)


def test_injected_failures_are_a_fatal_error_an_offline_vehicle_and_a_broken_connection(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet(
        failures=(
            Failure.parse("rt1_1@t=20"),
            Failure.parse("rt1_2@t=20:offline"),
            Failure.parse("rt2_1@t=20:broken"),
        )
    )
    fatal = master.wait_for("state", "rt1_1", lambda p: parse_state(p).fatal)
    assert [e.error_type for e in parse_state(fatal.payload).errors] == ["lmas:unitFailure"]
    offline = master.wait_for("connection", "rt1_2", lambda p: p["connectionState"] != "ONLINE")
    assert parse_connection(offline.payload).state == "OFFLINE"
    broken = master.wait_for("connection", "rt2_1", lambda p: p["connectionState"] != "ONLINE")
    assert parse_connection(broken.payload).state == "CONNECTIONBROKEN"  # the broker's last will
    assert all(parse_connection(s.payload).lost for s in (offline, broken))
    # the failed vehicle refuses orders; the others were untouched
    _send_move(master, (1, 0), "after-failure")
    refused = master.wait_for(
        "state", "rt1_1", lambda p: any(e["errorType"] == "orderError" for e in p["errors"])
    )
    assert refused.payload["orderId"] == ""
    assert [parse_connection(s.payload).state for s in master.of("connection", "T_1")] == ["ONLINE"]
    _no_schema_problems(master)


def test_the_vehicle_stops_at_the_end_of_the_base_and_drives_on_after_an_order_update(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet()
    master.wait_for("connection", "rt1_1", lambda p: True)
    headers = master.headers_for(RT1_1)
    nodes, edges = MAP.move((0, 0), (0, 3))
    master.send(RT1_1, "order", order(headers, "move-5", 0, nodes, edges, released=2))
    waiting = master.wait_for(
        "state", "rt1_1", lambda p: p["lastNodeId"] == "CELL_0_1" and not p["driving"]
    )
    horizon = [(n["nodeId"], n["released"]) for n in waiting.payload["nodeStates"]]
    assert horizon == [("CELL_0_2", False), ("CELL_0_3", False)]
    setup = action(act.SETUP, "setup-1", {"station": "SH_1", "station_type": "ST_1"})
    nodes, edges = MAP.move((0, 1), (0, 3), [setup])
    update = order(headers, "move-5", 1, nodes, edges, first_sequence_id=2)
    master.send(RT1_1, "order", update)
    running = master.wait_for("state", "rt1_1", _status("setup-1", "RUNNING"))
    finished = master.wait_for("state", "rt1_1", _status("setup-1", "FINISHED"))
    end = parse_state(finished.payload)
    assert (end.order_update_id, end.last_node_id, end.last_node_sequence_id) == (1, "CELL_0_3", 6)
    # no duration given: the station type's setup time, 30 s of the case
    assert _sent_at(finished.payload) - _sent_at(running.payload) >= 30.0 / SPEED - 0.001
    _no_schema_problems(master)


def test_a_transporter_picks_and_drops_a_sub_assembly(
    master: Master, start_fleet: Callable[..., Fleet]
) -> None:
    start_fleet()
    t_1 = VehicleId("LMAS", "T_1")
    master.wait_for("connection", "T_1", lambda p: True)
    pick = action(act.PICK, "pick-1", {"loadId": "AH-0", "stationName": "SH_1", "duration_s": 5.0})
    drop = action(act.DROP, "drop-1", {"loadId": "AH-0", "stationName": "SH_2"})
    nodes, edges = MAP.move((0, 0), (1, 1), [pick, drop])
    master.send(t_1, "order", order(master.headers_for(t_1), "carry-1", 0, nodes, edges))
    done = parse_state(master.wait_for("state", "T_1", _status("drop-1", "FINISHED")).payload)
    assert done.action_status("pick-1") == "FINISHED" and done.last_node_id == "CELL_1_1"
    # a fixture unit has no pick: it refuses the order, naming the action
    master.send(RT1_1, "order", order(master.headers_for(RT1_1), "carry-2", 0, nodes, edges))
    refused = parse_state(master.wait_for("state", "rt1_1", lambda p: p["errors"] != []).payload)
    assert refused.order_id == "" and "cannot perform pick, drop" in (
        refused.errors[0].description or ""
    )
    _no_schema_problems(master)


def test_after_a_broker_restart_the_vehicles_announce_themselves_and_take_orders_again(
    tmp_path: Path,
) -> None:
    port = free_port()
    (tmp_path / "before").mkdir()
    (tmp_path / "after").mkdir()
    options = FleetOptions(FleetBroker.from_url(f"mqtt://127.0.0.1:{port}", {}), speed=SPEED)
    fleet = Fleet(read_case(TINY, "LMAS"), options)
    with mosquitto(tmp_path / "before", port=port) as broker:
        master = connect_master(broker.url)
        fleet.start()
        for unit in CASE.equipment:
            master.wait_for("connection", unit.id, lambda p: p["connectionState"] == "ONLINE")
        since = len(master.seen)
    try:
        with mosquitto(tmp_path / "after", port=port):  # a fresh broker: nothing retained
            for unit in CASE.equipment:  # (the old broker may have sent their wills first)
                back = master.wait_for(
                    "connection", unit.id, lambda p: p["connectionState"] == "ONLINE", since=since
                )
                assert back.problems == ()
            _instant(master, act.STATE_REQUEST, "ask-1")  # both sides subscribed again
            master.wait_for("state", "rt1_1", _status("ask-1", "FINISHED"), since=since)
            fleet.stop()
    finally:
        fleet.stop()
        master.client.close()
    _no_schema_problems(master)
