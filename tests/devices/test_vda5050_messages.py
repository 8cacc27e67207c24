"""The master side's VDA 5050 code without a broker: every builder's output passes the
official schemas, `validate` names the path and the rule, topics and the floor map read
back, a bad incoming message is logged and dropped, and no broker secret leaks."""

from __future__ import annotations

import json
import logging

import pytest

from lmas_kg.devices.mqtt import MqttSettings
from lmas_kg.devices.vda5050 import actions as act
from lmas_kg.devices.vda5050.floor_map import RESOURCE_AREA, FloorMap
from lmas_kg.devices.vda5050.inbox import HeaderIds, receive
from lmas_kg.devices.vda5050.messages import Headers, action, instant_actions, order
from lmas_kg.devices.vda5050.parse import Connection
from lmas_kg.devices.vda5050.schema import validate
from lmas_kg.devices.vda5050.topics import VehicleId, fleet_filter, parse_topic, topic_for
from lmas_kg.knowledge.case import Case, read_json_files
from support.paths import TINY

CASE = Case.from_json_files(read_json_files(TINY))
MAP = FloorMap(CASE.shop_floor)
VEHICLE = VehicleId("LMAS", "rt1_1")


def _all_our_actions() -> list[dict]:
    params = {
        act.SETUP: {"station": "SH_1", "station_type": "ST_1"},
        act.PROCESS: {"station": "SH_1", "station_type": "ST_1", "operation": "AH-0-OP-X_1",
                      "operation_type": "X_1", "subassembly": "AH-0", "duration_s": 100.0},
        act.DISSOLVE: {"station": "SH_1"},
        act.PICK: {"loadId": "AH-0", "stationName": "SH_1"},
        act.DROP: {"loadId": "AH-0", "stationName": "SH_2"},
    }  # fmt: skip
    assert set(params) == set(act.ACTION_TYPES)
    return [action(kind, f"a-{i}", p) for i, (kind, p) in enumerate(params.items())]


def test_orders_and_instant_actions_we_build_pass_the_official_schemas() -> None:
    headers = Headers(VEHICLE)
    nodes, edges = MAP.move((0, 0), (2, 3), _all_our_actions())
    for released in (None, 1, 3):
        message = order(headers, "o-1", 0, nodes, edges, released=released)
        assert validate("order", message) == []
    single = order(headers, "o-2", 0, *MAP.move((1, 1), (1, 1), _all_our_actions()[:1]))
    assert validate("order", single) == [] and single["edges"] == []
    for kind in act.INSTANT:
        assert validate("instantActions", instant_actions(headers, [action(kind, kind)])) == []
    assert [headers.header("order")["headerId"], headers.header("instantActions")["headerId"]] == [
        4,
        len(act.INSTANT),
    ]  # counted per topic


def test_an_order_has_base_then_horizon_and_alternating_sequence_ids() -> None:
    nodes, edges = MAP.move((0, 0), (0, 2))
    message = order(Headers(VEHICLE), "o", 3, nodes, edges, released=2, first_sequence_id=4)
    assert [(n["nodeId"], n["sequenceId"], n["released"]) for n in message["nodes"]] == [
        (RESOURCE_AREA, 4, True),
        ("CELL_0_1", 6, True),
        ("CELL_0_2", 8, False),
    ]
    assert [(e["edgeId"], e["sequenceId"], e["released"]) for e in message["edges"]] == [
        ("RESOURCE_AREA--CELL_0_1", 5, True),
        ("CELL_0_1--CELL_0_2", 7, False),
    ]
    with pytest.raises(ValueError, match="one edge fewer"):
        order(Headers(VEHICLE), "o", 0, nodes, edges[:1])


def test_validate_names_the_json_path_and_the_rule() -> None:
    nodes, edges = MAP.move((0, 0), (1, 0))
    message = order(Headers(VEHICLE), "o", 0, nodes, edges)
    del message["nodes"][1]["released"]
    message["edges"][0]["sequenceId"] = "one"
    message["nodes"][0]["actions"] = [
        {"actionType": "lmas:setup", "actionId": "x", "blockingType": "SOMETIMES"}
    ]
    problems = validate("order", message)
    assert "$.nodes[1]: required ('released' is a required property)" in problems
    assert any(p.startswith("$.edges[0].sequenceId: type") for p in problems)
    assert any(p.startswith("$.nodes[0].actions[0].blockingType: enum") for p in problems)
    assert validate("state", {})[0] == "$: required ('headerId' is a required property)"
    with pytest.raises(ValueError, match="unknown VDA 5050 topic"):
        validate("orders", {})


def test_topics_are_built_and_read_back_and_refuse_characters_the_spec_forbids() -> None:
    topic = topic_for(VEHICLE, "state")
    assert topic == "uagv/v2/LMAS/rt1_1/state"
    parsed = parse_topic(topic)
    assert parsed is not None and parsed.vehicle == VEHICLE and parsed.topic == "state"
    assert topic_for(VEHICLE, "order", interface="plant7") == "plant7/v2/LMAS/rt1_1/order"
    assert parse_topic(topic, interface="plant7") is None
    assert parse_topic("uagv/v1/LMAS/rt1_1/state") is None
    assert parse_topic("uagv/v2/LMAS/rt1_1/telemetry") is None
    assert fleet_filter("connection") == "uagv/v2/+/+/connection"
    for bad in ("a/b", "a b", "#", "$SYS"):
        with pytest.raises(ValueError, match="only A-Z"):
            topic_for(VehicleId("LMAS", bad), "state")


def test_the_floor_map_puts_nodes_at_cell_centres_and_routes_along_the_l_path() -> None:
    assert MAP.map_id == "SHOP_FLOOR_T"
    assert MAP.node_id((0, 0)) == RESOURCE_AREA and MAP.cell_of(RESOURCE_AREA) == (0, 0)
    assert MAP.node_id((2, 3)) == "CELL_2_3" and MAP.cell_of("CELL_2_3") == (2, 3)
    assert MAP.position((0, 0)) == (2.5, 2.5) and MAP.position((2, 3)) == (12.5, 17.5)
    assert MAP.path((3, 1), (1, 2)) == [(3, 1), (2, 1), (1, 1), (1, 2)]
    nodes, edges = MAP.move((3, 1), (1, 2))
    length = sum(e.length_m for e in edges)
    assert length == CASE.shop_floor.distance_m((3, 1), (1, 2)) == 15.0  # the planner's distance
    assert [e.start for e in edges] == [n.node_id for n in nodes[:-1]]
    assert [e.end for e in edges] == [n.node_id for n in nodes[1:]]
    assert len(MAP.cells()) == 16 and sorted(MAP.neighbours((0, 0))) == [(0, 1), (1, 0)]
    with pytest.raises(ValueError, match="outside the 4 x 4"):
        MAP.move((0, 0), (4, 0))
    with pytest.raises(ValueError, match="not a node"):
        MAP.cell_of("DOCK_1")


def _connection(serial: str, state: str = "ONLINE") -> bytes:
    header = Headers(VehicleId("LMAS", serial)).header("connection")
    return json.dumps(header | {"connectionState": state}).encode()


def test_received_messages_are_read_and_bad_or_unknown_ones_logged_and_dropped(
    caplog: pytest.LogCaptureFixture,
) -> None:
    known = {VEHICLE}
    got = receive("uagv/v2/LMAS/rt1_1/connection", _connection("rt1_1", "CONNECTIONBROKEN"), known)
    assert isinstance(got, Connection) and got.lost and got.vehicle == VEHICLE
    with caplog.at_level(logging.WARNING, logger="lmas_kg.devices.vda5050.inbox"):
        assert receive("uagv/v2/LMAS/intruder/connection", _connection("intruder"), known) is None
        assert receive("uagv/v2/LMAS/rt1_1/connection", b"{", known) is None
        bad = json.loads(_connection("rt1_1"))
        bad["connectionState"] = "SLEEPING"
        assert receive("uagv/v2/LMAS/rt1_1/connection", json.dumps(bad).encode(), known) is None
        assert receive("uagv/v2/LMAS/rt1_1/connection", _connection("rt1_2"), known) is None
        assert receive("uagv/v2/LMAS/rt1_1/order", b"{}", known) is None
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0] == "dropped connection from unknown vehicle LMAS/intruder"
    assert lines[1].startswith("ignored connection of LMAS/rt1_1: not JSON")
    assert lines[2].startswith("ignored connection of LMAS/rt1_1: $.connectionState: enum")
    assert "$.serialNumber" in lines[3] and "not a vehicle topic" in lines[4]


_STATE_BODY = {
    "orderId": "", "orderUpdateId": 0, "lastNodeId": "", "lastNodeSequenceId": 0,
    "nodeStates": [], "edgeStates": [], "driving": False, "actionStates": [],
    "batteryState": {"batteryCharge": 100.0, "charging": False},
    "operatingMode": "AUTOMATIC", "errors": [],
    "safetyState": {"eStop": "NONE", "fieldViolation": False},
}  # fmt: skip


def _state(header_id: int) -> bytes:
    header = Headers(VEHICLE).header("state") | {"headerId": header_id}
    return json.dumps(header | _STATE_BODY).encode()


def test_a_state_not_newer_than_the_last_heard_is_dropped_until_the_vehicle_is_back(
    caplog: pytest.LogCaptureFixture,
) -> None:
    known, ids = {VEHICLE}, HeaderIds()
    topic = "uagv/v2/LMAS/rt1_1/state"
    assert receive(topic, _state(5), known, header_ids=ids) is not None
    with caplog.at_level(logging.WARNING, logger="lmas_kg.devices.vda5050.inbox"):
        assert receive(topic, _state(5), known, header_ids=ids) is None
        assert receive(topic, _state(2), known, header_ids=ids) is None
    assert receive(topic, _state(6), known, header_ids=ids) is not None
    # a vehicle ONLINE again (restarted) counts from 0 again
    assert receive("uagv/v2/LMAS/rt1_1/connection", _connection("rt1_1"), known, header_ids=ids)
    assert receive(topic, _state(0), known, header_ids=ids) is not None
    assert [r.getMessage() for r in caplog.records] == [
        "ignored state of LMAS/rt1_1: $.headerId: not newer (5, the last one heard 5)",
        "ignored state of LMAS/rt1_1: $.headerId: not newer (2, the last one heard 5)",
    ]


def test_broker_settings_take_secrets_from_the_environment_never_from_the_url() -> None:
    env = {"LMAS_MQTT_PASSWORD": "s3cret", "LMAS_MQTT_CA_FILE": "/etc/ca.pem"}
    settings = MqttSettings.from_url("mqtts://master@broker.local", env=env, client_id="m")
    assert (settings.host, settings.port, settings.tls) == ("broker.local", 8883, True)
    assert (settings.username, settings.password, settings.ca_file) == (
        "master",
        "s3cret",
        "/etc/ca.pem",
    )
    assert (
        "s3cret" not in repr(settings) and settings.safe_url == "mqtts://master@broker.local:8883"
    )
    assert MqttSettings.from_url("mqtt://10.0.0.2", env={}).port == 1883
    with pytest.raises(ValueError, match="no password in the broker URL") as refused:
        MqttSettings.from_url("mqtt://master:s3cret@broker.local", env={})
    assert "s3cret" not in str(refused.value)
    with pytest.raises(ValueError, match="mqtt://host"):
        MqttSettings.from_url("http://broker.local", env={})
