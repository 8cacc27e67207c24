"""LOCAL_FIX: the failed unit's station calls the nearest free spare of its type (SA03).

The spare takes over the failed unit's place in the plan in force: at its station and at
the later stations it was still to join. Where work was left on the station (or it was
still forming) the station re-sets up when the spare has arrived (FAILURE -> IN_SETUP ->
IDLE) and the order holons it paused resume (only those whose next work needed the
station paused: the other assemblies went on); the rest of the plan slips by cause and
effect. A
station with no work left is repaired without a resetup.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

from lmas_kg.disruption.run import (
    EQUIPMENT,
    LOCAL_FIX,
    ORDER,
    Decision,
    Handling,
    LocalFixEntry,
    SwitchHolon,
    unit_holon,
    unit_iri,
)
from lmas_kg.holons import equipment as equipment_rules
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.query_files import iri, render_query
from lmas_kg.planning.schedule import PlannedMove
from lmas_kg.simulation.physics import cell_of


def _spare_types(case: Case, unit_id: str) -> set[str]:
    utype = next(u.equipment_type for u in case.equipment if u.id == unit_id)
    return {e.id for e in case.equipment_types if e.spare_for == utype}


def no_spare_reason(case: Case, unit_id: str) -> str:
    """Why unit `unit_id` cannot be fixed locally (there is no free spare for it)."""
    types = _spare_types(case, unit_id)
    if not types:
        return f"LOCAL_FIX impossible: no spare type for the type of {unit_id}"
    return f"LOCAL_FIX impossible: no free spare of type {', '.join(sorted(types))}"


def find_spare(smh: SwitchHolon, unit_id: str, station: str | None) -> str | None:
    """The nearest free spare of the failed unit's type: idle, in no standing station,
    no planned move left, not failed."""
    types = _spare_types(smh.case, unit_id)
    system, world = smh.system, smh.world
    target = None if station is None else cell_of(system.local.stations[station].cell)
    best: tuple[tuple[int, str], str] | None = None
    for u in smh.case.equipment:
        if u.equipment_type not in types or u.id in smh.run.failed:
            continue
        it = unit_iri(u.id)
        if smh.state_of(unit_holon(u.id)) != EQUIPMENT["IDLE"] or it not in world.where:
            continue
        if system.store.select(render_query("disruption/unit_station", unit=iri(it))):
            continue
        if any(m not in system.started for m in system.local.unit_moves.get(it, [])):
            continue
        here = cell_of(world.where[it])
        dist = 0 if target is None else abs(here[0] - target[0]) + abs(here[1] - target[1])
        if best is None or (dist, u.id) < best[0]:
            best = ((dist, u.id), u.id)
    return None if best is None else best[1]


def _travel_s(case: Case, unit_id: str, a: Sequence[int], b: Sequence[int]) -> float:
    utype = next(u.equipment_type for u in case.equipment if u.id == unit_id)
    speed = next(e.speed_m_s for e in case.equipment_types if e.id == utype) or 1.0
    return case.shop_floor.distance_m((a[0], a[1]), (b[0], b[1])) / speed


def _station_id(smh: SwitchHolon, ctx: Handling) -> str | None:
    return None if ctx.station is None else smh.system.local.stations[ctx.station].id


def _resets_up(ctx: Handling) -> bool:
    """Does the failed unit's station set up again with the spare (work left, or still
    forming)?"""
    return ctx.station is not None and (ctx.has_work or ctx.kind == "forming")


def _still_to_join(smh: SwitchHolon, unit_id: str, station_id: str | None) -> set[str]:
    """The stations (ids) the unit was still to join, besides `station_id`."""
    run = smh.run
    return {
        m.station
        for i, m in enumerate(run.schedule.equipment_moves)
        if m.equipment == unit_id
        and run.move_iris[i] not in smh.system.started
        and m.station != station_id
    }


def begin(smh: SwitchHolon, ctx: Handling, spare: str, delay_s: float) -> None:
    """Fix the failure `ctx` with `spare`, called `delay_s` after the failure (the time
    the decision took)."""
    smh.run.decisions.append(Decision(LOCAL_FIX, delay_s=delay_s))
    if _resets_up(ctx) or _still_to_join(smh, ctx.unit, _station_id(smh, ctx)):
        ctx.entry["replacement"] = spare
        smh.system.store.update(
            render_query(
                "disruption/record_replacement",
                disruption=iri(ctx.entry["iri"]),
                spare=iri(unit_iri(spare)),
            )
        )
    if delay_s > 0:
        ctx.entry["decision_delay_s"] = round(delay_s, 6)
        smh.run.busy_until = max(smh.run.busy_until or 0.0, ctx.t + delay_s)
        smh.clock.at(ctx.t + delay_s, call_spare, smh, ctx, spare)
    else:
        call_spare(smh, ctx, spare)


def call_spare(smh: SwitchHolon, ctx: Handling, spare: str) -> None:
    """The spare takes the failed unit's place in the plan in force, which is put in force
    again; the station re-sets up (or, with no work left, is repaired at once)."""
    run, now = smh.run, smh.clock.now
    if run.busy_until is not None and now >= run.busy_until - 1e-9:
        run.busy_until = None
    _give_the_spare_the_place(smh, ctx, spare)
    if ctx.station is None:
        smh.record_outcome(ctx, now - ctx.t, None)
        return
    if _resets_up(ctx):
        _resetup(smh, ctx, ctx.station, spare)
    else:
        st = smh.system.local.stations[ctx.station]
        smh.system.fire(st.holon, "station", "IDLE", "repair without resetup: no work left here")
        smh.record_outcome(ctx, now - ctx.t, None)
        run.fixes.append(LocalFixEntry(st.id, ctx.t, ctx.unit, None, "no-work", ctx.formation))


def _give_the_spare_the_place(smh: SwitchHolon, ctx: Handling, spare: str) -> None:
    """The plan in force with `spare` where the failed unit was still to be: at its
    station (resetup) or left out of it (no work left), and at the later stations; the
    spare's trip there starts now, from where it is."""
    system, run, now = smh.system, smh.run, smh.clock.now
    sched = copy.deepcopy(run.schedule)
    moves, trs = list(run.move_iris), list(run.transport_iris)
    f = ctx.unit
    spare_cell = cell_of(smh.world.where[unit_iri(spare)])
    st_id = _station_id(smh, ctx)
    resetup = _resets_up(ctx)
    later = _still_to_join(smh, f, st_id)  # the spare takes f's place there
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
            m.start_s, m.end_s = now, now + _travel_s(smh.case, spare, spare_cell, m.to_cell)
            retargeted = True
        elif first and not resetup:  # the spare starts where it is
            m.from_cell = spare_cell
            m.end_s = m.start_s + _travel_s(smh.case, spare, spare_cell, m.to_cell)
        first = False
    if resetup and not retargeted and st_id is not None:
        cell = next(s.cell for s in sched.stations if s.id == st_id)
        trip = _travel_s(smh.case, spare, spare_cell, cell)
        sched.equipment_moves.append(
            PlannedMove(spare, st_id, spare_cell, (cell[0], cell[1]), now, now + trip)
        )
        moves.append(ns.instance_iri("equipment-move", f"fix{ctx.n}-{spare}"))
    run.adopt(system, sched, moves, trs)


def _resetup(smh: SwitchHolon, ctx: Handling, station: str, spare: str) -> None:
    """The station is formed anew: its remaining units leave SETUP, it calls the spare."""
    system = smh.system
    st = system.local.stations[station]
    if ctx.kind == "standing":
        equipment_rules.leave_setup(
            system, station, f"resetup of {st.id}: the station is formed anew"
        )
        system.started.discard(station)
        rec = smh.world.stations.get(station)
        if rec is not None:  # formed anew: the first setup is the first formation's
            rec.setup_start = rec.ready = None
    smh.run.resetups[station] = ctx
    system.fire(st.holon, "station", "IN_SETUP", f"resetup(): calls spare {spare}")


def resetup_done(smh: SwitchHolon, station: str) -> None:
    """The station set up with the spare: the local fix is done, the order holons it paused
    resume."""
    ctx = smh.run.resetups.pop(station, None)
    if ctx is None:
        return
    system = smh.system
    for oh in ctx.paused:
        if smh.state_of(oh) == ORDER["PAUSED"]:
            system.fire(oh, "order", "IN_PROCESS", "unpause(): local fix done")
    now = smh.clock.now
    spare = ctx.entry["replacement"]
    spare_iri = unit_iri(spare)
    local = system.local
    arrived = max(
        (
            end
            for mv, (_, end) in smh.world.moves.items()
            if end is not None
            and mv in local.moves
            and local.moves[mv].unit == spare_iri
            and local.moves[mv].station == station
        ),
        default=now,
    )
    entry = LocalFixEntry(
        local.stations[station].id, ctx.t, ctx.unit, spare, ctx.kind, ctx.formation, arrived
    )
    smh.run.fixes.append(entry)
    smh.record_outcome(ctx, now - ctx.t, None)
