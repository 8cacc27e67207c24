"""The execution under operator control: a runner thread stepping the simulation, paced or
as fast as possible, with injected failures recorded for a replay after a restart.

One module though long: the runner, the commands and the failure injections share one
execution and one lock (a failure is armed, handled and recorded under the lock the runner
steps with), so they are read together.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any

from lmas_kg.disruption.spec import FailureSpecError, parse_strategy, parse_when
from lmas_kg.knowledge import loading
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.errors import Conflict, NotFound, ServiceError

if TYPE_CHECKING:
    from lmas_kg.disruption import Decision, SwitchMechanism
    from lmas_kg.service.devices import FleetDevices
    from lmas_kg.simulation.engine import Execution

log = logging.getLogger(__name__)
_NOW_EPS_S = 1e-7  # "now" for a failure: just after the last event


class Simulation:
    """The execution (holons + discrete-event simulation) under operator control (R41).

    A runner thread steps the clock event by event, paced at `speed` simulated seconds per
    wall second (or as fast as possible); every step and every command holds `lock`, so a
    command or a read never sees the holons half-way through an event.
    """

    def __init__(
        self,
        store: KnowledgeStore,
        on_change: Callable[[dict[str, Any]], None],
        devices: FleetDevices | None = None,
    ) -> None:
        self.store = store
        self.devices = devices  # the vehicles in place of the simulation's world, when set
        self.lock = threading.RLock()
        self.execution: Execution | None = None
        self.plan: Schedule | None = None
        self.speed: float | None = None
        self.state = "idle"  # idle | running | paused | finished
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake = threading.Event()  # the runner's wait: stop, or a new plan in force
        self._pace: tuple[float, float] = (0.0, 0.0)  # (wall, sim) at the last (re)start
        self._on_change = on_change
        self.error: str | None = None
        # failure injections (POST /disruptions): the requests in order, the armed specs
        # (the same objects the switch mechanism holds), the first-seen decisions' details
        self.disruption_options: dict[str, Any] = {}
        self.injections: list[dict[str, Any]] = []
        self._specs: list[Any] = []
        self._first_seen: dict[int, dict[str, Any]] = {}
        self._noted: tuple[int, int] = (0, 0)

    # -- building ---------------------------------------------------------------------

    def _ensure(self) -> Execution:
        if self.execution is None:
            from lmas_kg.planning.plan_graph import read_schedule
            from lmas_kg.simulation.engine import Execution

            plan = read_schedule(self.store)
            if plan is None or not plan.operations:
                raise Conflict("no-schedule", "There is no schedule to execute: plan or load one.")
            try:
                case = loading.read_case(self.store)
            except LookupError:
                raise Conflict("no-case", "No case is loaded.") from None
            if self.devices is None:
                self.execution = Execution(self.store, case)
            else:
                world = self.devices.world(case, plan)
                self.execution = Execution(self.store, case, speed=self.devices.speed, world=world)
            self.plan = plan
            if self.devices is not None:  # a vehicle may report a failure itself
                self._smh(self.execution)
        return self.execution

    # -- commands ---------------------------------------------------------------------

    def start(self, speed: float | None) -> None:
        self._halt()
        with self.lock:
            ex = self._ensure()
            ex.start()
            self.speed = speed if speed and speed > 0 else None
            if self.devices is not None:  # the vehicles run at their own pace
                self.speed = self.devices.speed
            if ex.finished:
                self.state = "finished"
            else:
                self.state = "running"
                self._launch()
            self._changed()

    def pause(self) -> None:
        """Stop the clock where it shows (`now`): the execution runs up to that time first,
        so that a paused run never reads earlier than the running one did."""
        with self.lock:
            shown = self.now()
        self._halt()
        with self.lock:
            ex = self.execution
            if self.state == "running":
                self.state = "paused"
                if ex is not None and not ex.finished and shown > ex.now:
                    ex.run(until=shown)
                    self._note_disruptions()
            self._changed()

    def reset(self) -> None:
        """Forget the execution (the execution graph is emptied; R47)."""
        self._halt()
        with self.lock:
            if self.execution is not None:
                self.execution.reset()
            if self.devices is not None:
                self.devices.close()
            self.store.clear_graph(ns.EXECUTION_GRAPH)
            self.execution = None
            self.plan = None
            self.state = "idle"
            self.error = None
            self._forget_disruptions()
            self._changed()

    def set_time(self, t: float) -> None:
        """Forward, or backward by a replay; it runs on from there if it was running. A time
        that cannot be reached leaves the runner stopped (not stepping a half-replayed
        execution)."""
        was_running = self.state == "running"
        self._halt()
        with self.lock:
            ex = self._ensure()
            ex.set_time(t)
            self.state = "finished" if ex.finished else ("running" if was_running else "paused")
            if self.state == "running":
                self._launch()
            self._changed()

    def resume(self, saved: Mapping[str, Any], time_s: float) -> None:
        """Carry on the execution a previous process recorded (its control state `saved`):
        replayed (deterministically) up to `time_s`, then running at its speed or paused, as
        it was. When it cannot be (no plan, no case), it is left idle and the error raised."""
        try:
            with self.lock:
                self.speed = saved.get("speed")
                self.state = "running" if saved.get("state") == "running" else "paused"
                if saved.get("disruptions"):
                    self.restore_disruptions(saved["disruptions"])
            self.set_time(time_s)  # running: it goes on from there at once
        except (ServiceError, LookupError):
            with self.lock:
                self.state, self.speed = "idle", None
            raise

    def close(self) -> None:
        """Stop the runner for good (the process is closing). The recorded control state
        stays as it is, so that the next process resumes the execution."""
        self._halt()
        if self.devices is not None:
            self.devices.close()

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """The runner stopped for the block, so that a change is applied while the clock
        stands; afterwards it runs on if it was running and still is (a reset in the block,
        for one, leaves it stopped). A block that raises leaves it as if nothing was asked.
        Commands and reads still run meanwhile: hold `lock` too to keep them out."""
        was_running = self.state == "running"
        self._halt()
        try:
            yield
        finally:
            with self.lock:
                runs_on = was_running and self.state == "running" and self._thread is None
                if runs_on and self.execution is not None:
                    self._launch()

    @contextlib.contextmanager
    def exclusive(self) -> Iterator[Execution | None]:
        """The execution, held still for a command or a consistent read."""
        with self.lock:
            yield self.execution

    # -- the runner -------------------------------------------------------------------

    def _launch(self) -> None:
        assert self.execution is not None
        self._stop.clear()
        self._wake.clear()
        self._pace = (time.monotonic(), self.execution.now)
        self._thread = threading.Thread(target=self._run, name="lmas-simulation", daemon=True)
        self._thread.start()

    def _halt(self) -> None:
        self._stop.set()
        self._wake.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join()
        self._thread = None

    def _run(self) -> None:
        ex = self.execution
        assert ex is not None  # _launch runs an execution
        wall0, sim0 = self._pace
        try:
            while not self._stop.is_set():
                with self.lock:
                    nxt = ex.clock.next_time()
                if nxt is None:
                    break
                if self.speed is not None:
                    delay = wall0 + (nxt - sim0) / self.speed - time.monotonic()
                    if delay > 0 and self._wake.wait(delay):
                        self._wake.clear()  # stopped, or a live re-plan may have put an
                        continue  # event before `nxt`: look again
                with self.lock:
                    if self._stop.is_set():
                        return
                    ex.run(until=nxt)
                    self._note_disruptions()
            with self.lock:
                if not self._stop.is_set() and ex.finished:
                    self.state = "finished"
                    self._changed()
        except Exception as exc:  # a broken rule must not kill the server; say what broke
            log.exception("the simulation stopped")
            with self.lock:
                self.state = "paused"
                self.error = f"{type(exc).__name__}: {exc}"
                self._changed()

    # -- disruptions (POST /disruptions) ----------------------------------------------

    def _smh(self, ex: Execution, replay: list[Any] | None = None) -> SwitchMechanism:
        """The execution's switch mechanism holon, created on the first injection."""
        from lmas_kg.disruption import SwitchMechanism

        smh: SwitchMechanism | None = ex.disruptions
        if smh is None:
            assert self.plan is not None  # _ensure reads the plan with the execution
            smh = SwitchMechanism(ex, self.plan, [], replay=replay, **self.disruption_options)
            _name_as_stored(smh)
        return smh

    def plan_replaced(self, plan: Schedule) -> None:
        """A live re-plan put `plan` in force inside the execution (hold `lock`): a switch
        mechanism created later, a reset and a restart start from it (unless a failure's
        decision came first: its replay starts from the plan before it)."""
        ex = self.execution
        smh = None if ex is None else ex.disruptions
        if smh is None or not smh.run.decisions:
            self.plan = plan
        self._wake.set()  # the runner waits for the next event of the plan before
        self._changed()

    def inject(self, unit: str, at: float | str | None, strategy: str) -> dict[str, Any]:
        """Arm a failure of equipment unit `unit` (validated first; nothing is armed when a
        rule is broken): `at` None/"now" (now), seconds or "t=SECONDS" (a simulated time),
        or an operation id (at its end), as `parse_when` reads it. A paused simulation
        handles a failure that is due at once; a running one as it gets there."""
        from lmas_kg.disruption import STRATEGIES, FailureSpec
        from lmas_kg.disruption.spec import unit_problem

        with self.lock:
            ex = self._ensure()
            if self.state == "finished" or ex.finished:
                raise Conflict(
                    "simulation-finished",
                    "The simulation has finished: reset it (or set an earlier time) first.",
                )
            violations: list[Violation] = []

            def bad(location: str, rule: str, message: str) -> None:
                violations.append(Violation("request", location, rule, message))

            problem = unit_problem(ex.case, unit)
            if problem is not None:
                bad(*problem)
            strategy = parse_strategy(str(strategy))
            if strategy not in STRATEGIES:
                known = ", ".join(STRATEGIES)
                bad("/strategy", "strategy-known", f"Unknown strategy {strategy!r} ({known}).")
            at_s, operation, problem = _failure_time(at)
            if problem is not None:
                bad(*problem)
            elif operation is not None:
                planned = {o.id for o in (self.plan.operations if self.plan else [])}
                if operation not in planned:
                    bad("/at", "operation-known", f"No planned operation {operation!r}.")
                elif operation in self._ended_operations(ex):
                    bad("/at", "operation-pending", f"{operation!r} has ended already.")
            if violations:
                raise InvalidInput(violations)
            smh = ex.disruptions
            if smh is not None and unit in smh.failed:
                raise Conflict("unit-failed", f"Unit {unit} has failed already.")
            if any(i["unit"] == unit for i in self.injections):
                raise Conflict("unit-failure-armed", f"A failure of unit {unit} is armed already.")
            if operation is None:
                # now: just after the last event (a distinct instant, so that a replay puts
                # it at the same place among the events); a paced run: where its clock is
                now = ex.now
                if at_s is None and self.state == "running" and self.speed is not None:
                    at_s = self.now()
                at_s = max(now + _NOW_EPS_S, at_s if at_s is not None else 0.0)
            spec = FailureSpec(unit, at_s, operation, strategy)
            smh = self._smh(ex)
            smh.add(spec)
            self._specs.append(spec)
            ident = len(self.injections) + 1
            self.injections.append(
                {
                    "id": ident,
                    "unit": unit,
                    "at_s": at_s,
                    "operation": operation,
                    "strategy": strategy,
                    "requested_at_s": round(ex.now, 6),
                }
            )
            due = at_s is not None and at_s <= ex.now + 2 * _NOW_EPS_S
            if self.state == "paused" and ex.configured and due:
                ex.run(until=at_s)  # handle it now (a running one gets there itself)
            self._note_disruptions(force=True)
            return self.disruption_view(ident)

    @staticmethod
    def _ended_operations(ex: Execution) -> set[str]:
        from lmas_kg.holons.sparql import render

        if not ex.configured:
            return set()
        rows = ex.store.select(render("executed_operations"))
        return {
            operation.value
            for r in rows
            if (operation := r["id"]) is not None and r.get("end") is not None
        }

    def _records_by_injection(self) -> dict[int, dict[str, Any]]:
        ex = self.execution
        smh = None if ex is None else ex.disruptions
        if smh is None:
            return {}
        handled = [r for r in smh.records if "ignored" not in r]
        by_spec = {id(spec): rec for spec, rec in zip(smh.handled_specs, handled, strict=False)}
        out: dict[int, dict[str, Any]] = {}
        for inj, spec in zip(self.injections, self._specs, strict=False):
            if id(spec) in by_spec:
                out[inj["id"]] = by_spec[id(spec)]
        return out

    def disruption_view(self, ident: int) -> dict[str, Any]:
        with self.lock:
            for view in self.disruption_views():
                if view["id"] == ident:
                    return view
        raise NotFound("disruption", f"There is no disruption {ident}.")

    def disruption_views(self) -> list[dict[str, Any]]:
        """Every injected failure: its record as in execution.json's `disruptions` once the
        switch mechanism has handled it, and its status (armed, waiting: the operation on
        the unit's station finishes first, handling, handled)."""
        with self.lock:
            ex = self.execution
            smh = None if ex is None else ex.disruptions
            records = self._records_by_injection()
            waiting: set[int] = set()
            if smh is not None:
                waiting = {id(spec) for lst in smh.waiting.values() for spec, _ in lst}
            out: list[dict[str, Any]] = []
            for inj, spec in zip(self.injections, self._specs, strict=False):
                rec = records.get(inj["id"])
                view: dict[str, Any] = {
                    "unit": inj["unit"],
                    "station": None,
                    "at_s": inj["at_s"],
                    "strategy": None,
                    "chosen_by": "auto" if inj["strategy"] == "AUTO" else "operator",
                    "predicted": None,
                    "handling_duration_s": None,
                    "replacement": None,
                    "requested": inj["strategy"],
                    "injected": spec.text(),
                }
                if rec is not None:
                    view.update({k: v for k, v in rec.items() if k != "iri"})
                    view.update(self._first_seen.get(inj["id"], {}))
                    done = rec.get("handling_duration_s") is not None
                    view["status"] = "handled" if done else "handling"
                else:
                    view["status"] = "waiting" if id(spec) in waiting else "armed"
                view["id"] = inj["id"]
                view["at_operation_end"] = inj["operation"]
                view["requested_at_s"] = inj["requested_at_s"]
                out.append(view)
            return out

    def _note_disruptions(self, force: bool = False) -> None:
        """Keep what the switch mechanism decided (recorded with the control state, so a
        restart replays the same decisions) and the first-seen reasons and predictions (a
        replay only says "replayed decision")."""
        ex = self.execution
        smh = None if ex is None else ex.disruptions
        if smh is None:
            return
        for ident, rec in self._records_by_injection().items():
            if (
                ident not in self._first_seen
                and rec.get("strategy") is not None
                and rec.get("reason") != "replayed decision"
            ):
                keep = ("predicted", "reason", "prediction_wall_s", "planning_wall_s",
                        "reorganization")  # fmt: skip
                self._first_seen[ident] = {k: rec[k] for k in keep if k in rec}
        done = sum(1 for r in smh.records if r.get("handling_duration_s") is not None)
        noted = (len(self._decisions()), done)
        if force or noted != self._noted:
            self._noted = noted
            self._changed()

    def _decisions(self) -> list[Decision]:
        smh = None if self.execution is None else self.execution.disruptions
        if smh is None:
            return []
        decisions: list[Decision] = smh.decisions_to_keep
        return decisions

    def _persisted_disruptions(self) -> dict[str, Any]:
        return {
            "original": None if self.plan is None else self.plan.to_json(),
            "injections": self.injections,
            "decisions": [
                {
                    "strategy": d.strategy,
                    "delay_s": d.delay_s,
                    "charge_s": d.charge_s,
                    "plan": None if d.plan is None else d.plan.to_json(),
                }
                for d in self._decisions()
            ],
            "first_seen": {str(k): v for k, v in self._first_seen.items()},
        }

    def restore_disruptions(self, saved: dict[str, Any]) -> None:
        """Re-arm the failures a previous process recorded, with its decisions replayed
        (the plan in force is put back to the original one first: the replay re-plans)."""
        from lmas_kg.disruption import Decision, FailureSpec
        from lmas_kg.planning.plan_graph import store_schedule

        with self.lock:
            if saved.get("original"):
                store_schedule(self.store, Schedule.from_json(saved["original"]))
            ex = self._ensure()
            decisions = [
                Decision(
                    d["strategy"],
                    delay_s=d.get("delay_s", 0.0),
                    plan=None if d.get("plan") is None else Schedule.from_json(d["plan"]),
                    charge_s=d.get("charge_s", 0.0),
                )
                for d in saved.get("decisions", [])
            ]
            smh = self._smh(ex, replay=decisions)
            for inj in saved.get("injections", []):
                spec = FailureSpec(inj["unit"], inj["at_s"], inj["operation"], inj["strategy"])
                smh.add(spec)
                self._specs.append(spec)
                self.injections.append(dict(inj))
            self._first_seen = {int(k): v for k, v in saved.get("first_seen", {}).items()}

    def _forget_disruptions(self) -> None:
        self.injections, self._specs, self._first_seen = [], [], {}
        self._noted = (0, 0)

    # -- reading ----------------------------------------------------------------------

    def now(self) -> float:
        ex = self.execution
        if ex is None:
            return 0.0
        if self.state == "running" and self.speed is not None:
            wall0, sim0 = self._pace
            estimate = sim0 + (time.monotonic() - wall0) * self.speed
            nxt = ex.clock.next_time()
            return max(ex.now, estimate if nxt is None else min(estimate, nxt))
        return ex.now

    def status(self, *, at_event: bool = False) -> dict[str, Any]:
        """The state, the simulated time and the run's counts. `time_s` is where a paced run's
        clock is now (a wall-clock estimate between events), or with `at_event` the time of
        the execution's last event (`Execution.now`), which moves only with the execution."""
        ex = self.execution
        now = (0.0 if ex is None else ex.now) if at_event else self.now()
        return {
            "state": self.state,
            "time_s": round(now, 3),
            "speed": self.speed,
            "configured": bool(ex is not None and ex.configured),
            "finished": bool(ex is not None and ex.finished),
            "transitions": 0 if ex is None else ex.transitions,
            "error": self.error,
        }

    def _changed(self) -> None:
        ex = self.execution
        state: dict[str, Any] = {
            "state": self.state,
            "speed": self.speed,
            "time_s": 0.0 if ex is None else ex.now,
            "active": ex is not None,
        }
        if self.injections:
            state["disruptions"] = self._persisted_disruptions()
        self._on_change(state)


def _name_as_stored(smh: SwitchMechanism) -> None:
    """A switch mechanism created after a live re-plan: its run knows the plan in force's
    activities by the IRIs that re-plan gave them (`plan_store.match_iris`)."""
    from lmas_kg.disruption.plan_store import revision_of, stored_iris

    run = smh.run
    moves, transports = stored_iris(smh.ex.store)
    if (moves, transports) == (run.move_iris, run.transport_iris):
        return
    if len(moves) == len(run.move_iris) and len(transports) == len(run.transport_iris):
        run.move_iris, run.transport_iris = moves, transports
        run.revision = revision_of(moves, transports)


def _failure_time(at: object) -> tuple[float | None, str | None, tuple[str, str, str] | None]:
    """When a requested failure happens, as `parse_when` reads `at` (simulated seconds,
    operation), or why it cannot be read: (location, rule, message) of the violation."""
    if isinstance(at, bool) or not (at is None or isinstance(at, int | float | str)):
        return None, None, ("/at", "at-form", "at is null, seconds or an operation id.")
    try:
        at_s, operation = parse_when(at)
    except FailureSpecError:
        if _is_seconds(at):
            return None, None, ("/at", "at-nonnegative", "The failure time is seconds >= 0.")
        return None, None, ("/at", "at-time", f"{at!r} is not a time (t=SECONDS).")
    return at_s, operation, None


def _is_seconds(at: object) -> bool:
    """Whether `at` is a number of seconds (given as one, or as t=SECONDS), so that a time
    `parse_when` refused is one out of range rather than no time at all."""
    if not isinstance(at, str):
        return True
    try:
        float(at.strip()[2:])
    except ValueError:
        return False
    return True
