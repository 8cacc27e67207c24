"""REORGANIZATION: re-plan the rest from the state at the failure, without the failed units.

Order holons and idle stations go IN_REPLAN; what has begun is kept, the rest is re-planned
(`state.py` describes the factory to the planner), the planning time is charged to the
simulated clock, and the new plan replaces the old one for every holon (the old one is kept
as superseded). When the charge has passed, the stations the new plan keeps go back to
IDLE, the others are dissolved, and the order holons are PLANNED again.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from lmas_kg.disruption.plan_store import match_iris
from lmas_kg.disruption.run import (
    LOCAL_FIX,
    ORDER,
    REORGANIZATION,
    STATION,
    Decision,
    Handling,
    SwitchHolon,
)
from lmas_kg.disruption.state import (
    EPS_S,
    as_executed,
    from_where_they_are,
    handing_on,
    shifted,
)
from lmas_kg.holons import equipment as equipment_rules
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.query_files import bound, iri, local_id, render_query
from lmas_kg.planning.problem import PlanningState
from lmas_kg.planning.schedule import Schedule


@dataclass(frozen=True)
class Replan:
    """A re-plan from the state at a failure."""

    plan: Schedule | None  # the plan to put in force, charge included (None: none found)
    charge_s: float  # the simulated seconds it costs
    wall_s: float | None  # its planning wall time (None: replayed)
    raw: Schedule | None  # the planner's answer (None: replayed)


def replan(smh: SwitchHolon, now: float, limit_s: float) -> Replan:
    """Re-plan from the state at `now` without the failed units, in `limit_s` seconds."""
    from lmas_kg.planning.scheduler import plan  # the solvers load when first needed

    run, case, options = smh.run, smh.case, smh.options
    executed = as_executed(smh.ex, run.schedule, run.move_iris, run.transport_iris, now)
    state = handing_on(PlanningState.from_schedule(case, executed, now + EPS_S, run.failed))
    # no new station takes the id of one in an earlier plan: its holon has a history
    earlier = [smh.original, *(s for _, s in run.superseded)]
    named = {st.id for p in earlier for st in p.stations}
    state = dataclasses.replace(state, station_ids=state.station_ids | named)
    t0 = time.perf_counter()
    new = plan(case, time_limit_s=limit_s, threads=options.threads, state=state, seed=options.seed)
    wall = time.perf_counter() - t0
    if not new.operations:
        return Replan(None, 0.0, wall, new)
    charge = options.charge_for(wall)
    fixed = from_where_they_are(case, new, state)
    return Replan(shifted(fixed, state, charge), charge, wall, new)


def begin(smh: SwitchHolon, ctx: Handling, replanned: Replan | None) -> None:
    """Reorganise after the failure `ctx` with `replanned` (None: re-plan now)."""
    if replanned is None:
        replanned = replan(smh, smh.clock.now, smh.options.replan_limit_s)
    if replanned.plan is None:
        _give_up(smh, ctx, replanned.raw)
        return
    plan, charge = replanned.plan, replanned.charge_s
    smh.run.decisions.append(Decision(REORGANIZATION, plan=plan, charge_s=charge))
    _record(ctx, plan, replanned)
    holding = _hold_for_the_new_plan(smh, ctx)
    _put_in_force(smh, plan)
    # station holons of the old plan that the new one does not name stay INIT: they were
    # never formed (the rules look their stations up in the plan in force)
    now = smh.clock.now
    smh.run.busy_until = now + charge
    smh.clock.at(now + charge, finish, smh, ctx, holding)


def _give_up(smh: SwitchHolon, ctx: Handling, raw: Schedule | None) -> None:
    reasons = (raw.extra or {}).get("reasons", []) if raw is not None else []
    ctx.entry["reorganization"] = {
        "status": raw.status if raw is not None else None,
        "reasons": reasons,
    }
    ctx.entry["outcome"] = "no new plan: the work of the failed station is lost"
    for oh in ctx.affected:  # paused or not: their work on the station is lost
        if smh.state_of(oh) not in (ORDER["DONE"], ORDER["FAILURE"]):
            smh.system.fire(oh, "order", "FAILURE", "fail(): no plan without the failed unit")
    smh.record_outcome(ctx, 0.0, None)


def _record(ctx: Handling, plan: Schedule, replanned: Replan) -> None:
    ctx.entry["charge_s"] = round(replanned.charge_s, 6)
    if replanned.wall_s is not None:
        ctx.entry["planning_wall_s"] = round(replanned.wall_s, 3)
    raw = replanned.raw
    if raw is not None:
        ctx.entry["reorganization"] = {
            "status": raw.status,
            "makespan_s": plan.makespan_s,
            "gap": raw.gap,
            "lower_bound_s": raw.lower_bound_s,
            "solve_time_s": raw.solve_time_s,
        }
    if ctx.entry.get("predicted") is None:
        ctx.entry["predicted"] = {LOCAL_FIX: None, REORGANIZATION: plan.makespan_s}


def _hold_for_the_new_plan(smh: SwitchHolon, ctx: Handling) -> list[str]:
    """Order holons (but those whose assembly has an operation running, which may finish
    meanwhile) and idle or failed stations wait IN_REPLAN; return those station holons."""
    system = smh.system
    running = {system.local.ops[op].assembly for op in smh.world.running}
    for holon, assembly in system.local.assembly_of_holon.items():
        state = smh.state_of(holon)
        if state in (ORDER["DONE"], ORDER["IN_REPLAN"]):
            continue
        if assembly in running and state != ORDER["PAUSED"]:
            continue  # it may finish while the planner runs; a paused one cannot
        system.fire(holon, "order", "IN_REPLAN", f"replan(): reorganisation, {ctx.unit} failed")
    holding: list[str] = []
    stations = render_query("disruption/holons_of_class", **{"class": iri(ns.HOL + "StationHolon")})
    for r in system.store.select(stations):
        h = bound(r, "holon")
        if bound(r, "state") in (STATION["FAILURE"], STATION["IDLE"]):
            system.fire(h, "station", "IN_REPLAN", "replan(): reorganisation")
            holding.append(h)
    return holding


def _put_in_force(smh: SwitchHolon, plan: Schedule) -> None:
    """`plan` replaces the plan in force, which is kept as superseded."""
    run, now = smh.run, smh.clock.now
    executed = as_executed(smh.ex, run.schedule, run.move_iris, run.transport_iris, now)
    moves, trs = match_iris(plan, executed, run.move_iris, run.transport_iris, run.revision + 1)
    run.superseded.append((f"{smh.case.name}-rev{run.revision}", run.schedule))
    run.adopt(smh.system, plan, moves, trs)


def finish(smh: SwitchHolon, ctx: Handling, holding: list[str]) -> None:
    """The new plan is in force: the stations it keeps are IDLE again, the others (and
    those with a failed unit) are dissolved, the order holons PLANNED."""
    system, run = smh.system, smh.run
    run.busy_until = None
    local = system.local
    abandoned = {s.id for s in run.schedule.stations if "abandoned" in s.extra}
    for h in holding:
        st = local.station_of_holon.get(h)
        failed_here = st is not None and (
            local.stations[st].id in abandoned
            or any(local_id(u) in run.failed for u in local.stations[st].members)
        )
        if st is not None and not failed_here:
            system.fire(h, "station", "IDLE", "update_schedule(): reorganised plan")
            continue
        system.fire(h, "station", "RESOLVED", "update_schedule(): dissolved by the new plan")
        if st is None:
            continue
        smh.world.dissolve(st)
        equipment_rules.leave_setup(system, st, f"dissolve() of {local.stations[st].id}")
    for holon in local.assembly_of_holon:
        if smh.state_of(holon) == ORDER["IN_REPLAN"]:
            system.fire(holon, "order", "PLANNED", "update_schedule(): reorganised plan")
    for unit in list(local.unit_transports):
        equipment_rules.position_transporter(system, unit)
    smh.record_outcome(ctx, smh.clock.now - ctx.t, run.schedule.makespan_s)
