"""From a plan in ticks to a Schedule: concrete units, transporters, moves and times.

Units by interval colouring (always succeeds thanks to the allowances, or follows given
unit sequences for exact travel), transporters likewise, equipment moves and transports
with exact times (docs/planning.md, §4).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.instance import Instance, Solution
from lmas_kg.planning.problem import seconds, ticks
from lmas_kg.planning.schedule import (
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)


@dataclass
class Realised:
    schedule: Schedule
    unit_sequences: dict[str, list[int]]  # unit -> station indices in the solution
    transporter_of: dict[str, str] = field(default_factory=dict)  # destination op -> id


class Unrealisable(RuntimeError):
    """A solution whose stations, units or transports cannot be given exact times: a unit
    cannot reach its station by its setup, or no unit or transporter is free."""


def realise(
    inst: Instance,
    sol: Solution,
    unit_sequences: dict[str, list[int]] | None = None,
) -> Realised:
    """Concrete units, transporters, moves and transports for a solution; exact times.

    Units: stations in order of setup; each takes free units of the needed types nearest
    to its cell, which arrive exactly at its setup start (or, with `unit_sequences`, the
    units follow the given station sequences). Transporters: transports in order of
    (start - allowance), each on the free transporter nearest to its pick-up. The
    allowances guarantee a free unit / transporter always exists; `RuntimeError` if not.
    """
    prob = inst.problem
    state = prob.state
    fstations = state.stations
    real_end: dict[int, float] = {}
    op_end: dict[str, float] = {}
    for o, i in sol.op_station.items():
        if o in prob.frozen:
            op_end[o] = prob.frozen[o].end_s
        else:
            p = prob.operation_by_id[o].time_on(sol.stations[i].kind)
            assert p is not None, f"{o} is on a station type that cannot do it"
            op_end[o] = seconds(sol.op_start[o]) + p
        real_end[i] = max(real_end.get(i, -1.0), op_end[o])
    dissolve_s: dict[int, float] = {}
    for i, st in enumerate(sol.stations):
        kind = prob.kind_by_id[st.kind]
        ready = seconds(st.setup) + kind.setup_s
        if st.frozen_id is not None:
            fs = fstations[st.frozen_id]
            if fs.dissolve_s is not None:
                dissolve_s[i] = fs.dissolve_s
            elif not fs.accepts_new_work:
                dissolve_s[i] = seconds(st.dissolve)
            else:
                dissolve_s[i] = max(fs.ready_s, real_end.get(i, fs.ready_s), state.now_s)
        else:
            dissolve_s[i] = max(ready, real_end.get(i, ready))
    if unit_sequences is None and sol.unit_seq is not None:
        unit_sequences = sol.unit_seq
    if unit_sequences is None:
        station_units, moves, unit_seq = _colour_units(inst, sol, dissolve_s)
    else:
        station_units, moves = _follow_units(inst, sol, dissolve_s, unit_sequences)
        unit_seq = unit_sequences
    # station ids: keep frozen ids, number new ones after them in setup order
    ids: dict[int, str] = {}
    taken = set(fstations) | state.station_ids
    n = 1
    for i in sorted(range(len(sol.stations)), key=lambda i: (sol.stations[i].setup, i)):
        st = sol.stations[i]
        if st.frozen_id is not None:
            ids[i] = st.frozen_id
            continue
        while f"SH_{n}" in taken:
            n += 1
        ids[i] = f"SH_{n}"
        taken.add(ids[i])
    planned_st = []
    for i, st in enumerate(sol.stations):
        kind = prob.kind_by_id[st.kind]
        extra = {}
        if st.frozen_id is not None:
            fs = fstations[st.frozen_id]
            setup_s, ready_s = fs.setup_start_s, fs.ready_s
            if fs.abandoned is not None:
                at_s, failed = fs.abandoned
                extra = {"abandoned": {"at_s": at_s, "failed_units": list(failed)}}
        else:
            setup_s = seconds(st.setup)
            ready_s = setup_s + kind.setup_s
        units = list(station_units[i])
        planned_st.append(
            PlannedStation(ids[i], st.kind, st.cell, units, setup_s, ready_s, dissolve_s[i], extra)
        )
    for mv in moves:
        mv.station = ids[int(mv.station[1:])]
    if state.history is not None:
        moves = [*state.history.equipment_moves, *moves]
    # ----- operations
    planned_ops = []
    for op in prob.operations:
        i = sol.op_station[op.id]
        start = prob.frozen[op.id].start_s if op.id in prob.frozen else seconds(sol.op_start[op.id])
        planned_ops.append(
            PlannedOperation(
                op.id, op.assembly, op.order, op.operation_type, ids[i], start, op_end[op.id]
            )
        )
    # ----- transports
    tr_pos = {t.id: t.cell for t in prob.transporters}
    tr_free = {t.id: t.release_s for t in prob.transporters}
    tr_speed = {t.id: t.speed_m_s for t in prob.transporters}
    jobs = []
    for a in prob.assemblies:
        seq = sol.sequence[a.id]
        for x, y in itertools.pairwise(seq):
            if y in prob.frozen:
                continue
            cx = sol.stations[sol.op_station[x]].cell
            cy = sol.stations[sol.op_station[y]].cell
            if cx == cy:
                continue
            ts = sol.transport_start.get(y)
            if ts is None:
                ts = ticks(op_end[x])
            jobs.append((ts - inst.transporter_delta, ts, a.id, cx, cy, y))
    transports = list(state.history.transports) if state.history is not None else []
    given = sol.transporter_of
    if given is not None:  # the exact model's own assignment: in order of start
        jobs = [(ts, ts, asm, cx, cy, y) for _, ts, asm, cx, cy, y in jobs]
    used_by: dict[str, str] = {}
    for _, ts, asm, cx, cy, y in sorted(jobs):
        start = seconds(ts)
        free = [
            t
            for t in tr_pos
            if tr_free[t] + prob.travel_s(tr_pos[t], cx, tr_speed[t]) <= start + 1e-9
        ]
        if given is not None and y in given:
            free = [t for t in free if t == given[y]]
        if not free:
            raise Unrealisable(f"no free transporter for {asm} at {start} s")
        t = min(free, key=lambda t: (prob.cells_apart(tr_pos[t], cx), tr_free[t], t))
        used_by[y] = t
        end = start + prob.travel_s(cx, cy, tr_speed[t])
        transports.append(PlannedTransport(asm, t, cx, cy, start, end))
        tr_pos[t] = cy
        tr_free[t] = end
    makespan = max((op.end_s for op in planned_ops), default=0.0)
    sched = Schedule(
        case=prob.name,
        status="feasible",
        makespan_s=round(makespan, 6),
        lower_bound_s=None,
        gap=None,
        solve_time_s=0.0,
        solver={},
        stations=sorted(planned_st, key=lambda s: (s.setup_start_s, s.id)),
        operations=planned_ops,
        transports=sorted(transports, key=lambda t: (t.start_s, t.assembly)),
        equipment_moves=sorted(moves, key=lambda m: (m.start_s, m.equipment)),
    )
    return Realised(sched, unit_seq, used_by)


def _colour_units(
    inst: Instance, sol: Solution, dissolve_s: dict[int, float]
) -> tuple[dict[int, list[str]], list[PlannedMove], dict[str, list[int]]]:
    """Units by interval colouring: each station takes the nearest free units (§4)."""
    prob = inst.problem
    fstations = prob.state.stations
    unit_pos: dict[str, Cell] = {u.id: u.cell for u in prob.units}
    unit_free: dict[str, float] = {u.id: u.release_s for u in prob.units}
    unit_speed = {u.id: u.speed_m_s for u in prob.units}
    unit_type = {u.id: u.equipment_type for u in prob.units}
    station_units: dict[int, list[str]] = {}
    moves: list[PlannedMove] = []
    unit_seq: dict[str, list[int]] = {u.id: [] for u in prob.units}
    order = sorted(
        range(len(sol.stations)),
        key=lambda i: (sol.stations[i].frozen_id is None, sol.stations[i].setup, i),
    )
    for i in order:
        st = sol.stations[i]
        if st.frozen_id is not None:
            fs = fstations[st.frozen_id]
            station_units[i] = list(fs.equipment)
            for u in fs.equipment:
                if u in unit_pos:
                    unit_pos[u] = fs.cell
                    unit_free[u] = dissolve_s[i]
                    unit_seq[u].append(i)
            continue
        kind = prob.kind_by_id[st.kind]
        setup_s = seconds(st.setup)
        chosen: list[str] = []
        for e, n in kind.needs:
            cands = [
                u
                for u in unit_pos
                if unit_type[u] == e
                and u not in chosen
                and unit_free[u] + prob.travel_s(unit_pos[u], st.cell, unit_speed[u])
                <= setup_s + 1e-9
            ]
            if len(cands) < n:
                raise Unrealisable(f"no free {e} unit for a {st.kind} station at {setup_s} s")
            cands.sort(key=lambda u: (prob.cells_apart(unit_pos[u], st.cell), unit_free[u], u))
            chosen.extend(cands[:n])
        for u in chosen:
            travel = prob.travel_s(unit_pos[u], st.cell, unit_speed[u])
            start = setup_s - travel
            moves.append(PlannedMove(u, f"#{i}", unit_pos[u], st.cell, start, setup_s))
            unit_pos[u] = st.cell
            unit_free[u] = dissolve_s[i]
            unit_seq[u].append(i)
        station_units[i] = chosen
    return station_units, moves, unit_seq


def _follow_units(
    inst: Instance, sol: Solution, dissolve_s: dict[int, float], seqs: dict[str, list[int]]
) -> tuple[dict[int, list[str]], list[PlannedMove]]:
    """Units along given station sequences (exact travel); RuntimeError if one is late."""
    prob = inst.problem
    fstations = prob.state.stations
    station_units: dict[int, list[str]] = {i: [] for i in range(len(sol.stations))}
    for i, st in enumerate(sol.stations):
        if st.frozen_id is not None:
            station_units[i] = list(fstations[st.frozen_id].equipment)
    moves: list[PlannedMove] = []
    for u_id, seq in seqs.items():
        u = prob.unit_by_id[u_id]
        pos, free = u.cell, u.release_s
        for i in seq:
            st = sol.stations[i]
            if st.frozen_id is None:
                setup_s = seconds(st.setup)
                travel = prob.travel_s(pos, st.cell, u.speed_m_s)
                if setup_s - travel < free - 1e-9:
                    raise Unrealisable(f"{u_id} cannot reach station #{i} in time")
                moves.append(PlannedMove(u_id, f"#{i}", pos, st.cell, setup_s - travel, setup_s))
                station_units[i].append(u_id)
            pos, free = st.cell, dissolve_s[i]
    return station_units, moves


def realise_fixed(inst: Instance, sol: Solution, unit_seq: dict[str, list[int]]) -> Schedule | None:
    """Like `realise`, but units follow the given station sequences (exact travel)."""
    try:
        return realise(inst, sol, unit_sequences=unit_seq).schedule
    except Unrealisable:
        return None
