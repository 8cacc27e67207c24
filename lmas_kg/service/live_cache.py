"""The views of the live state, each computed once per version of that state, however many
viewers read it.

An operator page polls the snapshot, the holons, the orders and the run record; fifty pages
polling during a run asked for fifty identical computations under the simulation's lock. A
`LiveVersion` names a state of everything those views show: the store's version (every
write moves it), the simulation's control state and speed, and the execution's event clock
(`Execution.now`, which moves only with the execution; a paced run's wall-clock estimate
between events is not part of any cached view: `GET /simulation` has it). A view is built
once per version and the same object handed to every reader of that version: readers must
not change it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar, cast

from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.live_simulation import Simulation

T = TypeVar("T")
MAX_VIEWS = 64  # named views kept (a name per query, e.g. `holons?kind=K`): the newest


@dataclass(frozen=True)
class LiveVersion:
    """One state of the live views: equal versions, equal views."""

    store: int
    state: str
    speed: float | None
    time_s: float  # the execution's event clock

    def token(self) -> str:
        """An opaque token of this version (an ETag's value: no spaces, no quotes)."""
        speed = "max" if self.speed is None else f"{self.speed:g}"
        return f"{self.store}-{self.state}-{speed}-{self.time_s!r}"


class LiveCache:
    """The latest build of each named view with the version it was built at."""

    def __init__(self, store: KnowledgeStore, simulation: Simulation) -> None:
        self._store = store
        self._simulation = simulation
        self._views: dict[str, tuple[LiveVersion, Any]] = {}

    def version(self) -> LiveVersion:
        """The version now: attribute reads only, no lock (a reader may see a command half
        applied; `view` reads it again under the simulation's lock before it builds)."""
        sim = self._simulation
        ex = sim.execution
        return LiveVersion(self._store.version, sim.state, sim.speed, 0.0 if ex is None else ex.now)

    def view(self, name: str, build: Callable[[], T]) -> T:
        """View `name` at the current version: the object built for it when there is one
        (no lock taken), else `build()`'s, built once with the simulation held still (the
        readers that came meanwhile wait for it and get the same object). A build that
        raises is not kept."""
        cached = self._views.get(name)
        if cached is not None and cached[0] == self.version():
            return cast(T, cached[1])
        with self._simulation.exclusive():
            version = self.version()  # before the build: a write during it moves it on
            cached = self._views.get(name)
            if cached is not None and cached[0] == version:
                return cast(T, cached[1])
            value = build()
            self._views.pop(name, None)
            self._views[name] = (version, value)
            while len(self._views) > MAX_VIEWS:
                del self._views[next(iter(self._views))]
            return value
