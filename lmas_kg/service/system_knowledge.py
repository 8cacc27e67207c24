"""The system knowledge (R1, R22: update_system_knowledge): the seven files of a case put,
loaded from a shipped example or generated, read back and summarised."""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import Any

from lmas_kg.knowledge import loading
from lmas_kg.knowledge.case import FILES, Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.service import heap
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.errors import Conflict, NotFound
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.queries import render
from lmas_kg.service.records import IDLE_SIMULATION, simulation_update


class SystemKnowledge:
    """The case in the knowledge graph. A new case ends the old one's plan and execution;
    `generation` counts the cases loaded, so that a plan of an older one is not stored."""

    def __init__(
        self,
        store: KnowledgeStore,
        config: ServiceConfig,
        simulation: Simulation,
        changes: threading.Lock,
    ) -> None:
        self._store = store
        self._config = config
        self._simulation = simulation
        self._changes = changes
        self.generation = 0

    def put(self, files: Mapping[str, Any]) -> dict[str, Any]:
        """Validate the seven files and make them the system knowledge (nothing is stored
        when any violation is found). The plan and the execution of the old case go."""
        unknown = sorted(set(files) - set(FILES))
        if unknown:
            raise InvalidInput(
                Violation(name, "/", "known-file", f"{name!r} is not one of the seven files.")
                for name in unknown
            )
        return self._replace_case(lambda store: loading.load_case(store, dict(files)))

    def examples(self) -> list[str]:
        """The names of the shipped example cases."""
        folder = self._config.examples_dir
        if not folder.is_dir():
            return []
        return sorted(d.name for d in folder.iterdir() if all((d / f).is_file() for f in FILES))

    def load_example(self, name: str) -> dict[str, Any]:
        if name not in self.examples():
            raise NotFound("example", f"There is no example case {name!r}.")
        folder = self._config.examples_dir / name
        return self._replace_case(lambda store: loading.load_case(store, folder))

    @staticmethod
    def benchmark_cases() -> list[str]:
        from lmas_kg.generator.cases import CASE_IDS

        return list(CASE_IDS)

    def generate(self, case_id: str, seed: int = 0) -> dict[str, Any]:
        """Generate benchmark case `case_id` (thesis tables 13/14) with `seed` and load it."""
        from lmas_kg.generator.cases import benchmark_case
        from lmas_kg.generator.generate import generate
        from lmas_kg.generator.params import GeneratorError

        try:
            case = generate(benchmark_case(case_id).params(), seed, name=case_id)
        except GeneratorError as exc:
            raise InvalidInput(
                [Violation("generator", "/case", "benchmark-case", str(exc))]
            ) from None
        return self._replace_case(lambda store: loading.load_case(store, case))

    def files(self) -> dict[str, Any]:
        """The seven files as the knowledge graph holds them (R22, read back)."""
        return self.case().to_json_files()

    def case(self) -> Case:
        """The case loaded (`NotFound` when there is none)."""
        try:
            return loading.read_case(self._store)
        except LookupError:
            raise NotFound("no-case", "No case is loaded: PUT /knowledge first.") from None

    def summary(self) -> dict[str, Any]:
        return knowledge_summary(self.case())

    def _replace_case(self, load: Callable[[KnowledgeStore], Case]) -> dict[str, Any]:
        """Make the case `load` validates and stores the system knowledge. The old case's
        plan and execution go in the same transaction as the new case comes (a crash
        leaves one case or the other, never a new case with an old plan); an input that
        is rejected changes nothing, not even a running simulation."""
        with self._changes, self._simulation.held():  # held still while the input is checked
            with self._store.transaction() as unit:
                case = load(unit)  # a rejected input is answered first, with its violations
                self._refuse_during_a_run()  # raising here discards the unit of work
                unit.update(render("end_plan_and_execution"))
                unit.update(simulation_update(IDLE_SIMULATION))
            self.generation += 1
            self._simulation.reset()
        loading.prepare_orders(self._store)  # the first order is answered as fast as the next
        if self._config.settle_heap:
            heap.settle()
        return knowledge_summary(case)

    def _refuse_during_a_run(self) -> None:
        """A new case would end the run of the plan in force: refused while one is under way
        (running or paused, not finished); a reset or the run's end allows it again."""
        sim = self._simulation
        with sim.exclusive() as ex:
            if ex is None or not ex.configured or ex.finished:
                return
            raise Conflict(
                "run-in-progress",
                f"A run of the plan in force is under way ({sim.state} at t = {ex.now:.1f} s): "
                "a new case would end it. Reset the simulation first (POST /simulation/reset), "
                "or let the run finish.",
            )


def knowledge_summary(case: Case) -> dict[str, Any]:
    return {
        "case": case.name,
        "shop_floor": case.shop_floor.id,
        "part_types": len(case.part_types),
        "assembly_types": [a.id for a in case.assembly_types],
        "equipment_types": len(case.equipment_types),
        "station_types": len(case.station_types),
        "equipment_units": len(case.equipment),
        "orders": [o.id for o in case.orders.orders],
        "assemblies": len(case.assemblies()),
    }
