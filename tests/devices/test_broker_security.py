"""The shipped Mosquitto ACL (`deploy/mosquitto/acl.example`) on a real broker with
passwords: each vehicle publishes only under its own serial number, master control reads
them all, an unknown login is refused; and `lmas fleet` keeps the password out of URLs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import paho.mqtt.client as paho
import pytest
from paho.mqtt.enums import CallbackAPIVersion

from lmas_fleet.case_files import read_case
from lmas_fleet.fleet import Fleet, FleetOptions
from lmas_fleet.link import Broker as FleetBroker
from lmas_kg.devices.vda5050.messages import Headers, action, instant_actions
from lmas_kg.devices.vda5050.parse import parse_state
from lmas_kg.devices.vda5050.topics import VehicleId
from support.broker import mosquitto
from support.paths import ROOT, TINY
from support.vda_master import SPEED, connect_master

PASSWORD = "correct-horse"
SERIALS = ("rt1_1", "rt1_2", "rt2_1", "rt1_SPARE_1", "T_1")


def _secured(folder: Path) -> str:
    passwd = folder / "passwd"
    passwd.touch()
    for user in ("lmas-master", *SERIALS):
        subprocess.run(["mosquitto_passwd", "-b", str(passwd), user, PASSWORD], check=True)
    acl = ROOT / "deploy" / "mosquitto" / "acl.example"
    return f"allow_anonymous false\npassword_file {passwd}\nacl_file {acl}\n"


def _impostor(port: int, user: str) -> paho.Client:
    client = paho.Client(CallbackAPIVersion.VERSION2, client_id=f"{user}-impostor")
    client.username_pw_set(user, PASSWORD)
    client.connect("127.0.0.1", port)
    client.loop_start()
    return client


def test_the_shipped_acl_lets_a_vehicle_publish_only_under_its_own_serial(tmp_path: Path) -> None:
    with mosquitto(tmp_path, _secured(tmp_path)) as broker:
        with pytest.raises(ConnectionError, match="refused") as refused:
            connect_master(broker.url, username="lmas-master", password="wrong")
        assert "wrong" not in str(refused.value)
        master = connect_master(broker.url, username="lmas-master", password=PASSWORD)
        env = {"LMAS_MQTT_USERNAME": "{serial}", "LMAS_MQTT_PASSWORD": PASSWORD}
        fleet = Fleet(
            read_case(TINY, "LMAS"),
            FleetOptions(FleetBroker.from_url(broker.url, env), speed=SPEED),
        )
        fleet.start()
        try:
            for serial in SERIALS:
                master.wait_for("connection", serial, lambda p: p["connectionState"] == "ONLINE")
            rt1_1 = VehicleId("LMAS", "rt1_1")
            request = instant_actions(Headers(rt1_1), [action("stateRequest", "ask-1")])
            master.send(rt1_1, "instantActions", request)  # the vehicle may read its own
            master.wait_for(
                "state", "rt1_1", lambda p: parse_state(p).action_status("ask-1") == "FINISHED"
            )
            # rt1_2's account writes a state under rt1_1's serial, then one under its own
            impostor = _impostor(broker.port, "rt1_2")
            forged = {"forged": True}
            impostor.publish(
                "uagv/v2/LMAS/rt1_1/state", json.dumps(forged), qos=1
            ).wait_for_publish(5)
            impostor.publish(
                "uagv/v2/LMAS/rt1_2/visualization", json.dumps(forged), qos=1
            ).wait_for_publish(5)
            master.wait_for("visualization", "rt1_2", lambda p: p == forged)
            assert not any(s.payload == forged for s in master.of("state", "rt1_1"))
            impostor.disconnect()
            impostor.loop_stop()
        finally:
            fleet.stop()
            master.client.close()
        assert "Denied PUBLISH from rt1_2-impostor" in broker.log()


def _lmas(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "lmas_kg.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        env=os.environ | (env or {}),
    )


def test_lmas_fleet_runs_the_case_and_goes_offline_at_its_end_or_when_stopped(
    tmp_path: Path,
) -> None:
    with mosquitto(tmp_path) as broker:
        master = connect_master(broker.url)
        try:
            args = ["fleet", str(TINY), "--mqtt", broker.url, "--speed", "100"]
            done = _lmas(*args, "--duration", "20")
            assert done.returncode == 0, done.stderr
            assert f"fleet: 5 vehicles on {broker.url}" in done.stdout
            for serial in SERIALS:
                offline = master.wait_for(
                    "connection", serial, lambda p: p["connectionState"] == "OFFLINE"
                )
                assert offline.problems == ()
            since = len(master.seen)
            log = tmp_path / "fleet.log"
            with log.open("w") as err:
                running = subprocess.Popen(
                    [sys.executable, "-m", "lmas_kg.cli", *args], cwd=ROOT, stderr=err
                )
                master.wait_for("connection", "T_1", lambda p: True, since=since)  # the last
                running.terminate()  # SIGTERM, as a service manager stops it
                assert running.wait(timeout=30) == 0, log.read_text()
            for serial in SERIALS:
                master.wait_for(
                    "connection", serial, lambda p: p["connectionState"] == "OFFLINE", since=since
                )
                states = [
                    s.payload["connectionState"]
                    for s in master.seen[since:]
                    if s.topic == "connection" and s.serial == serial
                ]
                assert states == ["ONLINE", "OFFLINE"], serial
        finally:
            master.client.close()


def test_lmas_fleet_refuses_a_password_in_the_url_and_an_unknown_unit() -> None:
    refused = _lmas("fleet", str(TINY), "--mqtt", "mqtt://rt1_1:hunter2@127.0.0.1:1")
    assert refused.returncode == 1
    assert (
        "LMAS_MQTT_PASSWORD" in refused.stderr and "hunter2" not in refused.stderr + refused.stdout
    )
    unknown = _lmas("fleet", str(TINY), "--mqtt", "mqtt://127.0.0.1:1", "--fail", "nobody@t=5")
    assert unknown.returncode == 1 and "--fail nobody: no such unit" in unknown.stderr
    bad = _lmas("fleet", str(TINY / "missing"), "--mqtt", "mqtt://127.0.0.1:1")
    assert bad.returncode == 1 and "shop_floor.json: missing" in bad.stderr


def _certificates(folder: Path) -> tuple[Path, str]:
    """A throw-away CA and a broker certificate for 127.0.0.1 signed by it (openssl)."""

    def openssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    openssl(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "1",
        "-subj",
        "/CN=lmas-test-ca",
        "-keyout",
        "ca.key",
        "-out",
        "ca.crt",
    )
    openssl(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-subj",
        "/CN=127.0.0.1",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
    )
    (folder / "san.ext").write_text("subjectAltName=IP:127.0.0.1\n")
    openssl(
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.crt",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-days",
        "1",
        "-extfile",
        "san.ext",
        "-out",
        "server.crt",
    )
    conf = "".join(
        f"{k} {folder / v}\n"
        for k, v in (("cafile", "ca.crt"), ("certfile", "server.crt"), ("keyfile", "server.key"))
    )
    return folder / "ca.crt", "allow_anonymous true\n" + conf


def test_master_and_fleet_speak_tls_trusting_only_the_ca_they_are_given(tmp_path: Path) -> None:
    ca, tls = _certificates(tmp_path)
    with mosquitto(tmp_path, tls) as broker:
        url = f"mqtts://127.0.0.1:{broker.port}"
        with pytest.raises(ConnectionError, match=r"mqtts://127\.0\.0\.1"):
            connect_master(url)  # the system's CAs do not know this broker
        master = connect_master(url, ca_file=str(ca))
        fleet = Fleet(
            read_case(TINY, "LMAS"),
            FleetOptions(FleetBroker.from_url(url, {"LMAS_MQTT_CA_FILE": str(ca)}), speed=SPEED),
        )
        fleet.start()
        try:
            for serial in SERIALS:
                master.wait_for("connection", serial, lambda p: p["connectionState"] == "ONLINE")
        finally:
            fleet.stop()
            master.client.close()
