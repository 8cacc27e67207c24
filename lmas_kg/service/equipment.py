"""Equipment changes while the factory runs (issue 14, item 6; R1 update_system_knowledge):
a unit added (`POST /equipment`), a unit out for a maintenance window (`POST
/equipment/{id}/maintenance`), returned early (`DELETE .../maintenance`), and the units with
their states and windows (`GET /equipment`).

Each change is validated first (nothing is stored when it is refused), recorded as a
`hol:EquipmentChange` event (`equipment_changes.py`) and, while a plan is in force and its
run has not finished, followed by a planning job: planned live from the execution's state
during a run (`live_replan.py` plans around every window in force), from scratch before one.

A window is planned as the planner can express it: the unit keeps what it is committed to
in the frozen zone, then takes no new work from the re-plan until `until_s` (also before a
later `from_s`: the planner knows when a unit is free, not a gap in its availability); a
re-plan at `until_s` (a wake-up on the run's clock, when the window ends before the plan in
force does) gives it work again, the run standing while the planner works.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable
from typing import Any

from lmas_kg.disruption.state import withheld
from lmas_kg.holons import hms
from lmas_kg.knowledge import loading
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.planning.problem import PlanningProblem, PlanningState
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.equipment_changes import (
    ADDED,
    MAINTENANCE,
    RETURNED,
    Window,
    changes,
    record_change,
    windows,
    withheld_units,
)
from lmas_kg.service.errors import Conflict, NotFound
from lmas_kg.service.jobs import Job
from lmas_kg.service.live_replan import (
    REPLAN,
    capture,
    in_force,
    plan_end_s,
    replan_now,
)
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.system_knowledge import SystemKnowledge
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.physics import cell_of

MAINTENANCE_BODY = "maintenance"  # the source a window's violations name


class Equipment:
    """The equipment of the case and its changes; `replan` queues a planning job."""

    def __init__(
        self,
        store: KnowledgeStore,
        simulation: Simulation,
        knowledge: SystemKnowledge,
        config: ServiceConfig,
        changes_lock: threading.Lock,
        replan: Callable[[], Job],
    ) -> None:
        self._store = store
        self._config = config
        self._simulation = simulation
        self._knowledge = knowledge
        self._changes = changes_lock
        self._replan = replan

    def units(self) -> dict[str, Any]:
        """Every unit with its type, kind, cell, holon state and maintenance window, and
        every change made."""
        case = self._knowledge.case()
        kinds = {e.id: e.kind for e in case.equipment_types}
        with self._simulation.exclusive():
            now = self._simulation.now()
            holons = {v.controls: v for v in hms.snapshot(self._store).values() if v.controls}
            found, made = windows(self._store), changes(self._store)
        added = {c["unit"] for c in made if c["kind"] == ADDED}
        out = []
        for u in case.equipment:
            holon = holons.get(ns.instance_iri("equipment", u.id))
            window = found.get(u.id)
            out.append(
                {
                    "id": u.id,
                    "equipment_type": u.equipment_type,
                    "kind": kinds.get(u.equipment_type),
                    "location": list(u.location),
                    "added": u.id in added,
                    "state": None if holon is None else holon.state,
                    "cell": None
                    if holon is None or holon.location is None
                    else list(cell_of(holon.location)),
                    "maintenance": None if window is None else window.to_json(),
                    "available": window is None or not window.from_s <= now < window.until_s,
                }
            )
        return {"time_s": now, "units": out, "changes": made}

    def add(self, entry: Any, *, requested_by: str) -> dict[str, Any]:
        """Add one unit (an assembly_equipment.json entry), validated as the file is."""
        with self._changes, self._simulation.exclusive() as ex:
            _, unit = loading.add_equipment_unit(self._store, entry)
            cause = f"unit {unit.id} of type {unit.equipment_type} added at {list(unit.location)}"
            change = record_change(
                self._store,
                ADDED,
                unit.id,
                self._simulation.now(),
                requested_by=requested_by,
                cause=cause,
            )
            planned = self._plan_follows(ex)
        return {"unit": unit.to_json(), "change": change, "job": self._job(planned)}

    def maintenance(self, unit_id: str, body: Any, *, requested_by: str) -> dict[str, Any]:
        """Take a unit out for the window `body` gives (`from_s` omitted: now)."""
        with self._changes, self._simulation.exclusive() as ex:
            case = self._knowledge.case()
            unit = self._station_unit(case, unit_id)
            now = self._simulation.now()
            window = _window(body, now)
            self._refuse_too_few(ex, case, unit_id, unit)
            cause = f"maintenance of {unit_id} from {window.from_s:g} s to {window.until_s:g} s"
            change = record_change(
                self._store, MAINTENANCE, unit_id, now, requested_by=requested_by,
                cause=cause, window=window,
            )  # fmt: skip
            planned = self._plan_follows(ex)
            # a wake-up past the plan's end would keep a finished run from finishing
            if (
                planned
                and ex is not None
                and _under_way(ex)
                and window.until_s < plan_end_s(in_force(ex).schedule)
            ):
                ex.clock.at(window.until_s, self._window_ended, unit_id, window.until_s)
        return {"change": change, "job": self._job(planned)}

    def end_maintenance(self, unit_id: str, *, requested_by: str) -> dict[str, Any]:
        """End a unit's maintenance window now (a window not begun yet is cancelled)."""
        with self._changes, self._simulation.exclusive() as ex:
            case = self._knowledge.case()
            self._station_unit(case, unit_id)
            now = self._simulation.now()
            window = windows(self._store).get(unit_id)
            if window is None or window.until_s <= now:
                raise Conflict(
                    "not-in-maintenance",
                    f"Unit {unit_id} has no maintenance window in force at t = {now:.1f} s: "
                    f"POST /equipment/{unit_id}/maintenance takes it out.",
                )
            change = record_change(
                self._store, RETURNED, unit_id, now, requested_by=requested_by,
                cause=f"{unit_id} returned from maintenance at {now:g} s",
            )  # fmt: skip
            planned = self._plan_follows(ex)
        return {"change": change, "job": self._job(planned)}

    # -- helpers --------------------------------------------------------------------------

    @staticmethod
    def _station_unit(case: Case, unit_id: str) -> str:
        """The type of station-building unit `unit_id`; 404 when there is none, 422 for a
        transporter (the planner does not take transporters out of service)."""
        unit = next((u for u in case.equipment if u.id == unit_id), None)
        if unit is None:
            raise NotFound("equipment", f"There is no equipment unit {unit_id!r}.")
        if case.equipment_type(unit.equipment_type).is_transporter:
            message = (
                f"{unit_id} is a transporter: maintenance windows are for the units that form "
                "stations."
            )
            raise InvalidInput([Violation(MAINTENANCE_BODY, "/", "station-equipment", message)])
        return unit.equipment_type

    def _refuse_too_few(self, ex: Execution | None, case: Case, unit_id: str, type_id: str) -> None:
        """409 when the work still to do cannot be planned without the unit (and the units
        already out): a type left with too few units for a station type some operation
        needs. The state is the execution's now, or the empty one before a run."""
        if _under_way(ex):
            assert ex is not None
            state = capture(ex, case, REPLAN, ex.now).state
        else:
            state = PlanningState(failed_units=withheld_units(self._store, 0.0))
        problem = PlanningProblem.from_case(case, withheld(state, {unit_id}))
        reasons = problem.infeasibility_reasons()
        if reasons:
            raise Conflict(
                "too-few-units",
                f"Taking {unit_id} out leaves too few units of type {type_id} for the remaining "
                f"work: {'; '.join(reasons)}.",
                fields={"unit": unit_id, "equipment_type": type_id, "needed_by": reasons},
            )

    def _plan_follows(self, ex: Execution | None) -> bool:
        """Is a change re-planned: a plan is in force and its run has not finished?"""
        from lmas_kg.planning.plan_graph import read_schedule

        if ex is not None and ex.finished:
            return False
        return ex is not None or read_schedule(self._store) is not None

    def _job(self, planned: bool) -> str | None:
        """The id of the planning job queued for a change (after its locks are let go: the
        job takes them), None when it is not re-planned."""
        return self._replan().id if planned else None

    def _window_ended(self, unit_id: str, until_s: float) -> None:
        """The run's clock reached the end of `unit_id`'s window: re-planned at once with
        the unit back (the run stands while the planner works and is charged for it, as a
        reorganisation is), unless the window was ended or changed meanwhile or the run has
        nothing left to do. Called by the clock, the simulation held."""
        sim = self._simulation
        ex = sim.execution
        window = windows(self._store).get(unit_id)
        if ex is None or window is None or abs(window.until_s - until_s) > 1e-6:
            return
        if ex.clock.next_time() is None:  # the run is over: nothing to give it
            return
        case = dataclasses.replace(loading.read_case(self._store), name=ex.case.name)
        config = self._config
        outcome = replan_now(
            ex, case, REPLAN, time_limit_s=min(config.live_time_limit_s, config.plan_time_limit_s),
            threads=config.plan_threads, charge_factor=config.live_charge_factor,
        )  # fmt: skip
        if outcome.plan is not None:
            sim.plan_replaced(outcome.plan)


def _under_way(ex: Execution | None) -> bool:
    return ex is not None and ex.configured and not ex.finished


def _window(body: Any, now: float) -> Window:
    """The window of a maintenance request; 422 naming the field when it is not one."""

    def bad(field: str, rule: str, message: str) -> InvalidInput:
        return InvalidInput([Violation(MAINTENANCE_BODY, f"/{field}", rule, message)])

    if not isinstance(body, dict):
        raise InvalidInput(
            [Violation(MAINTENANCE_BODY, "/", "window-object", "The body is an object.")]
        )
    values: dict[str, float] = {}
    for field in ("from_s", "until_s"):
        x = body.get(field)
        x = now if x is None and field == "from_s" else x
        if field == "until_s" and x is None:
            raise bad(field, "required", "until_s (simulated seconds) is required.")
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise bad(field, "seconds", f"{field} is a number of simulated seconds, not {x!r}.")
        values[field] = float(x)
    if values["from_s"] < now - 1e-9:
        raise bad("from_s", "window-not-past", f"from_s ({values['from_s']:g}) is before now "
                  f"(t = {now:g} s): a window begins now or later.")  # fmt: skip
    if values["until_s"] <= values["from_s"]:
        raise bad("until_s", "window-order", f"until_s ({values['until_s']:g}) is not after "
                  f"from_s ({values['from_s']:g}).")  # fmt: skip
    return Window(values["from_s"], values["until_s"])
