"""Master control keeps going when the broker or the messages misbehave: a broker restart
in the middle of a run, and bad messages injected on the vehicles' topics, each logged and
ignored. The tiny plan still completes, every operation once, the record's rules hold."""

from __future__ import annotations

import logging

import pytest

from lmas_kg.devices.mqtt import MqttClient, MqttSettings
from lmas_kg.planning.schedule import Schedule
from support.broker import Broker
from support.fleet_run import Recorder, check_run, execute
from support.paths import TINY, TINY_SCHEDULE

STATE = "uagv/v2/LMAS/{}/state"


def test_a_broker_restart_mid_run_loses_nothing_and_does_nothing_twice(
    broker: Broker, caplog: pytest.LogCaptureFixture
) -> None:
    def restart(recorder: Recorder) -> None:
        recorder.wait(lambda r: r.count.get("order", 0) >= 6)
        broker.restart(down_s=2.0)  # 200 simulated s: orders end unheard meanwhile

    caplog.set_level(logging.WARNING)
    schedule = Schedule.read(TINY_SCHEDULE)
    record, world, recorder, case = execute(broker.url, TINY, schedule, 100.0, during=restart)
    check_run(record, world, recorder, case)
    # master control saw the restart; the wills the broker published as it went down (as
    # many as reached us before our own connection closed) were no unit failures
    assert "lost the connection to" in caplog.text and "connected again to" in caplog.text
    # and asked the vehicles their state again: beyond the one request each on connecting
    assert recorder.count["instantActions"] > len(case.equipment)


def _inject(recorder: Recorder, url: str) -> None:
    """Once rt1_1 has reported a few states, publish the bad messages on vehicles' topics."""
    rt1_1 = STATE.format("rt1_1")
    recorder.wait(lambda r: r.last.get(rt1_1, {}).get("headerId", 0) >= 3)
    with recorder.lock:
        real = dict(recorder.last[rt1_1])
    client = MqttClient(MqttSettings.from_url(url, env={}, client_id="intruder"))
    client.connect()
    try:
        client._client.publish(rt1_1, b"{not json")
        client.publish(rt1_1, real | {"serialNumber": "rt1_2"})
        client.publish(rt1_1, real | {"headerId": 0})
        unknown = {"actionId": "ghost-1", "actionType": "pick", "actionStatus": "FINISHED"}
        spare = real | {"serialNumber": "rt1_SPARE_1", "headerId": 10**6, "orderId": ""}
        client.publish(STATE.format("rt1_SPARE_1"), spare | {"actionStates": [unknown]})
    finally:
        client.close()


def test_bad_messages_are_logged_and_ignored_and_the_run_goes_on(
    broker: Broker, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING)
    record, world, recorder, case = execute(
        broker.url,
        TINY,
        Schedule.read(TINY_SCHEDULE),
        100.0,
        during=lambda r: _inject(r, broker.url),
    )
    check_run(record, world, recorder, case)
    assert recorder.not_json == [STATE.format("rt1_1")]
    log = caplog.text
    assert "ignored state of LMAS/rt1_1: not JSON" in log
    assert "ignored state of LMAS/rt1_1: $.serialNumber: const" in log
    assert "ignored state of LMAS/rt1_1: $.headerId: not newer (0, the last one heard" in log
    assert "of LMAS/rt1_SPARE_1: $.actionStates[].actionId: unknown 'ghost-1'" in log
