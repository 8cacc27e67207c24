"""The factory's state for a reorganisation: a thin adapter from the execution to the planner.

`PlanningState.from_schedule(case, schedule, now)` describes a factory that executed
`schedule` exactly up to `now`. After a local fix or with noise the execution has drifted
from its plan, so `as_executed` first writes the plan in force as it really went: every
begun activity with its executed times (running ones with their expected end), every
activity not begun no earlier than `now`. The planner then freezes what has begun and
re-plans the rest from `now`, without the failed units.

`shifted` charges the planning time to the simulated clock: everything the new plan adds
moves `charge_s` later (nothing new can start while the planner runs), which keeps every
rule of planning.md, since every constraint between something frozen and something new is
of the form new >= frozen.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Collection, Sequence

from lmas_kg.holons.sparql import render
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case, EquipmentUnit
from lmas_kg.knowledge.query_files import bound, value
from lmas_kg.planning.problem import PlanningState
from lmas_kg.planning.schedule import Cell, PlannedTransport, Schedule
from lmas_kg.simulation.engine import Execution

EPS_S = 1e-3  # `now` for the planner is the failure time plus this (strictly after it)


def _station_iri(station_id: str) -> str:
    return ns.instance_iri("station", station_id)


def _cell(xs: Sequence[int]) -> Cell:
    """A cell as a tuple (a schedule read from JSON may hold lists)."""
    return xs[0], xs[1]


def as_executed(
    ex: Execution, plan: Schedule, move_iris: list[str], transport_iris: list[str], now: float
) -> Schedule:
    """The plan in force rewritten with what really happened up to `now` (see module doc)."""
    world = ex.world
    later = now + 2 * EPS_S
    out = copy.deepcopy(plan)
    # operations: executed, running, or not begun
    executed: dict[str, tuple[float, float | None]] = {}
    for row in ex.store.select(render("executed_operations")):
        began = value(row.get("start"))
        if began is not None:
            ended = value(row.get("end"))
            executed[bound(row, "id")] = (float(began), None if ended is None else float(ended))
    running_end = {ex.system.local.ops[op].id: end for op, (_, end) in world.running.items()} | {
        ex.system.local.ops[op].id: now + rest for op, rest in world.held.items()
    }
    # begun transports and where they end: the op they deliver to keeps its station
    transports = []
    for i, t in enumerate(out.transports):
        rec = world.transports.get(transport_iris[i])
        if rec is not None:
            dur = t.end_s - t.start_s
            t.start_s, t.end_s = rec[0], rec[1] if rec[1] is not None else rec[0] + dur
        else:
            dur = t.end_s - t.start_s
            t.start_s = max(t.start_s, later)
            t.end_s = t.start_s + dur
        transports.append((t, rec is not None))
    begun_inbound: dict[str, float] = {}  # assembly -> end of its last begun transport
    for t, begun in transports:
        if begun:
            begun_inbound[t.assembly] = max(begun_inbound.get(t.assembly, 0.0), t.end_s)
    for o in out.operations:
        if o.id in executed:
            start, end = executed[o.id]
            dur = o.end_s - o.start_s
            o.start_s = start
            o.end_s = end if end is not None else running_end.get(o.id, start + dur)
        else:
            dur = o.end_s - o.start_s
            o.start_s = max(o.start_s, later, begun_inbound.get(o.assembly, 0.0))
            o.end_s = o.start_s + dur
    # stations: as formed (setup begun), or planned no earlier than now
    for s in out.stations:
        if "abandoned" in s.extra:  # never formed: its times are when its units got there
            continue
        formed = world.stations.get(_station_iri(s.id))
        setup = s.ready_s - s.setup_start_s
        if formed is not None and formed.setup_start is not None:
            s.setup_start_s = formed.setup_start
            s.ready_s = formed.ready if formed.ready is not None else formed.setup_start + setup
        elif s.setup_start_s < later:
            s.setup_start_s, s.ready_s = later, later + setup
        if formed is not None and formed.dissolve is not None:
            s.dissolve_s = formed.dissolve
        else:
            s.dissolve_s = max(s.dissolve_s, later, s.ready_s)
    for i, m in enumerate(out.equipment_moves):
        rec = world.moves.get(move_iris[i])
        dur = m.end_s - m.start_s
        if rec is not None:
            m.start_s, m.end_s = rec[0], rec[1] if rec[1] is not None else rec[0] + dur
        else:
            m.start_s = max(m.start_s, later)
            m.end_s = m.start_s + dur
    ends = [o.end_s for o in out.operations]
    out.makespan_s = max(ends) if ends else None
    out.status = "executing"
    return out


def handing_on(state: PlanningState) -> PlanningState:
    """`state` with every standing station whose unit the state has already promised to a
    later kept station taking no new work: it dissolves when its frozen work ends, as the
    plan in force had it, so the unit can leave for the next one. The planner counts units
    by type only (and the unit's move to the later station is history, fixed), so new work
    there could keep the unit past the later station's setup: the unit would be in two
    stations at once (checker rule `unit-double-booked`), and in the execution it waits for
    the earlier station to be RESOLVED (`equipment_can_move.rq`) while that station waits
    for work that needs the later one, which never forms."""
    kept = state.stations
    later_of: dict[str, float] = {}  # unit -> setup start of its latest kept station
    for fs in kept.values():
        for u in fs.equipment:
            later_of[u] = max(later_of.get(u, fs.setup_start_s), fs.setup_start_s)
    closed = {
        sid: dataclasses.replace(fs, accepts_new_work=False)
        for sid, fs in kept.items()
        if fs.dissolve_s is None
        and fs.accepts_new_work
        and any(later_of[u] > fs.setup_start_s for u in fs.equipment)
    }
    if not closed:
        return state
    return dataclasses.replace(state, stations={**kept, **closed})


def withheld(state: PlanningState, units: Collection[str]) -> PlanningState:
    """`state` with `units` out of service (a maintenance window): the planner never gives
    them new work, as it does not a failed unit's, but what they are committed to in the
    frozen zone stays: every kept station holding one finishes its frozen work and then
    dissolves (it takes no new work, as `handing_on`'s do), so the unit is free from then on
    and the station's other units too."""
    out = frozenset(units) - state.failed_units
    if not out:
        return state
    closed = {
        sid: dataclasses.replace(fs, accepts_new_work=False)
        for sid, fs in state.stations.items()
        if fs.dissolve_s is None and fs.accepts_new_work and out & set(fs.equipment)
    }
    return dataclasses.replace(
        state, stations={**state.stations, **closed}, failed_units=state.failed_units | out
    )


def from_where_they_are(case: Case, schedule: Schedule, state: PlanningState) -> Schedule:
    """A sub-assembly carried to a station that then failed waits at that station's cell B,
    but the planner (which knows an assembly's place only from its frozen operations)
    plans it from its last station's cell A. Write the detour as legs: the executed
    A -> B stays, and the planner's first new transport of the assembly (A -> C) becomes a
    leg B -> C (or is dropped when the next operation is at B); when the next operation is
    back at A (no planned transport) a leg B -> A is added. A leg is given to a transporter
    that can reach B empty after the sub-assembly arrived and deliver it before the next
    operation starts without delaying its other trips, the planner's own first (then the
    earliest delivery); the checker accepts such a chain of legs (planning/checker/transport.py)."""
    stranded = state.stranded
    if not stranded:
        return schedule
    out = copy.deepcopy(schedule)
    speed = {u.id: 1.0 for u in case.equipment}
    types = {e.id: e for e in case.equipment_types}
    for u in case.equipment:
        et = types.get(u.equipment_type)
        speed[u.id] = (et.speed_m_s if et is not None else None) or 1.0
    carriers = [
        u
        for u in case.equipment
        if (et := types.get(u.equipment_type)) is not None and et.is_transporter
    ]
    cell_of_station = {s.id: _cell(s.cell) for s in out.stations}
    begun = state.history.transports if state.history is not None else []
    hist = {(t.assembly, t.start_s) for t in begun}
    for asm, (cell, free_at, transporter) in stranded.items():
        nxt = min(
            (o for o in out.operations if o.assembly == asm and o.id not in state.operations),
            key=lambda o: o.start_s,
            default=None,
        )
        if nxt is None:
            continue
        target = cell_of_station[nxt.station]
        tr = min(
            (t for t in out.transports if t.assembly == asm and (asm, t.start_s) not in hist),
            key=lambda t: t.start_s,
            default=None,
        )
        planned = tr if tr is not None and tr.end_s <= nxt.start_s + 1e-9 else None
        if planned is not None:
            out.transports.remove(planned)
        if target == cell:
            continue
        earliest = max(free_at, state.now_s)
        prefer = planned.transporter if planned is not None else transporter
        leg = _free_leg(case, out, carriers, speed, cell, target, earliest, nxt.start_s, prefer)
        if leg is None:  # no transporter fits: the best effort of old, a rule may fire
            who = prefer
            start = max(earliest, planned.start_s if planned is not None else earliest)
            dist = case.shop_floor.distance_m(cell, target)
            leg = (who, start, start + dist / speed.get(who, 1.0))
        who, start, end = leg
        out.transports.append(PlannedTransport(asm, who, cell, target, start, end))
    return out


def _free_leg(
    case: Case,
    schedule: Schedule,
    carriers: list[EquipmentUnit],
    speed: dict[str, float],
    src: Cell,
    dst: Cell,
    earliest: float,
    deadline: float,
    prefer: str | None,
) -> tuple[str, float, float] | None:
    """(transporter, start, end) of a leg src -> dst starting no earlier than `earliest` and
    ending by `deadline`, in a gap of a transporter's trips that its empty travel allows."""
    dist = case.shop_floor.distance_m
    best: tuple[tuple[bool, float], tuple[str, float, float]] | None = None
    for u in carriers:
        v = speed.get(u.id, 1.0)
        trips = sorted(
            (t for t in schedule.transports if t.transporter == u.id),
            key=lambda t: (t.start_s, t.end_s),
        )
        place, free = _cell(u.location), 0.0
        for i in range(len(trips) + 1):
            start = max(earliest, free + dist(place, src) / v)
            end = start + dist(src, dst) / v
            nxt = trips[i] if i < len(trips) else None
            fits = end <= deadline + 1e-9 and (
                nxt is None or end + dist(dst, _cell(nxt.from_cell)) / v <= nxt.start_s + 1e-9
            )
            if fits:
                key = (u.id != prefer, end)
                if best is None or key < best[0]:
                    best = (key, (u.id, start, end))
                break
            if nxt is None:
                break
            place, free = _cell(nxt.to_cell), nxt.end_s
    return None if best is None else best[1]


def shifted(schedule: Schedule, state: PlanningState, charge_s: float) -> Schedule:
    """`schedule` (planned from `state`) with everything it adds `charge_s` later. A kept
    station dissolves later only when the plan gave it new work: one that only finishes
    its frozen work dissolves as planned, since the next station on its cell or of its
    units may be under way already (units travelling to it, history): holding it longer
    would make them wait at a cell still taken."""
    out = copy.deepcopy(schedule)
    if charge_s <= 0:
        return out
    now = state.now_s
    begun_moves = state.history.equipment_moves if state.history is not None else []
    begun_transports = state.history.transports if state.history is not None else []
    hist_moves = {(m.equipment, m.station) for m in begun_moves}
    hist_tr = {(t.assembly, t.transporter, t.start_s) for t in begun_transports}
    for o in out.operations:
        if o.id not in state.operations:
            o.start_s += charge_s
            o.end_s += charge_s
    new_work = {o.station for o in out.operations if o.id not in state.operations}
    for s in out.stations:
        kept = s.id in state.stations
        if not kept:
            s.setup_start_s += charge_s
            s.ready_s += charge_s
        if s.dissolve_s >= now - 1e-9 and (not kept or s.id in new_work):
            s.dissolve_s += charge_s
    for m in out.equipment_moves:
        if (m.equipment, m.station) not in hist_moves:
            m.start_s += charge_s
            m.end_s += charge_s
    for t in out.transports:
        if (t.assembly, t.transporter, t.start_s) not in hist_tr:
            t.start_s += charge_s
            t.end_s += charge_s
    ends = [o.end_s for o in out.operations]
    out.makespan_s = round(max(ends), 6) if ends else None
    return out
