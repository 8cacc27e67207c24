"""The plan in force (R44, R46): read, loaded from a saved schedule once the case's validity
rules pass, or put in force by a planning job."""

from __future__ import annotations

import threading
from typing import Any

from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.errors import NotFound
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.system_knowledge import SystemKnowledge

SCHEDULE_FILE = "schedule.json"
_SHAPE_ERRORS = (TypeError, KeyError, ValueError, AttributeError)


class Plans:
    def __init__(
        self,
        store: KnowledgeStore,
        simulation: Simulation,
        knowledge: SystemKnowledge,
        changes: threading.Lock,
    ) -> None:
        self._store = store
        self._simulation = simulation
        self._knowledge = knowledge
        self._changes = changes

    def schedule(self) -> Schedule:
        from lmas_kg.planning.plan_graph import read_schedule

        schedule = read_schedule(self._store)
        if schedule is None:
            raise NotFound("no-schedule", "There is no schedule yet: submit an order or load one.")
        return schedule

    def load(self, content: Any) -> Schedule:
        """Check a saved schedule against the case's validity rules, then make it the plan
        in force (nothing is stored when a rule is broken)."""
        from lmas_kg.planning.checker import check_schedule

        if not isinstance(content, dict):
            raise InvalidInput(
                [Violation(SCHEDULE_FILE, "/", "schedule-object", "A schedule is an object.")]
            )
        try:
            schedule = Schedule.from_json(content)
        except _SHAPE_ERRORS as exc:
            raise InvalidInput([_shape_violation(exc)]) from None
        case = self._knowledge.case()
        try:
            found = check_schedule(case, schedule)
        except _SHAPE_ERRORS as exc:
            raise InvalidInput([_shape_violation(exc)]) from None
        if found:
            raise InvalidInput(
                Violation(SCHEDULE_FILE, v.subject, v.rule, v.message) for v in found
            )
        self.put_in_force(schedule)
        return self.schedule()

    def put_in_force(self, schedule: Schedule) -> None:
        """Make `schedule` the plan in force for all holons; the execution of the old plan
        goes."""
        from lmas_kg.planning.plan_graph import store_schedule

        with self._changes:
            self._simulation.reset()
            store_schedule(self._store, schedule)


def _shape_violation(exc: Exception) -> Violation:
    return Violation(SCHEDULE_FILE, "/", "schedule-shape", str(exc))
