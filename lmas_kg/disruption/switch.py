"""The switch mechanism holon (SMH, thesis 5.2.5.5, 7.1.5): failures and how they are handled.

A failure is injected on an equipment unit (now, at a simulated time, or at the end of a
named operation). If the unit's station is executing an operation, that operation finishes
first and nothing new starts there (SA21). Then, as transitions through the one guarded
writer: the unit goes to FAILURE, its station to FAILURE, the order holons with work left
on that station PAUSED, and the SMH handles it:

- LOCAL_FIX: the station calls the nearest free spare of the failed unit's type
  (`spare_for`, SA03), which takes over the failed unit's place in the plan (this station
  and the later ones); the station re-sets up when it has arrived (FAILURE -> IN_SETUP ->
  IDLE), the paused orders resume, and the rest of the plan slips by cause and effect.
- REORGANIZATION: orders and idle stations go IN_REPLAN; what has begun is kept, the rest
  is re-planned from the state at the failure without the failed unit (`state.py`), the
  planning time is charged to the simulated clock, and the new plan replaces the old one
  for every holon (the old one is kept as superseded).
- AUTO: the SMH predicts both - the reorganisation by a bounded re-plan (its budget charged
  to the clock in the prediction), the local fix by simulating it forward on a copy of the
  state (a fresh in-memory store replaying the same run to the failure) - and takes the
  earlier completion, recording both predictions and the reason.

A failure while the station is still forming is handled the same way (the setup stops, the
spare is called, the station sets up once it is complete: resetup, thesis 7.1.4). Without a
free spare a local fix is impossible: the SMH says so and reorganises.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import pyoxigraph as ox

from lmas_kg.disruption.plan_store import (
    cancel_timers,
    default_iris,
    match_iris,
    put_in_force,
    render,
    store_plan,
)
from lmas_kg.disruption.spec import FailureSpec, check_failure
from lmas_kg.disruption.state import (
    EPS_S,
    as_executed,
    from_where_they_are,
    shifted,
)
from lmas_kg.holons import equipment as equipment_rules
from lmas_kg.holons.bus import MoveArrived, ProcessingDone, SetupDone
from lmas_kg.holons.sparql import dbl, integer, iri, text, value
from lmas_kg.holons.sparql import render as render_holons
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.problem import PlanningState
from lmas_kg.planning.schedule import PlannedMove, Schedule
from lmas_kg.simulation.physics import cell_of

ST = {
    s: state_iri("station", s)
    for s in (
        "INIT",
        "IN_SETUP",
        "IDLE",
        "IN_PROCESS",
        "PAUSED",
        "RESOLVED",
        "FAILURE",
        "IN_REPLAN",
    )
}
EQ_FAILURE = state_iri("equipment", "FAILURE")
EQ_SETUP = state_iri("equipment", "SETUP")
EQ_IDLE = state_iri("equipment", "IDLE")
EQ_IN_MOTION = state_iri("equipment", "IN_MOTION")
ORDER = {
    s: state_iri("order", s)
    for s in ("PLANNED", "IN_PROCESS", "PAUSED", "DONE", "FAILURE", "IN_REPLAN")
}


def _id(it: str) -> str:
    return it.rsplit("/", 1)[-1]


def unit_holon(unit_id: str) -> str:
    return ns.instance_iri("holon", f"AEH-{unit_id}")


@dataclass
class Decision:
    """How one failure was handled, enough to replay it exactly (reset, predictions)."""

    strategy: str  # LOCAL_FIX | REORGANIZATION (as applied)
    delay_s: float = 0.0  # LOCAL_FIX: the spare is called this long after the failure
    plan: Schedule | None = None  # REORGANIZATION: the plan put in force (charge included)
    charge_s: float = 0.0


@dataclass
class _Context:
    n: int
    spec: FailureSpec
    unit: str  # unit id
    station: str | None  # station IRI
    kind: str  # standing | forming | none
    t: float
    injected_s: float
    paused: list[str] = field(default_factory=list)  # order holons paused
    segment: dict[str, Any] | None = None  # the station as formed before the failure
    has_work: bool = False
    entry: dict[str, Any] = field(default_factory=dict)


class SwitchMechanism:
    """The SMH of one execution: arm failures, handle them, keep the record."""

    def __init__(
        self,
        ex,
        schedule: Schedule,
        failures=(),
        *,
        replan_limit_s: float = 10.0,
        predict_limit_s: float | None = None,
        threads: int = 2,
        seed: int = 0,
        charge_factor: float = 1.0,
        charge_s: float | None = None,
        replay: list[Decision] | None = None,
        predicting: bool = False,
    ) -> None:
        self.ex = ex
        self.case = ex.case
        self.original = copy.deepcopy(schedule)
        for spec in failures:
            check_failure(ex.case, schedule, spec)
        self.specs: list[FailureSpec] = list(failures)
        self.replan_limit_s = replan_limit_s
        self.predict_limit_s = predict_limit_s
        self.threads = threads
        self.seed = seed
        self.charge_factor = charge_factor
        self.charge_fixed_s = charge_s
        self.predicting = predicting
        self._replay_init = list(replay) if replay is not None else []
        self.decisions: list[Decision] = []
        self._armed_once = False
        ex.build_hooks.append(self._arm)
        ex.disruptions = self
        self._arm(ex)

    # ------------------------------------------------------------------ arming

    def _arm(self, ex) -> None:
        """(Re-)arm on a freshly built execution: after a reset the decisions made so far
        are replayed, so going back in time and forward again gives the same run."""
        if self._armed_once:
            self._replay_init = list(self.decisions) or self._replay_init
            store_schedule(ex.store, self.original)
        self._armed_once = True
        self.system = ex.system
        self.world = ex.world
        self.clock = ex.clock
        self.schedule = copy.deepcopy(self.original)
        self.move_iris, self.transport_iris = default_iris(self.schedule)
        self.revision = 0
        self.superseded: list[tuple[str, Schedule]] = []
        self.failed: list[str] = []
        self.records: list[dict[str, Any]] = []
        self.lf_log: list[dict[str, Any]] = []
        self.handled_specs: list[FailureSpec] = []
        self.replay = list(self._replay_init)
        self.decisions = []
        self.waiting: dict[str, list[tuple[FailureSpec, float]]] = {}
        self.on_op_end: dict[str, list[FailureSpec]] = {}
        self._fired_at_end: dict[str, list[FailureSpec]] = {}
        self.local_fixes: dict[str, _Context] = {}
        self.busy_until: float | None = None
        self.prediction_wall_s = 0.0
        self.system.bus.subscribe(ProcessingDone, self._before_done, first=True)
        self.system.subscribe(ProcessingDone, self._after_done)
        self.system.subscribe(SetupDone, self._after_setup)
        for spec in self.specs:
            self._arm_spec(spec)

    def _arm_spec(self, spec: FailureSpec) -> None:
        if spec.operation is not None:
            op = ns.instance_iri("operation", spec.operation)
            self.on_op_end.setdefault(op, []).append(spec)
        else:
            at = self.clock.now if spec.at_s is None else spec.at_s
            self.clock.at(at, self._trigger, spec)

    def add(self, spec: FailureSpec) -> None:
        """Inject one more failure (API, operator); `FailureSpecError` if it cannot be."""
        check_failure(self.case, self.original, spec)
        self.specs.append(spec)
        self._arm_spec(spec)

    # ------------------------------------------------------------------ triggers

    def _before_done(self, e: ProcessingDone) -> None:
        """At the end of a named operation the failure happens: hold the unit's station
        before the rules react (nothing new starts there)."""
        specs = self.on_op_end.pop(e.operation, [])
        for spec in specs:
            st, _ = self._unit_station(spec.unit)
            if st is not None:
                self.system.held_stations.add(st)
        if specs:
            self._fired_at_end[e.operation] = specs

    def _after_done(self, e: ProcessingDone) -> None:
        station = self.system.local.ops[e.operation].station
        for spec, injected in self.waiting.pop(station, []):
            self._handle(spec, injected)
        for spec in self._fired_at_end.pop(e.operation, []):
            self._trigger(spec)

    def _trigger(self, spec: FailureSpec) -> None:
        if not self.system.running:  # before the holons are configured: just after
            self.clock.at(self.clock.now, self._trigger, spec)
            return
        st, state = self._unit_station(spec.unit)
        if st is not None and state == ST["IN_PROCESS"]:  # SA21: the operation finishes
            self.system.held_stations.add(st)
            self.waiting.setdefault(st, []).append((spec, self.clock.now))
            return
        self._handle(spec, self.clock.now)

    def _unit_station(self, unit_id: str) -> tuple[str | None, str | None]:
        """The station the unit is in (as formed), on its way to, or called to."""
        unit = ns.instance_iri("equipment", unit_id)
        rows = self.system.store.select(render("unit_station", unit=iri(unit)))
        if rows:
            return value(rows[0]["station"]), value(rows[0]["state"])
        local = self.system.local
        for move, (_, end) in self.world.moves.items():
            if end is None and move in local.moves and local.moves[move].unit == unit:
                st = local.moves[move].station
                return st, self._state(local.stations[st].holon)
        for move in local.unit_moves.get(unit, []):
            if move not in self.system.started:
                st = local.moves[move].station
                state = self._state(local.stations[st].holon)
                if state == ST["IN_SETUP"]:
                    return st, state
                break
        return None, None

    def _state(self, holon: str) -> str | None:
        cur = self.system.writer.current.get(holon)
        if cur is not None:
            return cur
        rows = self.system.store.select(render_holons("holon_state", holon=iri(holon)))
        return value(rows[0]["state"]) if rows else None

    # ------------------------------------------------------------------ handling

    def _fire(self, holon: str, kind: str, to: str, cause: str) -> None:
        self.system.fire(holon, kind, to, cause)

    def _handle(self, spec: FailureSpec, injected: float) -> None:
        if self.busy_until is not None and self.clock.now < self.busy_until - 1e-9:
            self.clock.at(self.busy_until, self._handle, spec, injected)
            return
        system, world = self.system, self.world
        unit = ns.instance_iri("equipment", spec.unit)
        holon = unit_holon(spec.unit)
        now = self.clock.now
        if self._state(holon) in (EQ_FAILURE, None):
            self.records.append(
                {
                    "unit": spec.unit,
                    "at_s": now,
                    "strategy": None,
                    "ignored": "the unit is unknown or failed already",
                }
            )
            return
        st, st_state = self._unit_station(spec.unit)
        kind = "none" if st is None else ("forming" if st_state == ST["IN_SETUP"] else "standing")
        earlier = self.local_fixes.pop(st, None) if st is not None else None
        if earlier is not None:  # a failure during the resetup of a local fix
            earlier.entry["handling_duration_s"] = round(now - earlier.t, 6)
            earlier.entry["interrupted_by"] = len(self.records) + 1
            self.lf_log.append(
                {
                    "station": self.system.local.stations[st].id,
                    "t": earlier.t,
                    "failed": earlier.unit,
                    "spare": earlier.entry["replacement"],
                    "kind": earlier.kind,
                    "segment": earlier.segment,
                    "interrupted": True,
                }
            )
        ctx = _Context(len(self.records) + 1, spec, spec.unit, st, kind, now, injected)
        self.handled_specs.append(spec)
        # the unit fails
        was = self._state(holon)
        if was == EQ_IN_MOTION:
            for move, (_, end) in list(world.moves.items()):
                if (
                    end is None
                    and system.local.moves.get(move)
                    and system.local.moves[move].unit == unit
                ):
                    cancel_timers(system, system.bus.publish, MoveArrived(unit, move))
            world.in_motion.discard(unit)
        self._fire(holon, "equipment", "FAILURE", f"fail(): {spec.when}")
        self.failed.append(spec.unit)
        if st is not None:
            rec = world.stations.get(st)
            if kind == "standing" and rec is not None:
                ctx.segment = {
                    "setup_start": rec.setup_start,
                    "ready": rec.ready,
                    "members": [_id(m) for m in rec.members],
                    "first_arrival": rec.first_arrival,
                }
            system.store.update(render("leave_station", station=iri(st), unit=iri(unit)))
            if st in world.setting_up:  # the setup stops (resetup)
                cancel_timers(system, world._setup_done, st)
                world.setting_up.discard(st)
                system.started.discard(st)
            if rec is not None and kind == "forming":  # its setup starts again, if at all
                rec.setup_start = rec.ready = None
            sid = system.local.stations[st].id
            if st_state in (ST["IDLE"], ST["IN_SETUP"], ST["PAUSED"]):
                self._fire(
                    system.local.stations[st].holon,
                    "station",
                    "FAILURE",
                    f"fail(): unit {spec.unit} failed",
                )
            system.held_stations.discard(st)
            for r in system.store.select(render("affected_orders", station=iri(st))):
                ctx.has_work = True
                oh, state = value(r["orderHolon"]), value(r["state"])
                if state == ORDER["IN_PROCESS"]:
                    self._fire(oh, "order", "PAUSED", f"pause(): station {sid} failed")
                    ctx.paused.append(oh)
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
            "while": {
                "standing": "station formed",
                "forming": "station forming",
                "none": "unit not in a station",
            }[kind],
        }
        self.records.append(ctx.entry)
        spare = self._find_spare(spec.unit, st)
        if self.replay:
            d = self.replay.pop(0)
            if d.strategy == "LOCAL_FIX" and spare is not None:
                self._decided(ctx, "LOCAL_FIX", "replayed decision")
                self._local_fix(ctx, spare, d.delay_s)
            else:
                self._decided(ctx, "REORGANIZATION", "replayed decision")
                self._reorganize(ctx, d.plan, d.charge_s)
            return
        if spec.strategy == "LOCAL_FIX":
            if spare is None:
                why = self._no_spare(spec.unit)
                ctx.entry["fallback"] = why
                self._decided(ctx, "REORGANIZATION", why + ": falls back to REORGANIZATION")
                self._reorganize(ctx)
            else:
                self._decided(ctx, "LOCAL_FIX", "operator: LOCAL_FIX")
                self._local_fix(ctx, spare, 0.0)
        elif spec.strategy == "REORGANIZATION":
            self._decided(ctx, "REORGANIZATION", "operator: REORGANIZATION")
            self._reorganize(ctx)
        else:
            self._auto(ctx, spare)

    def _decided(self, ctx: _Context, strategy: str, reason: str) -> None:
        ctx.entry["strategy"] = strategy
        ctx.entry["reason"] = reason
        d = ns.instance_iri("disruption", str(ctx.n))
        ctx.entry["iri"] = d
        self.system.store.update(
            render(
                "record_disruption",
                disruption=iri(d),
                seq=integer(ctx.n),
                t=dbl(ctx.t),
                unit=iri(ns.instance_iri("equipment", ctx.unit)),
                strategy=iri(ns.HOL + strategy),
                chosenBy=text(ctx.entry["chosen_by"]),
                cause=text(reason),
                station="UNDEF" if ctx.station is None else iri(ctx.station),
            )
        )

    def _predictions(self, ctx: _Context, predicted: dict[str, float | None]) -> None:
        ctx.entry["predicted"] = {
            k: None if v is None else round(v, 3) for k, v in predicted.items()
        }
        d = ctx.entry["iri"]
        for strategy, completion in predicted.items():
            if completion is None:
                continue
            self.system.store.update(
                render(
                    "record_prediction",
                    disruption=iri(d),
                    prediction=iri(f"{d}/prediction/{strategy}"),
                    strategy=iri(ns.HOL + strategy),
                    completion=dbl(completion),
                )
            )

    def _done(self, ctx: _Context, duration: float, completion: float | None) -> None:
        ctx.entry["handling_duration_s"] = round(duration, 6)
        if completion is None:
            completion = (ctx.entry.get("predicted") or {}).get(ctx.entry["strategy"])
        self.system.store.update(
            render(
                "record_outcome",
                disruption=iri(ctx.entry["iri"]),
                duration=dbl(duration),
                completion="UNDEF" if completion is None else dbl(completion),
            )
        )

    # ------------------------------------------------------------------ spares

    def _spare_types(self, unit_id: str) -> set[str]:
        utype = next(u.equipment_type for u in self.case.equipment if u.id == unit_id)
        return {e.id for e in self.case.equipment_types if e.spare_for == utype}

    def _no_spare(self, unit_id: str) -> str:
        types = self._spare_types(unit_id)
        if not types:
            return f"LOCAL_FIX impossible: no spare type for the type of {unit_id}"
        return f"LOCAL_FIX impossible: no free spare of type {', '.join(sorted(types))}"

    def _find_spare(self, unit_id: str, station: str | None) -> str | None:
        """The nearest free spare of the failed unit's type: idle, in no standing station,
        no planned move left, not failed."""
        types = self._spare_types(unit_id)
        local, world = self.system.local, self.world
        target = None
        if station is not None:
            target = cell_of(local.stations[station].cell)
        best = None
        for u in self.case.equipment:
            if u.equipment_type not in types or u.id in self.failed:
                continue
            it = ns.instance_iri("equipment", u.id)
            if self._state(unit_holon(u.id)) != EQ_IDLE or it not in world.where:
                continue
            if self.system.store.select(render("unit_station", unit=iri(it))):
                continue
            if any(m not in self.system.started for m in local.unit_moves.get(it, [])):
                continue
            here = cell_of(world.where[it])
            dist = 0 if target is None else abs(here[0] - target[0]) + abs(here[1] - target[1])
            if best is None or (dist, u.id) < best[0]:
                best = ((dist, u.id), u.id)
        return None if best is None else best[1]

    def _travel_s(self, unit_id: str, a, b) -> float:
        utype = next(u.equipment_type for u in self.case.equipment if u.id == unit_id)
        speed = next(e.speed_m_s for e in self.case.equipment_types if e.id == utype) or 1.0
        return self.case.shop_floor.distance_m(tuple(a), tuple(b)) / speed

    # ------------------------------------------------------------------ LOCAL_FIX

    def _local_fix(self, ctx: _Context, spare: str, delay: float) -> None:
        self.decisions.append(Decision("LOCAL_FIX", delay_s=delay))
        if self._resetup(ctx) or self._still_to_join(ctx.unit, self._station_id(ctx)):
            ctx.entry["replacement"] = spare
            self.system.store.update(
                render(
                    "record_replacement",
                    disruption=iri(ctx.entry["iri"]),
                    spare=iri(ns.instance_iri("equipment", spare)),
                )
            )
        if delay > 0:
            ctx.entry["decision_delay_s"] = round(delay, 6)
            self.busy_until = max(self.busy_until or 0.0, ctx.t + delay)
            self.clock.at(ctx.t + delay, self._local_fix_start, ctx, spare)
        else:
            self._local_fix_start(ctx, spare)

    def _local_fix_start(self, ctx: _Context, spare: str) -> None:
        system, world, now = self.system, self.world, self.clock.now
        if self.busy_until is not None and now >= self.busy_until - 1e-9:
            self.busy_until = None
        sched = copy.deepcopy(self.schedule)
        moves, trs = list(self.move_iris), list(self.transport_iris)
        f = ctx.unit
        spare_iri = ns.instance_iri("equipment", spare)
        spare_cell = cell_of(world.where[spare_iri])
        st_id = self._station_id(ctx)
        resetup = self._resetup(ctx)
        later = self._still_to_join(f, st_id)  # the spare takes f's place there
        for s in sched.stations:
            if s.id == st_id:
                s.equipment = (
                    [spare if u == f else u for u in s.equipment]
                    if resetup
                    else [u for u in s.equipment if u != f]
                )
            elif s.id in later:
                s.equipment = [spare if u == f else u for u in s.equipment]
        first = True
        retargeted = False
        order = sorted(
            range(len(sched.equipment_moves)), key=lambda i: sched.equipment_moves[i].start_s
        )
        for i in order:
            m = sched.equipment_moves[i]
            if m.equipment != f or moves[i] in system.started:
                continue
            m.equipment = spare
            if m.station == st_id:  # f had not left for the forming station
                m.from_cell = spare_cell
                m.start_s, m.end_s = now, now + self._travel_s(spare, spare_cell, m.to_cell)
                retargeted = True
            elif first and not resetup:  # the spare starts where it is
                m.from_cell = spare_cell
                m.end_s = m.start_s + self._travel_s(spare, spare_cell, m.to_cell)
            first = False
        if resetup and not retargeted:
            cell = next(s.cell for s in sched.stations if s.id == st_id)
            sched.equipment_moves.append(
                PlannedMove(
                    spare,
                    st_id,
                    spare_cell,
                    tuple(cell),
                    now,
                    now + self._travel_s(spare, spare_cell, cell),
                )
            )
            moves.append(ns.instance_iri("equipment-move", f"fix{ctx.n}-{spare}"))
        self.revision += 1
        self.schedule, self.move_iris, self.transport_iris = sched, moves, trs
        store_plan(system.store, sched, moves, trs, self.superseded)
        put_in_force(system)
        if ctx.station is None:
            self._done(ctx, now - ctx.t, None)
            return
        st = system.local.stations[ctx.station]
        if resetup:
            if ctx.kind == "standing":
                for r in system.store.select(
                    render_holons("station_members", station=iri(ctx.station))
                ):
                    if value(r["state"]) == EQ_SETUP:
                        self._fire(
                            value(r["holon"]),
                            "equipment",
                            "IDLE",
                            f"resetup of {st.id}: the station is formed anew",
                        )
                system.started.discard(ctx.station)
                rec = world.stations.get(ctx.station)
                if rec is not None:  # formed anew: the first setup is the first formation's
                    rec.setup_start = rec.ready = None
            self.local_fixes[ctx.station] = ctx
            self._fire(st.holon, "station", "IN_SETUP", f"resetup(): calls spare {spare}")
        else:
            self._fire(st.holon, "station", "IDLE", "repair without resetup: no work left here")
            self._done(ctx, now - ctx.t, None)
            self.lf_log.append(
                {
                    "station": st.id,
                    "t": ctx.t,
                    "failed": f,
                    "spare": None,
                    "kind": "no-work",
                    "segment": ctx.segment,
                }
            )

    def _station_id(self, ctx: _Context) -> str | None:
        return None if ctx.station is None else self.system.local.stations[ctx.station].id

    @staticmethod
    def _resetup(ctx: _Context) -> bool:
        """Does the failed unit's station set up again with the spare (work left, or still
        forming)?"""
        return ctx.station is not None and (ctx.has_work or ctx.kind == "forming")

    def _still_to_join(self, unit_id: str, station_id: str | None) -> set[str]:
        """The stations (ids) the unit was still to join, besides `station_id`."""
        return {
            m.station
            for i, m in enumerate(self.schedule.equipment_moves)
            if m.equipment == unit_id
            and self.move_iris[i] not in self.system.started
            and m.station != station_id
        }

    def _after_setup(self, e: SetupDone) -> None:
        ctx = self.local_fixes.pop(e.station, None)
        if ctx is None:
            return
        for oh in ctx.paused:
            if self._state(oh) == ORDER["PAUSED"]:
                self._fire(oh, "order", "IN_PROCESS", "unpause(): local fix done")
        now = self.clock.now
        spare = ctx.entry["replacement"]
        spare_iri = ns.instance_iri("equipment", spare)
        arrived = max(
            (
                end
                for mv, (_, end) in self.world.moves.items()
                if end is not None
                and mv in self.system.local.moves
                and self.system.local.moves[mv].unit == spare_iri
                and self.system.local.moves[mv].station == e.station
            ),
            default=now,
        )
        rec = self.world.stations[e.station]
        self.lf_log.append(
            {
                "station": self.system.local.stations[e.station].id,
                "t": ctx.t,
                "failed": ctx.unit,
                "spare": spare,
                "kind": ctx.kind,
                "segment": ctx.segment,
                "arrived": arrived,
                "setup_start": rec.setup_start,
                "ready": rec.ready,
            }
        )
        self._done(ctx, now - ctx.t, None)

    # ------------------------------------------------------------------ REORGANIZATION

    def charge(self, wall_s: float) -> float:
        """Simulated seconds charged for `wall_s` of planning."""
        if self.charge_fixed_s is not None:
            return self.charge_fixed_s
        return self.charge_factor * wall_s

    def replan(self, now: float, limit_s: float) -> tuple[Schedule | None, float, float, Any]:
        """Re-plan from the state at `now`: (shifted plan or None, charge, wall, raw plan)."""
        from lmas_kg.planning.scheduler import plan

        executed = as_executed(self.ex, self.schedule, self.move_iris, self.transport_iris, now)
        state = PlanningState.from_schedule(self.case, executed, now + EPS_S, self.failed)
        # no new station takes the id of one in an earlier plan: its holon has a history
        earlier = [self.original, *(s for _, s in self.superseded)]
        named = {st.id for plan in earlier for st in plan.stations}
        state = dataclasses.replace(state, station_ids=state.station_ids | named)
        t0 = time.perf_counter()
        new = plan(
            self.case, time_limit_s=limit_s, threads=self.threads, state=state, seed=self.seed
        )
        wall = time.perf_counter() - t0
        if not new.operations:
            return None, 0.0, wall, new
        c = self.charge(wall)
        fixed = from_where_they_are(self.case, new, state)
        return shifted(fixed, state, c), c, wall, new

    def _reorganize(
        self,
        ctx: _Context,
        plan: Schedule | None = None,
        charge: float | None = None,
        wall: float | None = None,
        raw: Schedule | None = None,
    ) -> None:
        system, now = self.system, self.clock.now
        if plan is None:
            plan, charge, wall, raw = self.replan(now, self.replan_limit_s)
        if plan is None:
            reasons = (raw.extra or {}).get("reasons", []) if raw is not None else []
            ctx.entry["reorganization"] = {
                "status": raw.status if raw else None,
                "reasons": reasons,
            }
            ctx.entry["outcome"] = "no new plan: the work of the failed station is lost"
            for oh in ctx.paused:
                self._fire(oh, "order", "FAILURE", "fail(): no plan without the failed unit")
            self._done(ctx, 0.0, None)
            return
        self.decisions.append(Decision("REORGANIZATION", plan=plan, charge_s=charge))
        ctx.entry["charge_s"] = round(charge, 6)
        if wall is not None:
            ctx.entry["planning_wall_s"] = round(wall, 3)
        if raw is not None:
            ctx.entry["reorganization"] = {
                "status": raw.status,
                "makespan_s": plan.makespan_s,
                "gap": raw.gap,
                "lower_bound_s": raw.lower_bound_s,
                "solve_time_s": raw.solve_time_s,
            }
        if ctx.entry.get("predicted") is None:
            ctx.entry["predicted"] = {"LOCAL_FIX": None, "REORGANIZATION": plan.makespan_s}
        running_orders = {system.local.ops[op].order for op in self.world.running}
        for holon, order in system.local.order_of_holon.items():
            state = self._state(holon)
            if state in (ORDER["DONE"], ORDER["IN_REPLAN"]):
                continue
            if order in running_orders and state != ORDER["PAUSED"]:
                continue  # it may finish while the planner runs; a paused one cannot
            self._fire(holon, "order", "IN_REPLAN", f"replan(): reorganisation, {ctx.unit} failed")
        replanned: list[str] = []
        for r in system.store.select(
            render("holons_of_class", **{"class": iri(ns.HOL + "StationHolon")})
        ):
            h, state = value(r["holon"]), value(r["state"])
            if state in (ST["FAILURE"], ST["IDLE"]):
                self._fire(h, "station", "IN_REPLAN", "replan(): reorganisation")
                replanned.append(h)
        executed = as_executed(self.ex, self.schedule, self.move_iris, self.transport_iris, now)
        moves, trs = match_iris(
            plan, executed, self.move_iris, self.transport_iris, self.revision + 1
        )
        self.revision += 1
        self.superseded.append((f"{self.case.name}-rev{self.revision - 1}", self.schedule))
        self.schedule, self.move_iris, self.transport_iris = plan, moves, trs
        store_plan(system.store, plan, moves, trs, self.superseded)
        put_in_force(system)
        # station holons of the old plan that the new one does not name stay INIT: they were
        # never formed (the rules look their stations up in the plan in force)
        self.busy_until = now + charge
        self.clock.at(now + charge, self._reorganized, ctx, replanned)

    def _reorganized(self, ctx: _Context, replanned: list[str]) -> None:
        system = self.system
        self.busy_until = None
        local = system.local
        abandoned = {s.id for s in self.schedule.stations if "abandoned" in s.extra}
        for h in replanned:
            st = local.station_of_holon.get(h)
            failed_here = st is not None and (
                local.stations[st].id in abandoned
                or any(_id(u) in self.failed for u in local.stations[st].members)
            )
            if st is not None and not failed_here:
                self._fire(h, "station", "IDLE", "update_schedule(): reorganised plan")
                continue
            self._fire(h, "station", "RESOLVED", "update_schedule(): dissolved by the new plan")
            if st is None:
                continue
            self.world.dissolve(st)
            for r in system.store.select(render_holons("station_members", station=iri(st))):
                if value(r["state"]) == EQ_SETUP:
                    self._fire(
                        value(r["holon"]),
                        "equipment",
                        "IDLE",
                        f"dissolve() of {local.stations[st].id}",
                    )
        for holon in local.order_of_holon:
            if self._state(holon) == ORDER["IN_REPLAN"]:
                self._fire(holon, "order", "PLANNED", "update_schedule(): reorganised plan")
        for unit in list(local.unit_transports):
            equipment_rules.position_transporter(system, unit)
        self._done(ctx, self.clock.now - ctx.t, self.schedule.makespan_s)

    # ------------------------------------------------------------------ AUTO

    def _auto(self, ctx: _Context, spare: str | None) -> None:
        now = self.clock.now
        limit = self.predict_limit_s if self.predict_limit_s is not None else self.replan_limit_s
        t0 = time.perf_counter()
        plan, charge, wall, raw = self.replan(now, limit)
        pred_ro = None if plan is None else plan.makespan_s
        pred_lf = None
        lf_wall = 0.0
        if spare is not None:
            t1 = time.perf_counter()
            pred_lf = self.predict_local_fix(charge if plan is not None else 0.0)
            lf_wall = time.perf_counter() - t1
        self.prediction_wall_s += time.perf_counter() - t0
        ctx.entry["prediction_wall_s"] = {
            "REORGANIZATION": round(wall, 3),
            "LOCAL_FIX": round(lf_wall, 3),
        }
        predicted = {"LOCAL_FIX": pred_lf, "REORGANIZATION": pred_ro}
        if pred_lf is None and pred_ro is None:
            self._decided(ctx, "REORGANIZATION", "auto: neither strategy can complete")
            self._predictions(ctx, predicted)
            self._reorganize(ctx, None)
            return
        if pred_lf is not None and (pred_ro is None or pred_lf <= pred_ro):
            why = f"auto: LOCAL_FIX predicted {pred_lf:.1f} s" + (
                f" <= REORGANIZATION {pred_ro:.1f} s"
                if pred_ro is not None
                else " (no new plan without the failed unit)"
            )
            self._decided(ctx, "LOCAL_FIX", why)
            self._predictions(ctx, predicted)
            self._local_fix(ctx, spare, charge if plan is not None else 0.0)
        else:
            why = f"auto: REORGANIZATION predicted {pred_ro:.1f} s" + (
                f" < LOCAL_FIX {pred_lf:.1f} s"
                if pred_lf is not None
                else f" ({self._no_spare(ctx.unit)})"
            )
            self._decided(ctx, "REORGANIZATION", why)
            self._predictions(ctx, predicted)
            self._reorganize(ctx, plan, charge, wall, raw)

    def predict_local_fix(self, delay_s: float) -> float | None:
        """The completion time if this failure is fixed locally, `delay_s` after it: the same
        run replayed on a fresh in-memory store up to the failure, then the local fix,
        simulated to the end (None if it does not complete)."""
        from lmas_kg.knowledge.store import KnowledgeStore
        from lmas_kg.simulation.engine import Execution

        skip = {ns.EXECUTION_GRAPH, ns.PLAN_GRAPH}
        store = KnowledgeStore(load_ontology=False)
        store.add_quads(
            q
            for q in self.ex.store.quads()
            if not (isinstance(q.graph_name, ox.NamedNode) and q.graph_name.value in skip)
        )
        store_schedule(store, self.original)
        ex = Execution(store, self.case, noise=self.ex.noise)
        SwitchMechanism(
            ex,
            self.original,
            list(self.handled_specs),
            replan_limit_s=self.replan_limit_s,
            threads=self.threads,
            seed=self.seed,
            charge_factor=self.charge_factor,
            charge_s=self.charge_fixed_s,
            replay=[*self.decisions, Decision("LOCAL_FIX", delay_s=delay_s)],
            predicting=True,
        )
        ex.run()
        rows = store.select(render_holons("executed_operations"))
        ends = [float(r["end"].value) for r in rows if r.get("end") is not None]
        if len(ends) < len(self.original.operations):
            return None
        return max(ends)
