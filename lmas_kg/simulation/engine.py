"""An execution: the holons (rules over the store) and the physical world on one clock.

`Execution(store, case)` expects the case in the knowledge graph and the schedule in the
plan graph. `start()` lets the broker configure the holons; `run()` runs to the end (or a
time, or until `pause()`); `reset()` forgets the execution; `set_time(t)` jumps to a
simulated time (forward: runs up to it as fast as possible; backward: reset and replay).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from lmas_kg.holons import broker, equipment, order, part, station, subassembly
from lmas_kg.holons.bus import SimulationStarted
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.floor_account import FloorAccount
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.simulation.clock import Clock
from lmas_kg.simulation.noise import NoiseModel
from lmas_kg.simulation.physics import World

RULE_MODULES = (order, station, equipment, subassembly, part)
# what builds the physical side on the execution's clock: the simulation's World by
# default, or a device adapter (lmas_kg.devices) the entry point hands in
WorldFactory = Callable[[Clock, Case], FloorAccount]


class Execution:
    def __init__(
        self,
        store: KnowledgeStore,
        case: Case,
        *,
        noise: NoiseModel | None = None,
        speed: float | None = None,
        world: WorldFactory | None = None,
    ) -> None:
        self.store = store
        self.case = case
        self.noise = noise
        self._world = world or (lambda clock, case: World(clock, case, self.noise))
        self.clock = Clock(speed)
        self.wall_time_s = 0.0
        # called after every (re)build with the execution, e.g. the switch mechanism holon
        # of lmas_kg.disruption re-arming its failures on a reset
        self.build_hooks: list[Callable[[Execution], None]] = []
        # the switch mechanism holon (lmas_kg.disruption.SwitchMechanism) once failures are
        # injected; Any: this layer is below the one that defines it
        self.disruptions: Any = None
        self._build()

    def _build(self) -> None:
        self.world = self._world(self.clock, self.case)
        self.system = HolonSystem(self.store, self.clock, self.world)
        self.system.subscribe(SimulationStarted, self._running)
        for module in RULE_MODULES:
            module.register(self.system)
        self.configured = False
        for hook in self.build_hooks:
            hook(self)

    def _running(self, _: SimulationStarted) -> None:
        self.system.running = True

    # -- control (R41) ---------------------------------------------------------

    def start(self) -> None:
        """Configure the holons from the plan (broker) and put the simulation start at 0."""
        if self.configured:
            return
        t0 = time.perf_counter()
        self.store.clear_graph(ns.EXECUTION_GRAPH)
        self.clock.at(0.0, self.system.bus.publish, SimulationStarted(0.0))
        self.world.bind(self.system.local, self.system.bus.publish)
        broker.configure(self.system)
        self.configured = True
        self.wall_time_s += time.perf_counter() - t0

    def run(self, until: float | None = None) -> None:
        self.start()
        t0 = time.perf_counter()
        try:
            self.clock.run(until)
        finally:
            self.wall_time_s += time.perf_counter() - t0

    def pause(self) -> None:
        """Stop `run()` after the current event (from a callback or another thread); `run()`
        again resumes."""
        self.clock.pause()

    def reset(self) -> None:
        self.clock.reset()
        self.store.clear_graph(ns.EXECUTION_GRAPH)
        self.wall_time_s = 0.0
        self._build()

    def set_time(self, t: float) -> None:
        if t < self.clock.now:
            self.reset()
        self.start()
        t0 = time.perf_counter()
        try:
            self.clock.advance_to(t)
        finally:
            self.wall_time_s += time.perf_counter() - t0

    # -- state -----------------------------------------------------------------

    @property
    def now(self) -> float:
        return self.clock.now

    @property
    def finished(self) -> bool:
        return self.configured and self.clock.next_time() is None

    @property
    def transitions(self) -> int:
        return self.system.writer.count
