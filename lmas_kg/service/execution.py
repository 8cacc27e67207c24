"""The execution under operator control (R35, R41; UC2): start, pause, reset, the simulated
time, the holons' operator commands, injected failures, the run record, and the recovery of an
execution a previous process left."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote

from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.errors import Conflict, NotFound, ServiceError
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.records import load_simulation_state, save_simulation_state
from lmas_kg.service.views import Views

if TYPE_CHECKING:
    from lmas_kg.holons.context import HolonSystem

log = logging.getLogger(__name__)


class ExecutionControl:
    def __init__(
        self,
        store: KnowledgeStore,
        config: ServiceConfig,
        simulation: Simulation,
        views: Views,
    ) -> None:
        self._store = store
        self._config = config
        self._simulation = simulation
        self._views = views

    # -- the simulation (R41) ------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        return self._simulation.status()

    def start(self, speed: float | None = None, *, paced: bool = True) -> dict[str, Any]:
        self._simulation.start(speed or self._config.default_speed if paced else None)
        return self._simulation.status()

    def pause(self) -> dict[str, Any]:
        self._simulation.pause()
        return self._simulation.status()

    def reset(self) -> dict[str, Any]:
        self._simulation.reset()
        return self._simulation.status()

    def set_time(self, time_s: float) -> dict[str, Any]:
        if time_s < 0:
            raise InvalidInput([Violation("request", "/time_s", "time-nonnegative",
                                          "The simulated time cannot be negative.")])  # fmt: skip
        self._simulation.set_time(time_s)
        return self._simulation.status()

    def record(self) -> dict[str, Any]:
        """The run record so far (execution.md): planned vs executed per operation (with
        failures: the disruptions, and the executed schedule as re-planned or fixed)."""
        from lmas_kg.simulation.record import build_record

        sim = self._simulation
        with sim.exclusive() as ex:
            if ex is None or sim.plan is None:
                raise NotFound("no-execution", "Nothing is being executed.")
            if ex.disruptions is not None:
                from lmas_kg.disruption.record import build_disruption_record

                record = build_disruption_record(ex, ex.disruptions).to_json()
                handled = {
                    v["injected"]: v for v in sim.disruption_views() if v["status"] != "armed"
                }
                record["disruptions"] = [
                    handled.get(d.get("injected"), d) for d in record["disruptions"]
                ]
            else:
                record = build_record(ex, sim.plan).to_json()
            record["simulation"] = sim.status(at_event=True)
            return record

    # -- the holons' operator services (R35, R37; thesis figures 36 and 45) -----------------

    def holon_command(self, holon_id: str, command: str) -> dict[str, Any]:
        """Operator service `command` on holon `holon_id`: order holons (one per assembly,
        the command acting on that assembly's route only) pause, unpause, replan,
        update_schedule; station holons pause, unpause, resetup, replan,
        update_schedule; equipment holons abort. Each is accepted only in a state that
        allows it (`hms.holon_allows`); otherwise a `Conflict` naming the state and the
        services allowed now, nothing changed."""
        from lmas_kg.holons import hms

        with self._simulation.exclusive() as ex:
            view = self._views.find_holon(holon_id)
            kind = hms.KIND_OF_CLASS.get(view["kind"]) if view["controls"] else None
            services = hms.COMMANDS.get(kind or "", {})
            if command not in services:
                have = ", ".join(services) or "none"
                raise Conflict(
                    "holon-command",
                    f"{holon_id} is a {view['kind']}: it has no service {command!r} "
                    f"(its services: {have}).",
                    fields={"allowed": list(services)},
                )
            if ex is None or not ex.configured:
                raise Conflict("simulation-not-started", "Start the simulation first.")
            assert kind is not None
            allowed = hms.holon_allows(ex.system, kind, view["holon"], view["state"])
            if command not in allowed:
                refused = hms.CommandRefused(holon_id, view["state"], allowed)
                raise Conflict(
                    "illegal-transition",
                    str(refused),
                    fields={"state": view["state"], "allowed": allowed},
                )
            thing = unquote(view["controls"].rsplit("/", 1)[-1])
            if kind == "equipment":
                self._abort(thing)
            else:
                self._carry_out(ex.system, kind, command, thing)
            return self._views.find_holon(holon_id)

    @staticmethod
    def _carry_out(system: HolonSystem, kind: str, command: str, thing: str) -> None:
        from lmas_kg.holons import hms
        from lmas_kg.holons.transitions import IllegalTransition

        try:
            hms.ACTIONS[kind][command](system, thing)
        except (IllegalTransition, KeyError) as exc:
            raise Conflict("illegal-transition", str(exc)) from None

    def _abort(self, unit: str) -> None:
        """abort(): the unit's activity is stopped. The equipment state model's only way
        out of IN_MOTION, SETUP and IN_PROCESS that is not the activity's end is FAILURE, so
        the abort is a failure of the unit now, handed to the disruption layer with the
        default strategy (AUTO); an operation running in its station finishes first
        (SA21), as for any failure."""
        self._simulation.inject(unit, None, "AUTO")

    # -- disruptions (UC2: failure injection, the switch mechanism holon) ----------------

    def inject_disruption(
        self, unit: str, at: float | str | None = None, strategy: str = "AUTO"
    ) -> dict[str, Any]:
        """Fail equipment unit `unit` of the execution of the plan in force (`at`: None for
        now, simulated seconds, or an operation id: at its end; `strategy`: LOCAL_FIX,
        REORGANIZATION or AUTO). The failure is recorded with the simulation's control
        state, with the switch mechanism's decisions as they are taken, so a restart
        replays the same run. Returns the disruption's record (its status says whether it
        is handled yet)."""
        return self._simulation.inject(unit, at, strategy)

    def disruptions(self) -> list[dict[str, Any]]:
        return self._simulation.disruption_views()

    def disruption(self, ident: int) -> dict[str, Any]:
        return self._simulation.disruption_view(ident)

    # -- recovery ------------------------------------------------------------------------

    def resume(self) -> None:
        """Replay the execution a previous process left (deterministic) up to its last
        committed time, and carry on as it was (running at its speed, paused, finished).

        The replay rewrites the execution graph from the start, so the time it replays to
        is recorded first: a crash during the replay leaves a shorter graph, and the next
        start still replays up to the original time."""
        saved = load_simulation_state(self._store)
        if not saved or not saved.get("active"):
            return
        last = self._views.latest_events(limit=1)
        target = max([float(saved.get("time_s") or 0.0)] + [float(e["time_s"]) for e in last])
        try:
            save_simulation_state(self._store, {**saved, "time_s": target})
            self._simulation.resume(saved, target)
        except (ServiceError, LookupError) as exc:
            log.warning("the previous simulation cannot be resumed: %s", exc)
