"""The clock of a paced run as the operator sees it (`Simulation.now`, `status`)."""

from __future__ import annotations

import time

from lmas_kg.service.facade import Service
from support.live import start_planned, wait


def test_a_paused_run_never_reads_earlier_than_the_running_one(service: Service):
    start_planned(service)
    sim = service.simulation
    sim.start(40.0)
    wait(lambda: sim.now() > 20.0)
    for _ in range(5):  # pauses between events and at them
        shown = sim.now()
        sim.pause()
        paused = sim.status()["time_s"]
        assert paused >= round(shown, 3) - 1e-3
        with sim.exclusive() as ex:
            assert ex is not None and abs(ex.now - paused) < 1e-3
        sim.start(40.0)
        time.sleep(0.2)
    sim.pause()
