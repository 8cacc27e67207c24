"""The shop-floor map's model (`GET /floor`; lmas_kg/reporting/floor.py): of the execution
in force (its run record so far: the plan in force, the executed schedule, the failures),
or of the plan alone (the initial positions) when nothing has been executed."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lmas_kg.reporting.floor import floor_model, record_floor_model
from lmas_kg.service.errors import NotFound
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.plans import Plans
from lmas_kg.service.system_knowledge import SystemKnowledge


class FloorView:
    def __init__(
        self,
        knowledge: SystemKnowledge,
        plans: Plans,
        simulation: Simulation,
        record: Callable[[], dict[str, Any]],
    ) -> None:
        self._knowledge = knowledge
        self._plans = plans
        self._simulation = simulation
        self._record = record  # the run record so far (NotFound when nothing executes)

    def model(self) -> dict[str, Any]:
        """The floor model now (`NotFound` when no case is loaded)."""
        ex = self._simulation.execution
        if ex is not None:
            try:
                record = self._record()
            except NotFound:
                pass
            else:
                return record_floor_model(ex.case, record, now_s=record.get("simulated_s"))
        case = self._knowledge.case()
        try:
            plan: dict[str, Any] | None = self._plans.schedule().to_json()
        except NotFound:
            plan = None
        return floor_model(case, plan, None)
