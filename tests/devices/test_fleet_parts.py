"""The fleet simulator's parts without a broker: reading a case (with a unit's own VDA 5050
identity, which `lmas validate` accepts as an extra field), the failure syntax, the seeded
time noise, the vehicle's own order checks, and master control refusing to send a message
that breaks the schema."""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path

import pytest

from lmas_fleet.case_files import CaseError, read_case
from lmas_fleet.checks import instant_problems, order_problems
from lmas_fleet.fleet import Failure
from lmas_fleet.link import Broker
from lmas_fleet.timing import Clock, Noise
from lmas_kg.devices.mqtt import MqttClient, MqttSettings
from lmas_kg.devices.vda5050.floor_map import FloorMap
from lmas_kg.devices.vda5050.identity import vehicle_ids
from lmas_kg.devices.vda5050.master import MasterLink
from lmas_kg.devices.vda5050.messages import Headers, order
from lmas_kg.devices.vda5050.topics import VehicleId
from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.validation import check_case_dir
from support.paths import TINY

CASE = Case.from_json_files(read_json_files(TINY))
RT1_1 = VehicleId("LMAS", "rt1_1")


def _tiny_copy(tmp_path: Path, identity: dict[str, str]) -> Path:
    folder = tmp_path / "case"
    shutil.copytree(TINY, folder)
    units = json.loads((folder / "assembly_equipment.json").read_text())
    units[0]["vda5050"] = identity
    (folder / "assembly_equipment.json").write_text(json.dumps(units))
    return folder


def test_the_fleet_reads_units_speeds_times_and_a_units_own_identity(tmp_path: Path) -> None:
    folder = _tiny_copy(tmp_path, {"manufacturer": "ACME", "serial_number": "AGV-0042"})
    assert check_case_dir(folder).valid  # an extra field of the input contract
    case = read_case(folder, "LMAS")
    first, *others = case.units
    assert (first.unit_id, first.manufacturer, first.serial_number) == ("rt1_1", "ACME", "AGV-0042")
    assert [(u.serial_number, u.manufacturer, u.kind, u.speed_m_s) for u in others] == [
        ("rt1_2", "LMAS", "fixture", 0.5),
        ("rt2_1", "LMAS", "robot", 1.0),
        ("rt1_SPARE_1", "LMAS", "fixture", 0.5),
        ("T_1", "LMAS", "transporter", 1.0),
    ]
    assert first.start == FloorMap(CASE.shop_floor).position((0, 0))  # the master's map
    # master control names the same vehicles
    master_view = vehicle_ids(Case.from_json_files(read_json_files(folder)))
    assert {
        u.unit_id: VehicleId(u.manufacturer, u.serial_number) for u in case.units
    } == master_view
    assert case.setup_s == {"ST_1": 30.0, "ST_2": 20.0}
    assert case.processing_s[("ST_1", "X_2")] == 120.0


def test_a_case_the_fleet_cannot_use_is_named(tmp_path: Path) -> None:
    with pytest.raises(CaseError, match=r"unit rt1_1: serial number 'rt 1/1' may hold only"):
        read_case(_tiny_copy(tmp_path, {"serial_number": "rt 1/1"}), "LMAS")
    with pytest.raises(CaseError, match=r"shop_floor\.json: missing"):
        read_case(tmp_path / "nowhere", "LMAS")


def test_failures_parse_and_bad_ones_say_the_syntax() -> None:
    assert Failure.parse("rt1_1@t=250") == Failure("rt1_1", 250.0, "fatal")
    assert Failure.parse("T_1@t=0.5:broken") == Failure("T_1", 0.5, "broken")
    for bad in ("rt1_1", "rt1_1@t=soon", "rt1_1@t=-3", "rt1_1@t=3:melted", "@t=3"):
        with pytest.raises(ValueError, match=r"expected UNIT@t=SECONDS\[:fatal\|offline\|broken\]"):
            Failure.parse(bad)
    with pytest.raises(ValueError, match="must be more than 0"):
        Clock(0.0)


def test_noise_is_seeded_with_mean_one_and_off_at_zero() -> None:
    draws = [Noise(0.2, random.Random(7)).factor() for _ in range(2)]
    assert draws[0] == draws[1] != 1.0
    many = Noise(0.2, random.Random(1))
    factors = [many.factor() for _ in range(4000)]
    assert abs(sum(factors) / len(factors) - 1.0) < 0.02 and min(factors) > 0
    assert Noise(0.0).factor() == 1.0


def test_the_vehicle_checks_an_order_the_spec_way_naming_each_field() -> None:
    nodes, edges = FloorMap(CASE.shop_floor).move((0, 0), (0, 2))
    good = order(Headers(RT1_1), "o", 0, nodes, edges, released=2)
    assert order_problems(good, "rt1_1") == []
    assert order_problems(good, "rt1_2") == ["$.serialNumber: 'rt1_1' is not this vehicle"]
    missing = json.loads(json.dumps(good))
    del missing["nodes"][2]["sequenceId"]
    assert order_problems(missing, "rt1_1") == ["$.nodes[2].sequenceId: missing"]
    crossed = json.loads(json.dumps(good))
    crossed["edges"][1]["startNodeId"] = "CELL_3_3"
    assert order_problems(crossed, "rt1_1") == ["$.edges[1]: does not join nodes 1 and 2"]
    nowhere = json.loads(json.dumps(good))
    nowhere["nodes"][1]["nodePosition"]["x"] = "far"
    nowhere["edges"][0]["maxSpeed"] = 0
    assert order_problems(nowhere, "rt1_1") == [
        "$.nodes[1].nodePosition.x: not a number",
        "$.edges[0].maxSpeed: must be more than 0",
    ]
    released_after = json.loads(json.dumps(good))
    released_after["nodes"][2]["released"] = True
    assert order_problems(released_after, "rt1_1") == [
        "$.nodes: a released node or edge follows an unreleased one"
    ]
    assert order_problems({**good, "edges": []}, "rt1_1") == [
        "$.edges: 0 edges for 3 nodes (one fewer is required)"
    ]
    assert instant_problems({**good, "actions": [{"actionId": "a"}]}, "rt1_1") == [
        "$.actions[0].actionType: missing",
        "$.actions[0].blockingType: missing",
    ]


def test_master_control_never_sends_a_message_that_breaks_the_schema() -> None:
    link = MasterLink(MqttClient(MqttSettings()), {RT1_1}, lambda m: None)
    nodes, edges = FloorMap(CASE.shop_floor).move((0, 0), (0, 1))
    bad = order(Headers(RT1_1), "o", 0, nodes, edges)
    bad["orderUpdateId"] = "first"
    with pytest.raises(
        ValueError, match=r"order to rt1_1 breaks the schema: .*orderUpdateId: type"
    ):
        link.send(RT1_1, "order", bad)
    with pytest.raises(ValueError, match="master control sends only order and instantActions"):
        link.send(RT1_1, "state", {})


def test_the_fleet_takes_the_broker_password_from_the_environment_only() -> None:
    broker = Broker.from_url(
        "mqtts://broker.local", {"LMAS_MQTT_PASSWORD": "pw", "LMAS_MQTT_USERNAME": "{serial}"}
    )
    assert (broker.port, broker.tls, broker.username, broker.password) == (
        8883,
        True,
        "{serial}",
        "pw",
    )
    assert (
        "pw" not in repr(broker).replace("password", "")
        and broker.safe_url == "mqtts://broker.local:8883"
    )
    with pytest.raises(ValueError, match="LMAS_MQTT_PASSWORD"):
        Broker.from_url("mqtt://u:pw@broker.local", {})
