"""The switch mechanism holon (SMH, thesis 5.2.5.5, 7.1.5): failures and how they are handled.

A failure is injected on an equipment unit (now, at a simulated time, or at the end of a
named operation). If the unit's station is executing an operation, that operation finishes
first and nothing new starts there (SA21). Then, as transitions through the one guarded
writer: the unit goes to FAILURE, its station to FAILURE, the order holons (one per
assembly) whose next work needs that station PAUSED, and the SMH handles it with the
strategy `decision.py` chooses:

- LOCAL_FIX (`local_fix.py`): the station calls the nearest free spare of the failed
  unit's type, which takes over the failed unit's place in the plan; the station re-sets up
  when it has arrived, the paused orders resume, and the rest of the plan slips.
- REORGANIZATION (`reorganization.py`): what has begun is kept, the rest is re-planned
  from the state at the failure without the failed unit, the planning time is charged to
  the simulated clock, and the new plan replaces the old one for every holon.
- AUTO: the SMH predicts both and takes the earlier completion.

A failure while the station is still forming is handled the same way (the setup stops, the
spare is called, the station sets up once it is complete: resetup, thesis 7.1.4). Without a
free spare a local fix is impossible: the SMH says so and reorganises.

Everything one run teaches the SMH is in its `RunState` (`run.py`): a reset of the execution
starts a new one, with the decisions made so far replayed, so going back in time and
forward again gives the same run.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Iterable
from typing import Any

from lmas_kg.disruption import local_fix, reorganization
from lmas_kg.disruption.decision import Choice, decide
from lmas_kg.disruption.run import (
    EQUIPMENT,
    ORDER,
    STATION,
    Decision,
    Formation,
    Handling,
    LocalFixEntry,
    Options,
    RunState,
    unit_holon,
    unit_iri,
)
from lmas_kg.disruption.spec import FailureSpec, FailureSpecError, check_failure
from lmas_kg.holons.bus import ProcessingDone, SetupDone
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.floor_account import FloorAccount
from lmas_kg.holons.sparql import render
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.query_files import (
    bound,
    dbl,
    integer,
    iri,
    local_id,
    render_query,
    text,
    value,
)
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.clock import Clock
from lmas_kg.simulation.engine import Execution

_WHILE = {
    "standing": "station formed",
    "forming": "station forming",
    "none": "unit not in a station",
}

log = logging.getLogger(__name__)


class SwitchMechanism:
    """The SMH of one execution: arm failures, handle them, keep the record."""

    run: RunState  # what this run taught it; a reset of the execution starts a new one

    def __init__(
        self,
        ex: Execution,
        schedule: Schedule,
        failures: Iterable[FailureSpec] = (),
        *,
        replan_limit_s: float = 10.0,
        predict_limit_s: float | None = None,
        threads: int = 2,
        seed: int = 0,
        charge_factor: float = 1.0,
        charge_s: float | None = None,
        replay: list[Decision] | None = None,
    ) -> None:
        self.ex = ex
        self.case = ex.case
        self.original = copy.deepcopy(schedule)
        self.specs: list[FailureSpec] = list(failures)
        for spec in self.specs:
            check_failure(ex.case, schedule, spec)
        self.options = Options(
            replan_limit_s, predict_limit_s, threads, seed, charge_factor, charge_s
        )
        self.to_replay: list[Decision] = list(replay) if replay is not None else []
        self._start_run()
        ex.build_hooks.append(self._rearm)
        ex.disruptions = self

    # ------------------------------------------------------------------ arming

    def _start_run(self) -> None:
        """A new run: the original plan in force, the SMH listening on the holons' bus,
        every failure armed."""
        self.run = RunState.start(self.original, self.to_replay)
        self.system.bus.subscribe(ProcessingDone, self._before_done, first=True)
        self.system.subscribe(ProcessingDone, self._after_done)
        self.system.subscribe(SetupDone, self._after_setup)
        self.world.on_failure = self._reported
        for spec in self.specs:
            self._arm_spec(spec)

    def _rearm(self, ex: Execution) -> None:
        """On a freshly built execution (a reset): the decisions made so far are replayed."""
        self.to_replay = list(self.run.decisions) or self.to_replay
        store_schedule(ex.store, self.original)
        self._start_run()

    def _arm_spec(self, spec: FailureSpec) -> None:
        if spec.operation is not None:
            op = ns.instance_iri("operation", spec.operation)
            self.run.at_operation_end.setdefault(op, []).append(spec)
        else:
            at = self.clock.now if spec.at_s is None else spec.at_s
            self.clock.at(at, self._trigger, spec)

    def replaying_on(self, ex: Execution, replay: list[Decision]) -> SwitchMechanism:
        """A switch mechanism holon like this one on `ex` (a copy of this execution, for a
        prediction): the failures handled so far armed, `replay` their decisions."""
        options = self.options
        return SwitchMechanism(
            ex,
            self.original,
            list(self.run.handled_specs),
            replan_limit_s=options.replan_limit_s,
            threads=options.threads,
            seed=options.seed,
            charge_factor=options.charge_factor,
            charge_s=options.charge_s,
            replay=replay,
        )

    def add(self, spec: FailureSpec) -> None:
        """Inject one more failure (API, operator); `FailureSpecError` if it cannot be."""
        check_failure(self.case, self.original, spec)
        self.specs.append(spec)
        self._arm_spec(spec)

    def _reported(self, unit: str, why: str) -> None:
        """A failure the physical side saw (a vehicle's FATAL error or lost connection):
        handled now, as an injected one with the automatic choice of strategy."""
        try:
            self.add(FailureSpec(local_id(unit), self.clock.now))
        except FailureSpecError as exc:
            log.warning("unit %s failed (%s) and cannot be handled: %s", local_id(unit), why, exc)

    # ------------------------------------------------------------------ what others read

    @property
    def system(self) -> HolonSystem:
        return self.ex.system

    @property
    def world(self) -> FloorAccount:
        return self.ex.world

    @property
    def clock(self) -> Clock:
        return self.ex.clock

    @property
    def failed(self) -> list[str]:
        """The units failed so far (ids)."""
        return self.run.failed

    @property
    def records(self) -> list[dict[str, Any]]:
        """execution.json's `disruptions` so far."""
        return self.run.records

    @property
    def handled_specs(self) -> list[FailureSpec]:
        """The failures handled so far, in the order of `records` (ignored ones aside)."""
        return self.run.handled_specs

    @property
    def waiting(self) -> dict[str, list[tuple[FailureSpec, float]]]:
        """Failures waiting for the operation on their station to end (SA21)."""
        return self.run.waiting

    @property
    def decisions_to_keep(self) -> list[Decision]:
        """What a restart must replay: this run's decisions, or those it is still replaying."""
        made = self.run.decisions
        return made if len(made) >= len(self.to_replay) else self.to_replay

    # ------------------------------------------------------------------ triggers

    def _before_done(self, e: ProcessingDone) -> None:
        """At the end of a named operation the failure happens: hold the unit's station
        before the rules react (nothing new starts there)."""
        specs = self.run.at_operation_end.pop(e.operation, [])
        for spec in specs:
            st, _ = self.unit_station(spec.unit)
            if st is not None:
                self.system.held_stations.add(st)
        if specs:
            self.run.fired_at_end[e.operation] = specs

    def _after_done(self, e: ProcessingDone) -> None:
        station = self.system.local.ops[e.operation].station
        for spec, injected in self.run.waiting.pop(station, []):
            self._handle(spec, injected)
        for spec in self.run.fired_at_end.pop(e.operation, []):
            self._trigger(spec)

    def _after_setup(self, e: SetupDone) -> None:
        local_fix.resetup_done(self, e.station)

    def _trigger(self, spec: FailureSpec) -> None:
        if not self.system.running:  # before the holons are configured: just after
            self.clock.at(self.clock.now, self._trigger, spec)
            return
        st, state = self.unit_station(spec.unit)
        if st is not None and state == STATION["IN_PROCESS"]:  # SA21: the operation finishes
            self.system.held_stations.add(st)
            self.run.waiting.setdefault(st, []).append((spec, self.clock.now))
            return
        self._handle(spec, self.clock.now)

    # ------------------------------------------------------------------ the holons' states

    def unit_station(self, unit_id: str) -> tuple[str | None, str | None]:
        """The station the unit is in (as formed), on its way to, or called to, with the
        station holon's state."""
        unit = unit_iri(unit_id)
        rows = self.system.store.select(render_query("disruption/unit_station", unit=iri(unit)))
        if rows:
            return value(rows[0]["station"]), value(rows[0]["state"])
        local = self.system.local
        for move, (_, end) in self.world.moves.items():
            if end is None and move in local.moves and local.moves[move].unit == unit:
                st = local.moves[move].station
                return st, self.state_of(local.stations[st].holon)
        for move in local.unit_moves.get(unit, []):
            if move not in self.system.started:
                st = local.moves[move].station
                state = self.state_of(local.stations[st].holon)
                if state == STATION["IN_SETUP"]:
                    return st, state
                break
        return None, None

    def state_of(self, holon: str) -> str | None:
        """The holon's current state (None: no such holon)."""
        cur = self.system.writer.current.get(holon)
        if cur is not None:
            return cur
        rows = self.system.store.select(render("holon_state", holon=iri(holon)))
        return value(rows[0]["state"]) if rows else None

    # ------------------------------------------------------------------ handling

    def _handle(self, spec: FailureSpec, injected: float) -> None:
        busy = self.run.busy_until
        if busy is not None and self.clock.now < busy - 1e-9:
            self.clock.at(busy, self._handle, spec, injected)
            return
        if self.state_of(unit_holon(spec.unit)) in (EQUIPMENT["FAILURE"], None):
            self.run.records.append(
                {
                    "unit": spec.unit,
                    "at_s": self.clock.now,
                    "strategy": None,
                    "ignored": "the unit is unknown or failed already",
                }
            )
            return
        ctx = self._fail(spec, injected)
        spare = local_fix.find_spare(self, spec.unit, ctx.station)
        choice = decide(self, ctx, spare)
        self._apply(ctx, choice)

    def _fail(self, spec: FailureSpec, injected: float) -> Handling:
        """The unit fails: it leaves its station, which stops; its orders pause."""
        system, run, now = self.system, self.run, self.clock.now
        unit = unit_iri(spec.unit)
        holon = unit_holon(spec.unit)
        st, st_state = self.unit_station(spec.unit)
        if st is None:
            kind = "none"
        else:
            kind = "forming" if st_state == STATION["IN_SETUP"] else "standing"
            self._interrupt_resetup(st, now)
        ctx = Handling(len(run.records) + 1, spec, spec.unit, st, kind, now)
        run.handled_specs.append(spec)
        if self.state_of(holon) == EQUIPMENT["IN_MOTION"]:
            self.world.halt_unit(unit)
        system.fire(holon, "equipment", "FAILURE", f"fail(): {spec.when}")
        run.failed.append(spec.unit)
        if st is not None:
            self._stop_station(ctx, st, st_state)
        ctx.entry = {
            "unit": spec.unit,
            "station": None if st is None else system.local.stations[st].id,
            "at_s": round(now, 6),
            "strategy": None,
            "chosen_by": "auto" if spec.strategy == "AUTO" else "operator",
            "predicted": None,
            "handling_duration_s": None,
            "replacement": None,
            "requested": spec.strategy,
            "injected": spec.text(),
            "injected_at_s": round(injected, 6),
            "while": _WHILE[kind],
        }
        run.records.append(ctx.entry)
        return ctx

    def _interrupt_resetup(self, station: str, now: float) -> None:
        """A failure during the resetup of a local fix at `station` ends that fix."""
        earlier = self.run.resetups.pop(station, None)
        if earlier is None:
            return
        earlier.entry["handling_duration_s"] = round(now - earlier.t, 6)
        earlier.entry["interrupted_by"] = len(self.run.records) + 1
        self.run.fixes.append(
            LocalFixEntry(
                self.system.local.stations[station].id,
                earlier.t,
                earlier.unit,
                earlier.entry["replacement"],
                earlier.kind,
                earlier.formation,
            )
        )

    def _stop_station(self, ctx: Handling, st: str, st_state: str | None) -> None:
        """The failed unit leaves station `st`: its setup stops, the station holon goes to
        FAILURE and the order holons IN_PROCESS whose next work needs it pause (their next
        unstarted operation is planned there, or one runs there); the order's other
        assemblies, and those whose work there comes later, go on (fault isolation)."""
        system, world = self.system, self.world
        rec = world.stations.get(st)
        if ctx.kind == "standing" and rec is not None:
            ctx.formation = Formation(
                [local_id(m) for m in rec.members], rec.setup_start, rec.ready
            )
        unit = unit_iri(ctx.unit)
        system.store.update(
            render_query("disruption/leave_station", station=iri(st), unit=iri(unit))
        )
        if world.stop_setup(st):  # the setup stops (resetup)
            system.started.discard(st)
        if rec is not None and ctx.kind == "forming":  # its setup starts again, if at all
            rec.setup_start = rec.ready = None
        station = system.local.stations[st]
        if st_state in (STATION["IDLE"], STATION["IN_SETUP"], STATION["PAUSED"]):
            system.fire(station.holon, "station", "FAILURE", f"fail(): unit {ctx.unit} failed")
        system.held_stations.discard(st)
        rows = system.store.select(render_query("disruption/affected_orders", station=iri(st)))
        ctx.has_work = bool(rows)
        for r in rows:
            oh = bound(r, "orderHolon")
            ctx.affected.append(oh)
            if bound(r, "state") == ORDER["IN_PROCESS"] and value(r["next"]) == "true":
                system.fire(oh, "order", "PAUSED", f"pause(): station {station.id} failed")
                ctx.paused.append(oh)

    def _apply(self, ctx: Handling, choice: Choice) -> None:
        ctx.entry.update(choice.notes)
        self._record_decision(ctx, choice.strategy, choice.reason)
        if choice.predicted is not None:
            self._record_predictions(ctx, choice.predicted)
        if choice.spare is not None:
            local_fix.begin(self, ctx, choice.spare, choice.delay_s)
        else:
            reorganization.begin(self, ctx, choice.replan)

    # ------------------------------------------------------------------ the graph's record

    def _record_decision(self, ctx: Handling, strategy: str, reason: str) -> None:
        ctx.entry["strategy"] = strategy
        ctx.entry["reason"] = reason
        d = ns.instance_iri("disruption", str(ctx.n))
        ctx.entry["iri"] = d
        self.system.store.update(
            render_query(
                "disruption/record_disruption",
                disruption=iri(d),
                seq=integer(ctx.n),
                t=dbl(ctx.t),
                unit=iri(unit_iri(ctx.unit)),
                strategy=iri(ns.HOL + strategy),
                chosenBy=text(ctx.entry["chosen_by"]),
                cause=text(reason),
                station="UNDEF" if ctx.station is None else iri(ctx.station),
            )
        )

    def _record_predictions(self, ctx: Handling, predicted: dict[str, float | None]) -> None:
        ctx.entry["predicted"] = {
            k: None if v is None else round(v, 3) for k, v in predicted.items()
        }
        d = ctx.entry["iri"]
        for strategy, completion in predicted.items():
            if completion is None:
                continue
            self.system.store.update(
                render_query(
                    "disruption/record_prediction",
                    disruption=iri(d),
                    prediction=iri(f"{d}/prediction/{strategy}"),
                    strategy=iri(ns.HOL + strategy),
                    completion=dbl(completion),
                )
            )

    def record_outcome(self, ctx: Handling, duration: float, completion: float | None) -> None:
        """The handling of `ctx` is over after `duration` (completion: as planned then, or
        as predicted for the strategy applied)."""
        ctx.entry["handling_duration_s"] = round(duration, 6)
        if completion is None:
            completion = (ctx.entry.get("predicted") or {}).get(ctx.entry["strategy"])
        self.system.store.update(
            render_query(
                "disruption/record_outcome",
                disruption=iri(ctx.entry["iri"]),
                duration=dbl(duration),
                completion="UNDEF" if completion is None else dbl(completion),
            )
        )
