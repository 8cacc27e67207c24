"""The device tests' fixtures: a real Mosquitto broker per test, a master control built
from our VDA 5050 code connected to it, and the fleet simulator for the tiny case."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from lmas_fleet.case_files import read_case
from lmas_fleet.fleet import Failure, Fleet, FleetOptions
from lmas_fleet.link import Broker as FleetBroker
from support.broker import Broker, mosquitto
from support.paths import TINY
from support.vda_master import SPEED, Master, connect_master


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[Broker]:
    with mosquitto(tmp_path) as b:
        yield b


@pytest.fixture
def master(broker: Broker) -> Iterator[Master]:
    m = connect_master(broker.url)
    try:
        yield m
    finally:
        m.client.close()


@pytest.fixture
def start_fleet(broker: Broker) -> Iterator[Callable[..., Fleet]]:
    """Start the fleet of the tiny case (options as keywords: failures, speed, ...)."""
    started: list[Fleet] = []

    def start(case_dir: Path = TINY, failures: tuple[Failure, ...] = (), **options: Any) -> Fleet:
        fleet_options = FleetOptions(
            FleetBroker.from_url(broker.url, env={}),
            failures=failures,
            **({"speed": SPEED} | options),
        )
        fleet = Fleet(read_case(case_dir, "LMAS"), fleet_options)
        fleet.start()
        started.append(fleet)
        return fleet

    yield start
    for fleet in started:
        fleet.stop()
