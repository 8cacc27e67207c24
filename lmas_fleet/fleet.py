"""The fleet: one vehicle per unit of the case, each with its own MQTT connection, all
driven by one asyncio loop in a background thread (`start`, `stop`)."""

from __future__ import annotations

import asyncio
import logging
import random
import threading
from dataclasses import dataclass

from lmas_fleet import protocol
from lmas_fleet.case_files import FleetCase, UnitSpec
from lmas_fleet.link import Broker, Link
from lmas_fleet.timing import Clock, Noise
from lmas_fleet.vehicle import Vehicle

log = logging.getLogger(__name__)
FAILURE_MODES = ("fatal", "offline", "broken")


@dataclass(frozen=True)
class Failure:
    """`UNIT@t=SECONDS[:MODE]`: at that simulated time the unit reports a FATAL error
    (`fatal`, the default), goes OFFLINE in order (`offline`), or loses its connection so
    the broker publishes its last will CONNECTIONBROKEN (`broken`)."""

    unit: str
    at_s: float
    mode: str = "fatal"

    @classmethod
    def parse(cls, spec: str) -> Failure:
        unit, _, rest = spec.partition("@t=")
        when, _, mode = rest.partition(":")
        try:
            at_s = float(when)
        except ValueError:
            at_s = -1.0
        if not unit or at_s < 0 or (mode or "fatal") not in FAILURE_MODES:
            raise ValueError(
                f"--fail {spec!r}: expected UNIT@t=SECONDS[:{'|'.join(FAILURE_MODES)}]"
            )
        return cls(unit, at_s, mode or "fatal")


@dataclass(frozen=True)
class FleetOptions:
    broker: Broker
    interface: str = "uagv"
    speed: float = 1.0
    noise_cv: float = 0.0
    seed: int = 0
    failures: tuple[Failure, ...] = ()
    state_interval_s: float = 30.0  # real seconds; VDA 5050 6.10: at the latest every 30 s


class Fleet:
    def __init__(self, case: FleetCase, options: FleetOptions) -> None:
        known = {u.unit_id for u in case.units}
        for failure in options.failures:
            if failure.unit not in known:
                raise ValueError(f"--fail {failure.unit}: no such unit in the case")
        self.case, self.options = case, options
        self.clock = Clock(options.speed)
        self.vehicles: dict[str, Vehicle] = {}
        self._links: dict[str, Link] = {}
        self._thread = threading.Thread(target=self._main, name="lmas-fleet", daemon=True)
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping: asyncio.Event | None = None

    def start(self, timeout_s: float = 30.0) -> None:
        """Connect every vehicle and start them; raises what stopped a connection."""
        self._thread.start()
        self._ready.wait(timeout_s)
        if self._error is not None:
            self._thread.join()
            raise self._error

    def stop(self) -> None:
        """Every vehicle still connected goes OFFLINE and disconnects."""
        if self._thread.ident is None:  # never started
            return
        if self._loop is not None and self._stopping is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stopping.set)
        self._thread.join(timeout=30)

    def inject(self, unit_id: str, mode: str) -> None:
        """The failure `mode` of `unit_id`, now (called on the fleet's loop)."""
        vehicle, link = self.vehicles[unit_id], self._links[unit_id]
        log.warning("%s: injected failure %s at t=%.1f s", unit_id, mode, self.clock.now_s())
        if mode == "fatal":
            vehicle.fail(f"injected failure at t={self.clock.now_s():.1f} s")
        elif mode == "offline":
            vehicle.send("connection", protocol.connection(vehicle.headers, "OFFLINE"), 1, True)
            vehicle.stop()
            link.close()
        else:
            vehicle.stop()
            link.break_off()

    def _main(self) -> None:
        asyncio.run(self._run())

    async def _run(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stopping = asyncio.Event()
        rng = random.Random(self.options.seed)
        try:
            for unit in self.case.units:
                self._connect(unit, Noise(self.options.noise_cv, random.Random(rng.random())))
        except (ConnectionError, OSError) as error:
            self._error = error
        finally:
            self._ready.set()
        if self._error is None:
            tasks = [asyncio.create_task(v.run()) for v in self.vehicles.values()]
            tasks += [asyncio.create_task(self._heartbeat(v)) for v in self.vehicles.values()]
            tasks += [asyncio.create_task(self._fail_later(f)) for f in self.options.failures]
            await self._stopping.wait()
            for task in tasks:
                task.cancel()
        self._disconnect()

    def _connect(self, unit: UnitSpec, noise: Noise) -> None:
        assert self._loop is not None
        interface, loop = self.options.interface, self._loop

        def publish(name: str, payload: protocol.Json, qos: int, retain: bool) -> None:
            link.publish(protocol.topic(interface, unit, name), payload, qos, retain)

        vehicle = Vehicle(unit, self.case, self.clock, noise, publish)
        will = protocol.connection(vehicle.headers, "CONNECTIONBROKEN")
        link = Link(
            self.options.broker,
            unit.serial_number,
            (protocol.topic(interface, unit, "connection"), will),
        )
        mine = [protocol.topic(interface, unit, n) for n in ("order", "instantActions")]

        def deliver(topic: str, raw: bytes) -> None:
            loop.call_soon_threadsafe(vehicle.on_message, topic.rsplit("/", 1)[-1], raw)

        def back() -> None:
            loop.call_soon_threadsafe(vehicle.announce)

        link.connect(mine, deliver, back)
        self.vehicles[unit.unit_id], self._links[unit.unit_id] = vehicle, link
        vehicle.announce()
        log.info("%s: online as %s/%s", unit.unit_id, unit.manufacturer, unit.serial_number)

    async def _heartbeat(self, vehicle: Vehicle) -> None:
        while not vehicle.stopped:
            await asyncio.sleep(self.options.state_interval_s)
            vehicle.report()

    async def _fail_later(self, failure: Failure) -> None:
        await asyncio.sleep(max(0.0, failure.at_s - self.clock.now_s()) / self.clock.speed)
        self.inject(failure.unit, failure.mode)

    def _disconnect(self) -> None:
        for unit_id, vehicle in self.vehicles.items():
            if not vehicle.stopped:
                vehicle.send("connection", protocol.connection(vehicle.headers, "OFFLINE"), 1, True)
                vehicle.stop()
                self._links[unit_id].close()
