"""CP-SAT search for the LMAS planning problem (docs/planning.md, "The CP-SAT model").

Pipeline, all in integer ticks (`problem.TICKS_PER_S`):
1. `Instance`: the problem in ticks, the cluster of candidate cells near the resource area,
   and the travel allowances (the longest trip a unit / an empty transporter can need
   between two places the plan can use).
2. `greedy`: a Giffler-Thompson list scheduler that forms, uses and dissolves stations;
   its schedule is valid and is the hint for CP-SAT (first solution in well under a second).
3. `CpModel`: a pool of optional station slots (type fixed, cell chosen among the
   cluster), operations assigned to slots with exact processing times, per-assembly
   circuits over the precedence DAG (any topological order), exact transport times
   between the chosen cells, equipment types as cumulative resources over the slots'
   lifetimes widened by the travel allowance, transporters likewise, one station per
   cell at a time, order release times; objective makespan.
4. `realise`: concrete units and transporters by interval colouring (always succeeds
   thanks to the allowances), equipment moves and transports with exact times.
5. `tighten`: with the unit sequences fixed, a second CP-SAT model replaces the
   allowances by the exact travel between consecutive stations of each unit.
"""

from __future__ import annotations

import itertools
import math
import random
import threading
import time
from dataclasses import dataclass, field

from ortools.sat.python import cp_model

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.problem import (
    TICKS_PER_S,
    Operation,
    PlanningProblem,
    PlanningState,
    seconds,
    ticks,
)
from lmas_kg.planning.progress import ProgressTracker
from lmas_kg.planning.schedule import (
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)

BOUND_CALLBACK = False
SOLVER_PARAMS: dict = {}

# --------------------------------------------------------------------------- instance


@dataclass
class Instance:
    """The problem in integer ticks plus the geometry the engines share."""

    problem: PlanningProblem
    cluster: list[Cell]
    unit_delta: dict[str, int]  # equipment type -> allowance (ticks)
    transporter_delta: int
    transport_ticks: list[int]  # by Manhattan cell distance
    p: dict[str, dict[str, int]]  # op -> kind -> processing ticks
    release: dict[str, int]
    setup: dict[str, int]
    now: int
    capacity: dict[str, int]  # equipment type -> units available to new stations
    concurrency: int  # upper bound on stations alive at once

    @classmethod
    def build(cls, problem: PlanningProblem, cluster_extra: int = 2) -> Instance:
        kinds = problem.buildable_kinds
        cap = dict(problem.unit_count)
        conc = len(problem.allowed_cells)
        common = set.intersection(*[{e for e, _ in k.needs} for k in kinds]) if kinds else set()
        for e in common:
            need = min(n for k in kinds for ee, n in k.needs if ee == e)
            conc = min(conc, cap.get(e, 0) // max(need, 1))
        if not common:
            conc = min(conc, max(1, len(kinds)) * 2)
        conc = max(conc, 1)
        n_cells = min(len(problem.allowed_cells), conc + cluster_extra)
        cluster = problem.cells_by_nearness()[:n_cells]
        state = problem.state
        frozen_cells = [s.cell for s in state.stations.values()]
        # unit allowances: from any place a unit can be to any cluster cell
        unit_delta: dict[str, int] = {}
        speeds: dict[str, float] = {}
        sources: dict[str, set[Cell]] = {}
        for u in problem.units:
            speeds[u.equipment_type] = min(speeds.get(u.equipment_type, math.inf), u.speed_m_s)
            sources.setdefault(u.equipment_type, set()).add(u.cell)
        for e, v in speeds.items():
            src = set(cluster) | set(frozen_cells) | sources[e] | {problem.resource_area}
            unit_delta[e] = max(problem.travel_ticks(v, a, b) for a in src for b in cluster)
        places = set(cluster) | set(frozen_cells) | {t.cell for t in problem.transporters}
        if problem.transporters:
            vt = min(t.speed_m_s for t in problem.transporters)
            tdelta = max(problem.travel_ticks(vt, a, b) for a in places for b in places)
            dmax = problem.rows + problem.cols
            tt = [ticks(d * problem.cell_size_m / vt) for d in range(dmax + 1)]
        else:
            tdelta = 0
            tt = [0]
        p = {o.id: {k: ticks(t) for k, t in problem.options(o)} for o in problem.operations}
        return cls(
            problem=problem,
            cluster=cluster,
            unit_delta=unit_delta,
            transporter_delta=tdelta,
            transport_ticks=tt,
            p=p,
            release={o.id: ticks(o.release_s) for o in problem.operations},
            setup={k.id: ticks(k.setup_s) for k in problem.station_kinds},
            now=ticks(state.now_s),
            capacity=cap,
            concurrency=conc,
        )

    def tt(self, a: Cell | None, b: Cell) -> int:
        if a is None or a == b:
            return 0
        return self.transport_ticks[self.problem.cells_apart(a, b)]


# --------------------------------------------------------------------------- solution


@dataclass
class Station:
    """A station in a solution (ticks)."""

    kind: str
    cell: Cell
    setup: int
    dissolve: int
    frozen_id: str | None = None
    units: tuple[str, ...] = ()  # only known for frozen stations before realisation


@dataclass
class Solution:
    """A plan in ticks: what the engines exchange; `realise` turns it into a Schedule."""

    stations: list[Station]
    op_station: dict[str, int]
    op_start: dict[str, int]
    sequence: dict[str, list[str]]  # assembly -> its operations in execution order
    transport_start: dict[str, int]  # destination op -> transport start tick
    makespan: int = 0
    # set by the exact model: each unit's stations in order, each transport's transporter
    unit_seq: dict[str, list[int]] | None = None
    transporter_of: dict[str, str] | None = None

    def finish(self, inst: Instance) -> None:
        self.makespan = max(
            (self.op_start[o] + self.op_p(inst, o) for o in self.op_start), default=0
        )

    def op_p(self, inst: Instance, op: str) -> int:
        if op in inst.problem.frozen:
            f = inst.problem.frozen[op]
            return ticks(f.end_s) - ticks(f.start_s, up=False)
        return inst.p[op][self.stations[self.op_station[op]].kind]


# --------------------------------------------------------------------------- greedy


@dataclass
class _GStation:
    kind: str
    cell: Cell
    setup: int
    ready: int
    free_at: int
    accepts: bool = True
    dissolve: int | None = None  # set when dissolved
    frozen_id: str | None = None
    units: list[str] = field(default_factory=list)


def _pick_candidate(
    cands: list, window: int, remaining: dict[str, int], noise: float, rng: random.Random | None
) -> tuple:
    """Giffler-Thompson choice: among the candidates that can start before the earliest
    completion (plus `window`), the one whose assembly has the most work left (randomised by
    `noise` when an `rng` is given)."""
    t_star = min(b[0][0] for b, _ in cands) + window
    conflict = [(b, op) for b, op in cands if b[0][1] < t_star] or cands
    if noise and rng is not None:
        return max(conflict, key=lambda x: remaining[x[1].assembly] * (1 + noise * rng.random()))
    return max(conflict, key=lambda x: (remaining[x[1].assembly], -x[0][0][1]))


def _add_kept_stations(
    stations: list[_GStation],
    state: PlanningState,
    frozen: dict,
    inst: Instance,
    unit_type: dict[str, str],
) -> dict[str, int]:
    """Append the stations a state keeps (formed or forming) to `stations`, as the greedy
    schedulers see them; return each kept station's index by its id."""
    sid_of: dict[str, int] = {}
    for fs in state.stations.values():
        sid_of[fs.id] = len(stations)
        ops_end = [ticks(f.end_s) for f in frozen.values() if f.station == fs.id]
        free_at = max([ticks(fs.ready_s), inst.now, *ops_end])
        g = _GStation(
            fs.station_type,
            fs.cell,
            ticks(fs.setup_start_s, up=False),
            ticks(fs.ready_s),
            free_at,
            accepts=fs.accepts_new_work and fs.dissolve_s is None,
            frozen_id=fs.id,
            units=[u for u in fs.equipment if u in unit_type],
        )
        if fs.dissolve_s is not None:
            g.dissolve = ticks(fs.dissolve_s)
        elif not fs.accepts_new_work:
            g.dissolve = free_at
        stations.append(g)
    return sid_of


def greedy(
    inst: Instance,
    rng: random.Random | None = None,
    noise: float = 0.0,
    window: int = 0,
    penalty: float = 0.0,
) -> Solution | None:
    """Giffler-Thompson list scheduling with most-work-remaining priority.

    Forms a station when no standing one of a capable type is better, taking units from
    the free pool or dissolving the standing stations that free them earliest. The result
    respects the CP model's allowances, so it is a valid hint.
    """
    prob = inst.problem
    state = prob.state
    frozen = prob.frozen
    stations: list[_GStation] = []
    unit_type = {u.id: u.equipment_type for u in prob.units}
    unit_avail = {u.id: ticks(u.release_s) for u in prob.units}
    unit_holder: dict[str, int | None] = {u.id: None for u in prob.units}
    sid_of = _add_kept_stations(stations, state, frozen, inst, unit_type)
    for idx, g in enumerate(stations):
        for u in g.units:
            if g.dissolve is None:
                unit_holder[u] = idx
            else:
                unit_avail[u] = max(unit_avail[u], g.dissolve)
    cell_free = {c: 0 for c in inst.cluster}
    for g in stations:
        if g.dissolve is not None:
            cell_free[g.cell] = max(cell_free.get(g.cell, 0), g.dissolve)
    tr_avail = {t.id: ticks(t.release_s) for t in prob.transporters}
    tr_delta = inst.transporter_delta

    op_station: dict[str, int] = {}
    op_start: dict[str, int] = {}
    sequence: dict[str, list[str]] = {a.id: [] for a in prob.assemblies}
    transport_start: dict[str, int] = {}
    asm_free: dict[str, int] = {}
    asm_cell: dict[str, Cell | None] = {}
    done: set[str] = set()
    remaining: dict[str, int] = {}
    for a in prob.assemblies:
        fr = sorted((frozen[o] for o in a.operations if o in frozen), key=lambda f: f.start_s)
        for f in fr:
            op_station[f.id] = sid_of[f.station]
            op_start[f.id] = ticks(f.start_s, up=False)
            sequence[a.id].append(f.id)
            done.add(f.id)
        asm_free[a.id] = max(
            [inst.now, *(ticks(f.end_s) for f in fr)],
        )
        asm_cell[a.id] = stations[sid_of[fr[-1].station]].cell if fr else None
        remaining[a.id] = sum(
            min(inst.p[o].values()) for o in a.operations if o not in done and inst.p[o]
        )

    def arrival(asm: str, cell: Cell) -> tuple[int, int | None]:
        """Earliest time the assembly can be at `cell`, and the transport start used."""
        here = asm_cell[asm]
        if here is None or here == cell:
            return asm_free[asm], None
        if not tr_avail:
            return -1, None
        t_free = min(tr_avail.values()) + tr_delta
        ts = max(asm_free[asm], t_free)
        return ts + inst.tt(here, cell), ts

    def formation(kind_id: str) -> tuple[int, list[str], set[int]] | None:
        """Earliest arrival of all units for a new station of `kind_id` (before the cell)."""
        kind = prob.kind_by_id[kind_id]
        chosen: list[str] = []
        kills: set[int] = set()
        f = inst.now
        for e, n in kind.needs:
            cands = []
            for u, t in unit_type.items():
                if t != e:
                    continue
                h = unit_holder[u]
                if h is None:
                    cands.append((unit_avail[u], 0, u, None))
                else:
                    g = stations[h]
                    if g.frozen_id is not None and not g.accepts:
                        continue
                    cands.append((max(g.free_at, g.ready), 1, u, h))
            if len(cands) < n:
                return None
            cands.sort()
            for avail, _, u, h in cands[:n]:
                chosen.append(u)
                if h is not None:
                    kills.add(h)
                f = max(f, avail + inst.unit_delta[e])
        return f, chosen, kills

    def pick_cell(f: int, kills: set[int], near: Cell | None) -> tuple[Cell, int, set[int]] | None:
        alive_cells = {g.cell: i for i, g in enumerate(stations) if g.dissolve is None}
        best = None
        for c in inst.cluster:
            extra: set[int] = set()
            if c in alive_cells:
                i = alive_cells[c]
                if i not in kills:
                    continue
            t = max(f, cell_free.get(c, 0))
            for i in kills:
                if stations[i].cell == c:
                    t = max(t, max(stations[i].free_at, stations[i].ready))
            if not tr_avail and near is not None and c != near:
                continue
            dist = 0 if near is None else prob.cells_apart(near, c)
            key = (t, dist, prob.cells_apart(prob.resource_area, c))
            if best is None or key < best[0]:
                best = (key, c, t, extra)
        if best is None:
            # every cluster cell holds a standing station: dissolve the earliest free one
            cand = [
                (max(g.free_at, g.ready), i)
                for i, g in enumerate(stations)
                if g.dissolve is None and g.cell in inst.cluster and g.accepts
            ]
            if not cand:
                return None
            t, i = min(cand)
            return stations[i].cell, max(f, t), {i}
        return best[1], best[2], best[3]

    while True:
        ready_ops: list[Operation] = []
        for a in prob.assemblies:
            for o in a.operations:
                if o not in done and all(q in done for q in a.predecessors[o]):
                    ready_ops.append(prob.operation_by_id[o])
        if not ready_ops:
            break
        forms: dict[str, tuple[int, list[str], set[int]] | None] = {}
        cands = []
        for op in ready_ops:
            best = None
            for kind_id, p in inst.p[op.id].items():
                rel = inst.release[op.id]
                for i, g in enumerate(stations):
                    if g.kind != kind_id or g.dissolve is not None or not g.accepts:
                        continue
                    arr, ts = arrival(op.assembly, g.cell)
                    if arr < 0:
                        continue
                    est = max(rel, g.free_at, g.ready, arr)
                    key = (est + p, est)
                    if best is None or key < best[0]:
                        best = (key, ("old", i, ts))
                if kind_id not in forms:
                    forms[kind_id] = formation(kind_id)
                fm = forms[kind_id]
                if fm is None:
                    continue
                f, chosen, kills = fm
                pc = pick_cell(f, kills, asm_cell[op.assembly])
                if pc is None:
                    continue
                cell, f2, extra = pc
                arr, ts = arrival(op.assembly, cell)
                if arr < 0:
                    continue
                ready = f2 + inst.setup[kind_id]
                est = max(rel, ready, arr)
                key = (est + p + int(penalty * inst.setup[kind_id]), est)
                if best is None or key < best[0]:
                    best = (key, ("new", kind_id, cell, f2, chosen, kills | extra, ts))
            if best is not None:
                cands.append((best, op))
        if not cands:
            return None
        (best, op) = _pick_candidate(cands, window, remaining, noise, rng)
        (_, est), choice = best
        kind_p = None
        if choice[0] == "old":
            _, i, ts = choice
            g = stations[i]
        else:
            _, kind_id, cell, f2, chosen, kills, ts = choice
            for k in kills:
                gk = stations[k]
                gk.dissolve = max(gk.free_at, gk.ready)
                cell_free[gk.cell] = max(cell_free.get(gk.cell, 0), gk.dissolve)
                for u in gk.units:
                    unit_holder[u] = None
                    unit_avail[u] = gk.dissolve
            g = _GStation(kind_id, cell, f2, f2 + inst.setup[kind_id], f2 + inst.setup[kind_id])
            g.units = list(chosen)
            stations.append(g)
            i = len(stations) - 1
            for u in chosen:
                unit_holder[u] = i
        kind_p = inst.p[op.id][g.kind]
        # recompute the timing with the committed station (transporter may be the same)
        arr, ts = arrival(op.assembly, g.cell)
        est = max(inst.release[op.id], g.free_at, g.ready, arr)
        if ts is not None:
            tid = min(tr_avail, key=lambda t: tr_avail[t])
            tr_avail[tid] = ts + inst.tt(asm_cell[op.assembly], g.cell)
            transport_start[op.id] = ts
        op_station[op.id] = i
        op_start[op.id] = est
        g.free_at = est + kind_p
        asm_free[op.assembly] = est + kind_p
        asm_cell[op.assembly] = g.cell
        sequence[op.assembly].append(op.id)
        remaining[op.assembly] -= min(inst.p[op.id].values())
        done.add(op.id)
    out_st = []
    for g in stations:
        d = g.dissolve if g.dissolve is not None else max(g.free_at, g.ready)
        out_st.append(Station(g.kind, g.cell, g.setup, d, g.frozen_id, tuple(g.units)))
    sol = Solution(out_st, op_station, op_start, sequence, transport_start)
    sol.finish(inst)
    return sol


def greedy_exact(
    inst: Instance,
    rng: random.Random | None = None,
    noise: float = 0.0,
    cells: list[Cell] | None = None,
    window: int = 0,
    penalty: float = 0.0,
) -> Solution | None:
    """The list scheduler of `greedy` with exact travel instead of the allowances.

    Units and transporters are tracked with their positions: a new station's setup starts
    when the n-th soonest unit of each needed type can be at the chosen cell, and a
    transport when a transporter can reach the pick-up. The units and transporters it
    picks are recorded in the solution (`unit_seq`, `transporter_of`), so `realise`
    follows them and the schedule is valid as it stands (not a point of the allowance
    model, so it is an incumbent, not a hint).
    """
    prob = inst.problem
    state = prob.state
    frozen = prob.frozen
    cells = list(cells or inst.cluster)
    stations: list[_GStation] = []
    unit_type = {u.id: u.equipment_type for u in prob.units}
    unit_speed = {u.id: u.speed_m_s for u in prob.units}
    unit_avail = {u.id: ticks(u.release_s) for u in prob.units}
    unit_pos: dict[str, Cell] = {u.id: u.cell for u in prob.units}
    unit_holder: dict[str, int | None] = {u.id: None for u in prob.units}
    unit_seq: dict[str, list[int]] = {u.id: [] for u in prob.units}
    by_type: dict[str, list[str]] = {}
    for u in prob.units:
        by_type.setdefault(u.equipment_type, []).append(u.id)
    trip_cache: dict[tuple[str, Cell, Cell], int] = {}

    def trip(u: str, a: Cell, b: Cell) -> int:
        k = (u, a, b)
        if k not in trip_cache:
            trip_cache[k] = prob.travel_ticks(unit_speed[u], a, b)
        return trip_cache[k]

    sid_of = _add_kept_stations(stations, state, frozen, inst, unit_type)
    for idx, g in enumerate(stations):
        for u in g.units:
            unit_seq[u].append(idx)
            unit_pos[u] = g.cell
            if g.dissolve is None:
                unit_holder[u] = idx
            else:
                unit_avail[u] = max(unit_avail[u], g.dissolve)
    # units: their latest frozen station decides where they are
    cell_free = {c: 0 for c in cells}
    for g in stations:
        if g.dissolve is not None:
            cell_free[g.cell] = max(cell_free.get(g.cell, 0), g.dissolve)
    tr_avail = {t.id: ticks(t.release_s) for t in prob.transporters}
    tr_pos = {t.id: t.cell for t in prob.transporters}
    tr_speed = {t.id: t.speed_m_s for t in prob.transporters}
    if state.history is not None:
        for t in state.history.transports:
            if t.transporter in tr_pos and ticks(t.end_s) >= tr_avail[t.transporter]:
                tr_avail[t.transporter] = ticks(t.end_s)
                tr_pos[t.transporter] = tuple(t.to_cell)

    op_station: dict[str, int] = {}
    op_start: dict[str, int] = {}
    sequence: dict[str, list[str]] = {a.id: [] for a in prob.assemblies}
    transport_start: dict[str, int] = {}
    transporter_of: dict[str, str] = {}
    asm_free: dict[str, int] = {}
    asm_cell: dict[str, Cell | None] = {}
    done: set[str] = set()
    remaining: dict[str, int] = {}
    for a in prob.assemblies:
        fr = sorted((frozen[o] for o in a.operations if o in frozen), key=lambda f: f.start_s)
        for f in fr:
            op_station[f.id] = sid_of[f.station]
            op_start[f.id] = ticks(f.start_s, up=False)
            sequence[a.id].append(f.id)
            done.add(f.id)
        asm_free[a.id] = max([inst.now, *(ticks(f.end_s) for f in fr)])
        asm_cell[a.id] = stations[sid_of[fr[-1].station]].cell if fr else None
        remaining[a.id] = sum(
            min(inst.p[o].values()) for o in a.operations if o not in done and inst.p[o]
        )

    def arrival(asm: str, cell: Cell) -> tuple[int, int | None, str | None]:
        here = asm_cell[asm]
        if here is None or here == cell:
            return asm_free[asm], None, None
        if not tr_avail:
            return -1, None, None
        best = None
        for t in tr_avail:
            ts = max(asm_free[asm], tr_avail[t] + prob.travel_ticks(tr_speed[t], tr_pos[t], here))
            end = ts + prob.travel_ticks(tr_speed[t], here, cell)
            if best is None or (end, ts, t) < best:
                best = (end, ts, t)
        return best

    def formation(kind_id: str, c: Cell):
        """Earliest setup start at cell c, with the units and the stations to dissolve."""
        kind = prob.kind_by_id[kind_id]
        chosen: list[str] = []
        kills: set[int] = set()
        f = inst.now
        for e, n in kind.needs:
            cands = []
            for u in by_type.get(e, []):
                h = unit_holder[u]
                if h is None:
                    free = unit_avail[u]
                else:
                    g = stations[h]
                    if g.frozen_id is not None and not g.accepts:
                        continue
                    free = max(g.free_at, g.ready)
                cands.append((free + trip(u, unit_pos[u], c), h is not None, u, h))
            if len(cands) < n:
                return None
            cands.sort()
            for arr, _, u, h in cands[:n]:
                chosen.append(u)
                if h is not None:
                    kills.add(h)
                f = max(f, arr)
        return f, chosen, kills

    def cell_time(c: Cell, f: int, kills: set[int], alive_cells: dict[Cell, int]) -> int | None:
        if c in alive_cells and alive_cells[c] not in kills:
            return None
        t = max(f, cell_free.get(c, 0))
        for i in kills:
            if stations[i].cell == c:
                t = max(t, max(stations[i].free_at, stations[i].ready))
        return t

    while True:
        ready_ops: list[Operation] = []
        for a in prob.assemblies:
            for o in a.operations:
                if o not in done and all(q in done for q in a.predecessors[o]):
                    ready_ops.append(prob.operation_by_id[o])
        if not ready_ops:
            break
        alive_cells = {g.cell: i for i, g in enumerate(stations) if g.dissolve is None}
        forms: dict[tuple[str, Cell], tuple | None] = {}
        cands = []
        for op in ready_ops:
            best = None
            here = asm_cell[op.assembly]
            for kind_id, p in inst.p[op.id].items():
                rel = inst.release[op.id]
                for i, g in enumerate(stations):
                    if g.kind != kind_id or g.dissolve is not None or not g.accepts:
                        continue
                    arr, ts, tr = arrival(op.assembly, g.cell)
                    if arr < 0:
                        continue
                    est = max(rel, g.free_at, g.ready, arr)
                    key = (est + p, est)
                    if best is None or key < best[0]:
                        best = (key, ("old", i, ts, tr))
                for c in cells:
                    if not tr_avail and here is not None and c != here:
                        continue
                    fk = (kind_id, c)
                    if fk not in forms:
                        forms[fk] = formation(kind_id, c)
                    fm = forms[fk]
                    if fm is None:
                        continue
                    f, chosen, kills = fm
                    f2 = cell_time(c, f, kills, alive_cells)
                    if f2 is None:
                        continue
                    arr, ts, tr = arrival(op.assembly, c)
                    if arr < 0:
                        continue
                    est = max(rel, f2 + inst.setup[kind_id], arr)
                    key = (est + p + int(penalty * inst.setup[kind_id]), est)
                    if best is None or key < best[0]:
                        best = (key, ("new", kind_id, c, f2, chosen, kills, ts, tr))
            if best is not None:
                cands.append((best, op))
        if not cands:
            return None
        (best, op) = _pick_candidate(cands, window, remaining, noise, rng)
        choice = best[1]
        if choice[0] == "old":
            i = choice[1]
            g = stations[i]
        else:
            _, kind_id, cell, f2, chosen, kills, _, _ = choice
            for k in kills:
                gk = stations[k]
                gk.dissolve = max(gk.free_at, gk.ready)
                cell_free[gk.cell] = max(cell_free.get(gk.cell, 0), gk.dissolve)
                for u in gk.units:
                    unit_holder[u] = None
                    unit_avail[u] = gk.dissolve
            g = _GStation(kind_id, cell, f2, f2 + inst.setup[kind_id], f2 + inst.setup[kind_id])
            g.units = list(chosen)
            stations.append(g)
            i = len(stations) - 1
            for u in chosen:
                unit_holder[u] = i
                unit_pos[u] = cell
                unit_seq[u].append(i)
        arr, ts, tr = arrival(op.assembly, g.cell)
        est = max(inst.release[op.id], g.free_at, g.ready, arr)
        if ts is not None:
            here = asm_cell[op.assembly]
            tr_avail[tr] = ts + prob.travel_ticks(tr_speed[tr], here, g.cell)
            tr_pos[tr] = g.cell
            transport_start[op.id] = ts
            transporter_of[op.id] = tr
        kind_p = inst.p[op.id][g.kind]
        op_station[op.id] = i
        op_start[op.id] = est
        g.free_at = est + kind_p
        asm_free[op.assembly] = est + kind_p
        asm_cell[op.assembly] = g.cell
        sequence[op.assembly].append(op.id)
        remaining[op.assembly] -= min(inst.p[op.id].values())
        done.add(op.id)
    out_st = []
    for g in stations:
        d = g.dissolve if g.dissolve is not None else max(g.free_at, g.ready)
        out_st.append(Station(g.kind, g.cell, g.setup, d, g.frozen_id, tuple(g.units)))
    sol = Solution(out_st, op_station, op_start, sequence, transport_start)
    sol.unit_seq = unit_seq
    sol.transporter_of = transporter_of
    sol.finish(inst)
    return sol


def best_greedy(inst: Instance, tries: int = 12, seed: int = 0, budget_s: float = 2.0):
    """The deterministic greedy plus a few randomised priority variants; the best one."""
    t0 = time.monotonic()
    best = greedy(inst)
    rng = random.Random(seed)
    for _ in range(tries):
        if time.monotonic() - t0 > budget_s:
            break
        s = greedy(inst, rng, noise=0.3)
        if s is not None and (best is None or s.makespan < best.makespan):
            best = s
    return best


# --------------------------------------------------------------------------- slots


@dataclass
class Slot:
    index: int
    kind: str
    cells: tuple[Cell, ...]
    frozen_id: str | None = None


def candidate_kinds(inst: Instance, hint: Solution | None, top: int) -> dict[str, set[str]]:
    """Per open operation: its `top` fastest station types, plus the one the hint uses."""
    out: dict[str, set[str]] = {}
    for o in inst.problem.open_operations:
        ranked = sorted(inst.p[o.id], key=lambda k: (inst.p[o.id][k], k))
        keep = set(ranked[:top])
        if hint is not None and o.id in hint.op_station:
            keep.add(hint.stations[hint.op_station[o.id]].kind)
        out[o.id] = keep
    return out


def slot_pool(
    inst: Instance,
    hint: Solution | None,
    extra_per_kind: int = 1,
    kinds_for: dict[str, set[str]] | None = None,
) -> list[Slot]:
    """Candidate station instances: every standing/past station, then per station type as
    many as the hint uses plus `extra_per_kind` (bounded by how many could coexist)."""
    prob = inst.problem
    slots: list[Slot] = []
    for fs in prob.state.stations.values():
        slots.append(Slot(len(slots), fs.station_type, (fs.cell,), fs.id))
    used: dict[str, int] = {}
    if hint is not None:
        for s in hint.stations:
            if s.frozen_id is None:
                used[s.kind] = used.get(s.kind, 0) + 1
    demand: dict[str, int] = {}
    for o in prob.open_operations:
        for k in inst.p[o.id]:
            if kinds_for is None or k in kinds_for[o.id]:
                demand[k] = demand.get(k, 0) + 1
    for kind in prob.buildable_kinds:
        if kind.id not in demand:
            continue
        fit = min((inst.capacity.get(e, 0) // n for e, n in kind.needs), default=inst.concurrency)
        n = used.get(kind.id, 0) + extra_per_kind
        n = max(used.get(kind.id, 0), min(n, demand[kind.id], max(fit, 1) + 2))
        for _ in range(n):
            slots.append(Slot(len(slots), kind.id, tuple(inst.cluster)))
    return slots


def map_hint(inst: Instance, slots: list[Slot], sol: Solution) -> dict[int, int] | None:
    """Station index in `sol` -> slot index (same type, in order of setup)."""
    by_kind: dict[str, list[int]] = {}
    for s in slots:
        if s.frozen_id is None:
            by_kind.setdefault(s.kind, []).append(s.index)
    frozen_slot = {s.frozen_id: s.index for s in slots if s.frozen_id is not None}
    out: dict[int, int] = {}
    order = sorted(range(len(sol.stations)), key=lambda i: (sol.stations[i].setup, i))
    taken: dict[str, int] = {}
    for i in order:
        st = sol.stations[i]
        if st.frozen_id is not None:
            out[i] = frozen_slot[st.frozen_id]
            continue
        lst = by_kind.get(st.kind, [])
        j = taken.get(st.kind, 0)
        if j >= len(lst) or st.cell not in inst.cluster:
            return None
        out[i] = lst[j]
        taken[st.kind] = j + 1
    return out


# --------------------------------------------------------------------------- CP model


class _Callback(cp_model.CpSolverSolutionCallback):
    def __init__(self, tracker: ProgressTracker | None, offset_s: float = 0.0):
        super().__init__()
        self.tracker = tracker
        self.times: list[tuple[float, int]] = []
        self.offset_s = offset_s
        self.last_improvement: float | None = None

    def on_solution_callback(self) -> None:
        obj = int(self.ObjectiveValue())
        if not self.times or obj < self.times[-1][1]:
            self.last_improvement = time.monotonic()
        self.times.append((self.WallTime(), obj))
        if self.tracker is not None:
            self.tracker.solution(seconds(obj))


@dataclass
class CpResult:
    solution: Solution | None
    status: str  # OPTIMAL | FEASIBLE | INFEASIBLE | UNKNOWN | MODEL_INVALID
    bound: int
    wall_s: float
    solutions: list[tuple[float, int]]


class PlanningModel:
    """The CP-SAT interval model over a slot pool (see the module docstring)."""

    def __init__(
        self,
        inst: Instance,
        slots: list[Slot],
        horizon: int,
        exact_units: dict[str, list[int]] | None = None,
        exact: bool = False,
        kinds_for: dict[str, set[str]] | None = None,
    ):
        self.inst = inst
        # candidate station types per operation (None: every capable type)
        self.kinds_for = kinds_for
        self.slots = slots
        self.H = horizon
        self.exact_units = exact_units
        # exact: units and transporters are routed explicitly (pairwise travel), no
        # allowances; meant for small problems planned from scratch
        self.exact = exact
        if exact and (inst.problem.state.stations or inst.problem.frozen):
            raise ValueError("the exact model plans from scratch only")
        self.m = cp_model.CpModel()
        self._build()

    # ..................................................................... build
    def _build(self) -> None:
        inst, prob, m, H = self.inst, self.inst.problem, self.m, self.H
        frozen = prob.frozen
        fstations = prob.state.stations
        cells_all = sorted(
            set(inst.cluster)
            | {fs.cell for fs in fstations.values()}
            | {c for s in self.slots for c in s.cells}
        )
        self.frozen_setup: dict[int, int] = {}
        self.present: dict[int, cp_model.IntVar] = {}
        self.zcell: dict[tuple[int, Cell], cp_model.IntVar] = {}
        self.setup_v: dict[int, cp_model.IntVar] = {}
        self.dissolve_v: dict[int, cp_model.IntVar] = {}
        self.row: dict[int, cp_model.LinearExpr] = {}
        self.col: dict[int, cp_model.LinearExpr] = {}
        cell_intervals: dict[Cell, list] = {c: [] for c in cells_all}
        for s in self.slots:
            setup_t = inst.setup[s.kind]
            if s.frozen_id is not None:
                fs = fstations[s.frozen_id]
                pres = m.NewConstant(1)
                st_int = ticks(fs.setup_start_s, up=False)
                st = m.NewConstant(st_int)
                self.frozen_setup[s.index] = st_int
                if fs.dissolve_s is not None:
                    dis = m.NewConstant(ticks(fs.dissolve_s))
                else:
                    lo = max(
                        [inst.now, ticks(fs.ready_s)]
                        + [ticks(f.end_s) for f in frozen.values() if f.station == fs.id]
                    )
                    dis = m.NewIntVar(lo, max(lo, H), f"dis{s.index}")
                    if not fs.accepts_new_work:
                        m.Add(dis == lo)
                self.row[s.index] = fs.cell[0]
                self.col[s.index] = fs.cell[1]
                z = m.NewConstant(1)
                self.zcell[(s.index, fs.cell)] = z
                iv = m.NewIntervalVar(st_int, dis - st_int, dis, f"cell{s.index}")
                cell_intervals[fs.cell].append(iv)
            else:
                pres = m.NewBoolVar(f"p{s.index}")
                st = m.NewIntVar(inst.now, H, f"st{s.index}")
                dis = m.NewIntVar(inst.now, H, f"dis{s.index}")
                m.Add(dis >= st + setup_t).OnlyEnforceIf(pres)
                if self.exact_units is None and not self.exact:
                    lead = max(
                        (inst.unit_delta[e] for e, _ in prob.kind_by_id[s.kind].needs),
                        default=0,
                    )
                    m.Add(st >= inst.now + lead).OnlyEnforceIf(pres)
                m.Add(st == inst.now).OnlyEnforceIf(pres.Not())
                m.Add(dis == inst.now).OnlyEnforceIf(pres.Not())
                zs = []
                for c in s.cells:
                    z = m.NewBoolVar(f"z{s.index}_{c[0]}_{c[1]}")
                    self.zcell[(s.index, c)] = z
                    zs.append(z)
                    size = m.NewIntVar(0, H, "")
                    iv = m.NewOptionalIntervalVar(st, size, dis, z, f"cell{s.index}_{c}")
                    cell_intervals[c].append(iv)
                m.Add(sum(zs) == pres)
                self.row[s.index] = sum(self.zcell[(s.index, c)] * c[0] for c in s.cells)
                self.col[s.index] = sum(self.zcell[(s.index, c)] * c[1] for c in s.cells)
            self.present[s.index] = pres
            self.setup_v[s.index] = st
            self.dissolve_v[s.index] = dis
        for ivs in cell_intervals.values():
            if len(ivs) > 1:
                m.AddNoOverlap(ivs)
        # symmetry: slots of one type are used in order and set up in order
        by_kind: dict[str, list[Slot]] = {}
        for s in self.slots:
            if s.frozen_id is None:
                by_kind.setdefault(s.kind, []).append(s)
        for lst in by_kind.values():
            for a, b in itertools.pairwise(lst):
                m.AddImplication(self.present[b.index], self.present[a.index])
                m.Add(self.setup_v[a.index] <= self.setup_v[b.index]).OnlyEnforceIf(
                    self.present[b.index]
                )
        # ............................................................ equipment
        self.unit_lit: dict[tuple[int, str], cp_model.IntVar] = {}
        if self.exact:
            self._build_exact_units()
        elif self.exact_units is None:
            for e, capacity in inst.capacity.items():
                ivs, dem = [], []
                for s in self.slots:
                    if s.frozen_id is not None:
                        fs = fstations[s.frozen_id]
                        n = sum(
                            1
                            for u in fs.equipment
                            if u in prob.unit_by_id and prob.unit_by_id[u].equipment_type == e
                        )
                        if n == 0:
                            continue
                        st, dis = self.frozen_setup[s.index], self.dissolve_v[s.index]
                        ivs.append(m.NewIntervalVar(st, dis - st, dis, ""))
                        dem.append(n)
                        continue
                    need = dict(prob.kind_by_id[s.kind].needs).get(e, 0)
                    if need == 0:
                        continue
                    d = inst.unit_delta[e]
                    st, dis = self.setup_v[s.index], self.dissolve_v[s.index]
                    size = m.NewIntVar(0, H + d, "")
                    ivs.append(
                        m.NewOptionalIntervalVar(st - d, size, dis, self.present[s.index], "")
                    )
                    dem.append(need)
                bound_units = {
                    u for fs in fstations.values() if fs.dissolve_s is None for u in fs.equipment
                }
                for u in prob.units_of_type(e):
                    r = ticks(u.release_s)
                    if r > 0 and u.id not in bound_units:
                        ivs.append(m.NewIntervalVar(0, r, r, ""))
                        dem.append(1)
                if ivs and sum(dem) > capacity:
                    m.AddCumulative(ivs, dem, capacity)
        else:
            # exact travel: each unit's sequence of slots is fixed
            for u_id, seq in self.exact_units.items():
                u = prob.unit_by_id[u_id]
                prev_cell, prev_end = u.cell, ticks(u.release_s)
                prev_slot = None
                for si in seq:
                    s = self.slots[si]
                    st = self.setup_v[si]
                    if s.frozen_id is None:
                        # the slot's cell is fixed in this mode (one candidate)
                        (c,) = s.cells
                        tr = prob.travel_ticks(u.speed_m_s, prev_cell, c)
                        if prev_slot is None:
                            m.Add(st >= prev_end + tr)
                        else:
                            m.Add(st >= self.dissolve_v[prev_slot] + tr)
                        prev_cell = c
                    else:
                        prev_cell = fstations[s.frozen_id].cell
                    prev_slot = si
        # ............................................................ operations
        self.start: dict[str, cp_model.IntVar] = {}
        self.end: dict[str, cp_model.LinearExpr] = {}
        self.assign: dict[tuple[str, int], cp_model.IntVar] = {}
        self.op_row: dict[str, cp_model.IntVar] = {}
        self.op_col: dict[str, cp_model.IntVar] = {}
        slot_intervals: dict[int, list] = {s.index: [] for s in self.slots}
        slots_of_kind: dict[str, list[Slot]] = {}
        for s in self.slots:
            if s.frozen_id is None or (
                fstations[s.frozen_id].accepts_new_work
                and (fstations[s.frozen_id].dissolve_s is None)
            ):
                slots_of_kind.setdefault(s.kind, []).append(s)
        frozen_slot = {s.frozen_id: s.index for s in self.slots if s.frozen_id is not None}
        self.master: dict[str, cp_model.IntervalVar] = {}
        for op in prob.operations:
            if op.id in frozen:
                f = frozen[op.id]
                si = frozen_slot[f.station]
                a, b = ticks(f.start_s, up=False), ticks(f.end_s)
                stv = m.NewConstant(a)
                self.start[op.id] = stv
                self.end[op.id] = m.NewConstant(b)
                y = m.NewConstant(1)
                self.assign[(op.id, si)] = y
                iv = m.NewIntervalVar(stv, b - a, b, "")
                slot_intervals[si].append(iv)
                self.master[op.id] = iv
                self.op_row[op.id] = m.NewConstant(self.slots[si].cells[0][0])
                self.op_col[op.id] = m.NewConstant(self.slots[si].cells[0][1])
                continue
            rel = max(inst.release[op.id], inst.now)
            stv = m.NewIntVar(rel, H, f"s_{op.id}")
            self.start[op.id] = stv
            ys, durs = [], []
            r = m.NewIntVar(0, prob.rows - 1, "")
            c = m.NewIntVar(0, prob.cols - 1, "")
            self.op_row[op.id], self.op_col[op.id] = r, c
            for kind_id, p in inst.p[op.id].items():
                if self.kinds_for is not None and kind_id not in self.kinds_for[op.id]:
                    continue
                for s in slots_of_kind.get(kind_id, []):
                    y = m.NewBoolVar(f"y_{op.id}_{s.index}")
                    self.assign[(op.id, s.index)] = y
                    ys.append(y)
                    durs.append(p)
                    iv = m.NewOptionalFixedSizeIntervalVar(stv, p, y, "")
                    slot_intervals[s.index].append(iv)
                    m.AddImplication(y, self.present[s.index])
                    m.Add(stv >= self.setup_v[s.index] + inst.setup[kind_id]).OnlyEnforceIf(y)
                    m.Add(stv + p <= self.dissolve_v[s.index]).OnlyEnforceIf(y)
                    m.Add(r == self.row[s.index]).OnlyEnforceIf(y)
                    m.Add(c == self.col[s.index]).OnlyEnforceIf(y)
            m.AddExactlyOne(ys)
            lo, hi = min(durs), max(durs)
            dur = m.NewIntVar(lo, hi, "")
            m.Add(dur == sum(p * y for p, y in zip(durs, ys, strict=True)))
            endv = m.NewIntVar(rel + lo, H, f"e_{op.id}")
            m.Add(endv == stv + dur)
            self.end[op.id] = endv
            self.master[op.id] = m.NewIntervalVar(stv, dur, endv, "")
        for s in self.slots:
            ivs = slot_intervals[s.index]
            if len(ivs) > 1:
                m.AddNoOverlap(ivs)
            if s.frozen_id is None:
                ys = [y for (o, si), y in self.assign.items() if si == s.index]
                if ys:
                    m.Add(sum(ys) >= 1).OnlyEnforceIf(self.present[s.index])
                else:
                    m.Add(self.present[s.index] == 0)
        # ............................................................ assemblies
        self.arcs: dict[tuple[str, str, str], cp_model.IntVar] = {}
        tr_ivs, tr_dem = [], []
        self.tinfo: dict[str, tuple] = {}  # op -> (start, end, moved, pick-up row, col)
        self.tstart: dict[str, cp_model.IntVar] = {}
        self.moved: dict[str, cp_model.IntVar] = {}
        tdelta = inst.transporter_delta
        tt = inst.transport_ticks
        linear_tt = all(tt[d] == d * tt[1] for d in range(len(tt))) if len(tt) > 1 else True
        for a in prob.assemblies:
            ops = list(a.operations)
            m.AddNoOverlap([self.master[o] for o in ops])
            for x, y in a.precedence:
                m.Add(self.start[y] >= self.end[x])
            node = {o: i + 1 for i, o in enumerate(ops)}
            arcs = []
            incoming: dict[str, list[tuple[str | None, cp_model.IntVar]]] = {o: [] for o in ops}
            for o in ops:
                if a.may_be_first(o):
                    lit = m.NewBoolVar("")
                    arcs.append((0, node[o], lit))
                    incoming[o].append((None, lit))
                    self.arcs[(a.id, "", o)] = lit
                if a.may_be_last(o):
                    lit = m.NewBoolVar("")
                    arcs.append((node[o], 0, lit))
                    self.arcs[(a.id, o, "")] = lit
            for x in ops:
                for y in ops:
                    if a.may_follow_directly(x, y):
                        lit = m.NewBoolVar("")
                        arcs.append((node[x], node[y], lit))
                        incoming[y].append((x, lit))
                        self.arcs[(a.id, x, y)] = lit
            m.AddCircuit(arcs)
            for y in ops:
                if y in frozen:
                    for x, lit in incoming[y]:
                        if x is not None:
                            m.Add(self.start[y] >= self.end[x]).OnlyEnforceIf(lit)
                    continue
                dmax = prob.rows + prob.cols
                dist = m.NewIntVar(0, dmax, "")
                for x, lit in incoming[y]:
                    if x is None:
                        m.Add(dist == 0).OnlyEnforceIf(lit)
                        continue
                    dr = m.NewIntVar(0, prob.rows, "")
                    dc = m.NewIntVar(0, prob.cols, "")
                    m.AddAbsEquality(dr, self.op_row[x] - self.op_row[y])
                    m.AddAbsEquality(dc, self.op_col[x] - self.op_col[y])
                    m.Add(dist == dr + dc).OnlyEnforceIf(lit)
                    m.Add(self.start[y] >= self.end[x]).OnlyEnforceIf(lit)
                if not prob.transporters:
                    m.Add(dist == 0)
                    continue
                moved = m.NewBoolVar("")
                m.Add(dist >= 1).OnlyEnforceIf(moved)
                m.Add(dist == 0).OnlyEnforceIf(moved.Not())
                if linear_tt:
                    tdur = dist * tt[1]
                else:
                    tdur = m.NewIntVar(0, max(tt), "")
                    m.AddElement(dist, tt, tdur)
                ts = m.NewIntVar(0, H, f"ts_{y}")
                for x, lit in incoming[y]:
                    if x is not None:
                        m.Add(ts >= self.end[x]).OnlyEnforceIf(lit)
                m.Add(ts + tdur <= self.start[y])
                if self.exact:
                    prow = m.NewIntVar(0, prob.rows - 1, "")
                    pcol = m.NewIntVar(0, prob.cols - 1, "")
                    for x, lit in incoming[y]:
                        if x is not None:
                            m.Add(prow == self.op_row[x]).OnlyEnforceIf(lit)
                            m.Add(pcol == self.op_col[x]).OnlyEnforceIf(lit)
                    tend_x = m.NewIntVar(0, H, "")
                    m.Add(tend_x == ts + tdur)
                    self.tinfo[y] = (ts, tend_x, moved, prow, pcol)
                    self.tstart[y] = ts
                    self.moved[y] = moved
                    continue
                size = m.NewIntVar(0, H, "")
                m.Add(size == tdur + tdelta)
                tend = m.NewIntVar(0, H, "")
                m.Add(tend == ts + tdur)
                tr_ivs.append(m.NewOptionalIntervalVar(ts - tdelta, size, tend, moved, ""))
                tr_dem.append(1)
                self.tstart[y] = ts
                self.moved[y] = moved
        if self.exact:
            self._build_exact_transporters()
            tr_ivs = []
        for t in prob.transporters:
            r = ticks(t.release_s)
            if r > 0 and not self.exact:
                tr_ivs.append(m.NewIntervalVar(0, r, r, ""))
                tr_dem.append(1)
        if tr_ivs and len(tr_ivs) > len(prob.transporters):
            m.AddCumulative(tr_ivs, tr_dem, len(prob.transporters))
        # ............................................................ objective
        lb = max([inst.now] + [ticks(f.end_s) for f in frozen.values()])
        self.makespan = m.NewIntVar(lb, H, "makespan")
        for o in prob.operations:
            m.Add(self.makespan >= self.end[o.id])
        m.Minimize(self.makespan)

    # ..................................................................... exact routing
    def _travel_table(self, speed_m_s: float) -> list[int]:
        prob = self.inst.problem
        return [ticks(d * prob.cell_size_m / speed_m_s) for d in range(prob.rows + prob.cols + 1)]

    def _distance(self, r1, c1, r2, c2) -> cp_model.IntVar:
        """Manhattan cell distance of two (row, col) expressions, as a variable."""
        m, prob = self.m, self.inst.problem
        dr = m.NewIntVar(0, prob.rows, "")
        dc = m.NewIntVar(0, prob.cols, "")
        m.AddAbsEquality(dr, r1 - r2)
        m.AddAbsEquality(dc, c1 - c2)
        d = m.NewIntVar(0, prob.rows + prob.cols, "")
        m.Add(d == dr + dc)
        return d

    def _timed(self, dist: cp_model.IntVar, table: list[int]) -> cp_model.LinearExprT:
        if all(table[d] == d * table[1] for d in range(len(table))) if len(table) > 1 else True:
            return dist * (table[1] if len(table) > 1 else 0)
        t = self.m.NewIntVar(0, max(table), "")
        self.m.AddElement(dist, table, t)
        return t

    def _build_exact_units(self) -> None:
        """Each slot picks its units; a unit used by two slots travels between their cells.

        `u[s,j]` puts unit j in slot s (exactly the type's counts). A unit's first station
        starts no earlier than its release plus the trip from its start cell; two slots
        sharing a unit are ordered, the later one setting up no earlier than the earlier
        one dissolves plus the trip between their cells. Constraining every pair (not only
        consecutive stations) is exact: Manhattan trips obey the triangle inequality (and
        ceil(a + b) <= ceil(a) + ceil(b)).
        """
        m, prob = self.m, self.inst.problem
        new = [s for s in self.slots if s.frozen_id is None]
        needs = {s.index: dict(prob.kind_by_id[s.kind].needs) for s in new}
        for s in new:
            pres, st = self.present[s.index], self.setup_v[s.index]
            for e, n in needs[s.index].items():
                lits = []
                for u in prob.units_of_type(e):
                    lit = m.NewBoolVar(f"u{s.index}_{u.id}")
                    self.unit_lit[(s.index, u.id)] = lit
                    lits.append(lit)
                    trip = sum(
                        self.zcell[(s.index, c)] * prob.travel_ticks(u.speed_m_s, u.cell, c)
                        for c in s.cells
                    )
                    m.Add(st >= ticks(u.release_s) + trip).OnlyEnforceIf(lit)
                m.Add(sum(lits) == n * pres)
        tables: dict[float, list[int]] = {}
        for a, b in itertools.combinations(new, 2):
            shared = set(needs[a.index]) & set(needs[b.index])
            if not shared:
                continue
            d = self._distance(self.row[a.index], self.col[a.index], self.row[b.index],
                               self.col[b.index])  # fmt: skip
            first = m.NewBoolVar("")  # a before b
            timed: dict[float, cp_model.LinearExprT] = {}
            for e in sorted(shared):
                for u in prob.units_of_type(e):
                    v = u.speed_m_s
                    if v not in timed:
                        tables.setdefault(v, self._travel_table(v))
                        timed[v] = self._timed(d, tables[v])
                    la, lb = self.unit_lit[(a.index, u.id)], self.unit_lit[(b.index, u.id)]
                    sa, sb = self.setup_v[a.index], self.setup_v[b.index]
                    da, db = self.dissolve_v[a.index], self.dissolve_v[b.index]
                    m.Add(sb >= da + timed[v]).OnlyEnforceIf([la, lb, first])
                    m.Add(sa >= db + timed[v]).OnlyEnforceIf([la, lb, first.Not()])

    def _build_exact_transporters(self) -> None:
        """Each transport picks a transporter; two on one transporter are ordered with the
        empty trip from the first drop-off to the second pick-up (first trips from the
        transporter's start cell). Trips at the slowest transporter's speed."""
        m, prob, inst = self.m, self.inst.problem, self.inst
        trs = list(prob.transporters)
        if not trs or not self.tinfo:
            return
        table = inst.transport_ticks
        self.tr_lit: dict[tuple[str, str], cp_model.IntVar] = {}
        ys = sorted(self.tinfo)
        for y in ys:
            ts, _, moved, prow, pcol = self.tinfo[y]
            if len(trs) == 1:
                self.tr_lit[(y, trs[0].id)] = moved
            else:
                lits = [m.NewBoolVar(f"q_{y}_{t.id}") for t in trs]
                for t, lit in zip(trs, lits, strict=True):
                    self.tr_lit[(y, t.id)] = lit
                m.Add(sum(lits) == moved)
            for t in trs:
                d0 = self._distance(prow, pcol, t.cell[0], t.cell[1])
                m.Add(ts >= ticks(t.release_s) + self._timed(d0, table)).OnlyEnforceIf(
                    self.tr_lit[(y, t.id)]
                )
        for y1, y2 in itertools.combinations(ys, 2):
            ts1, te1, _, pr1, pc1 = self.tinfo[y1]
            ts2, te2, _, pr2, pc2 = self.tinfo[y2]
            e12 = self._timed(self._distance(self.op_row[y1], self.op_col[y1], pr2, pc2), table)
            e21 = self._timed(self._distance(self.op_row[y2], self.op_col[y2], pr1, pc1), table)
            first = m.NewBoolVar("")
            for t in trs:
                l1, l2 = self.tr_lit[(y1, t.id)], self.tr_lit[(y2, t.id)]
                m.Add(ts2 >= te1 + e12).OnlyEnforceIf([l1, l2, first])
                m.Add(ts1 >= te2 + e21).OnlyEnforceIf([l1, l2, first.Not()])

    # ..................................................................... hint
    def add_hint(
        self,
        sol: Solution,
        mapping: dict[int, int],
        unit_seq: dict[str, list[int]] | None = None,
        transporter_of: dict[str, str] | None = None,
    ) -> None:
        m, prob, inst = self.m, self.inst.problem, self.inst
        del m
        self._hinted: set[int] = set()
        used = {mapping[i]: st for i, st in enumerate(sol.stations)}
        if self.unit_lit and unit_seq is not None:
            on = {(mapping[i], u) for u, seq in unit_seq.items() for i in seq}
            for k, lit in self.unit_lit.items():
                self._hint(lit, 1 if k in on else 0)
        if getattr(self, "tr_lit", None) and transporter_of is not None:
            for (y, t), lit in self.tr_lit.items():
                self._hint(lit, 1 if transporter_of.get(y) == t else 0)
        for s in self.slots:
            if s.frozen_id is not None:
                if s.index in used and not isinstance(self.dissolve_v[s.index], int):
                    self._hint(self.dissolve_v[s.index], used[s.index].dissolve)
                continue
            st = used.get(s.index)
            self._hint(self.present[s.index], 1 if st else 0)
            self._hint(self.setup_v[s.index], st.setup if st else inst.now)
            self._hint(self.dissolve_v[s.index], st.dissolve if st else inst.now)
            for c in s.cells:
                self._hint(self.zcell[(s.index, c)], 1 if st and st.cell == c else 0)
        for op in prob.operations:
            if op.id in prob.frozen:
                continue
            si = mapping[sol.op_station[op.id]]
            for (o, sj), y in self.assign.items():
                if o == op.id:
                    self._hint(y, 1 if sj == si else 0)
            self._hint(self.start[op.id], sol.op_start[op.id])
            self._hint(self.end[op.id], sol.op_start[op.id] + sol.op_p(inst, op.id))
            cell = sol.stations[sol.op_station[op.id]].cell
            self._hint(self.op_row[op.id], cell[0])
            self._hint(self.op_col[op.id], cell[1])
        for a in prob.assemblies:
            seq = sol.sequence[a.id]
            pairs = {("", seq[0]), (seq[-1], "")} | set(itertools.pairwise(seq))
            for (aid, x, y), lit in self.arcs.items():
                if aid == a.id:
                    self._hint(lit, 1 if (x, y) in pairs else 0)
            for y in seq:
                if y in self.moved:
                    mv = y in sol.transport_start
                    self._hint(self.moved[y], 1 if mv else 0)
                    if mv:
                        self._hint(self.tstart[y], sol.transport_start[y])
        self._hint(self.makespan, sol.makespan)

    def _hint(self, var, value: int) -> None:
        if not isinstance(var, cp_model.IntVar):
            return
        idx = var.Index()
        if idx < 0 or idx in self._hinted:
            return
        dom = list(self.m.Proto().variables[idx].domain)
        if len(dom) == 2 and dom[0] == dom[1]:
            return
        self._hinted.add(idx)
        self.m.AddHint(var, int(value))

    # ..................................................................... solve
    def solve(
        self,
        time_limit_s: float,
        threads: int,
        tracker: ProgressTracker | None = None,
        log: bool = False,
        seed: int = 0,
        params: dict | None = None,
        stall_s: float | None = None,
    ) -> CpResult:
        solver = cp_model.CpSolver()
        solver.parameters.max_time_in_seconds = max(0.1, time_limit_s)
        solver.parameters.num_workers = threads
        solver.parameters.random_seed = seed
        solver.parameters.log_search_progress = log
        for k, v in (SOLVER_PARAMS | (params or {})).items():
            if isinstance(v, list):
                getattr(solver.parameters, k).extend(v)
            else:
                setattr(solver.parameters, k, v)
        if tracker is not None and BOUND_CALLBACK:
            solver.best_bound_callback = lambda b: tracker.bound(seconds(math.ceil(b)))
        cb = _Callback(tracker)
        t0 = time.monotonic()
        watch = None
        if stall_s is not None:
            # stop when no better solution came for `stall_s` seconds
            done = threading.Event()

            def watchdog() -> None:
                while not done.wait(0.25):
                    last = cb.last_improvement
                    idle = time.monotonic() - (last or t0)
                    if idle > (stall_s if last is not None else 2 * stall_s):
                        solver.StopSearch()
                        return

            watch = threading.Thread(target=watchdog, daemon=True)
            watch.start()
        status = solver.Solve(self.m, cb)
        if watch is not None:
            done.set()
            watch.join()
        wall = time.monotonic() - t0
        name = solver.StatusName(status)
        if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            return CpResult(None, name, 0, wall, cb.times)
        return CpResult(
            self.extract(solver), name, math.ceil(solver.BestObjectiveBound()), wall, cb.times
        )

    def extract(self, solver: cp_model.CpSolver) -> Solution:
        prob, inst = self.inst.problem, self.inst
        index_of: dict[int, int] = {}
        stations: list[Station] = []
        for s in self.slots:
            if not solver.Value(self.present[s.index]):
                continue
            cell = next(c for c in s.cells if solver.Value(self.zcell[(s.index, c)]))
            index_of[s.index] = len(stations)
            stations.append(
                Station(
                    s.kind,
                    cell,
                    solver.Value(self.setup_v[s.index]),
                    solver.Value(self.dissolve_v[s.index]),
                    s.frozen_id,
                )
            )
        op_station, op_start = {}, {}
        for (o, si), y in self.assign.items():
            if solver.Value(y):
                op_station[o] = index_of[si]
        for o in self.start:
            op_start[o] = solver.Value(self.start[o])
        sequence = {}
        for a in prob.assemblies:
            sequence[a.id] = sorted(a.operations, key=lambda o: (op_start[o], o))
            # zero-length operations: follow the circuit to break start-time ties exactly
            succ = {}
            for (aid, x, y), lit in self.arcs.items():
                if aid == a.id and solver.Value(lit):
                    succ[x] = y
            seq, cur = [], succ.get("")
            while cur:
                seq.append(cur)
                cur = succ.get(cur)
            if len(seq) == len(a.operations):
                sequence[a.id] = seq
        transport_start = {
            y: solver.Value(ts) for y, ts in self.tstart.items() if solver.Value(self.moved[y])
        }
        sol = Solution(stations, op_station, op_start, sequence, transport_start)
        if self.exact:
            useq: dict[str, list[int]] = {u.id: [] for u in prob.units}
            for (si, u), lit in self.unit_lit.items():
                if solver.Value(lit):
                    useq[u].append(index_of[si])
            for u in useq:
                useq[u].sort(key=lambda i: (stations[i].setup, i))
            sol.unit_seq = useq
            sol.transporter_of = {
                y: t
                for (y, t), lit in getattr(self, "tr_lit", {}).items()
                if y in transport_start and solver.Value(lit)
            }
        sol.finish(inst)
        return sol


# --------------------------------------------------------------------------- realise


@dataclass
class Realised:
    schedule: Schedule
    unit_sequences: dict[str, list[int]]  # unit -> station indices in the solution
    transporter_of: dict[str, str] = field(default_factory=dict)  # destination op -> id


def realise(
    inst: Instance,
    sol: Solution,
    status: str = "feasible",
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
            op_end[o] = seconds(sol.op_start[o]) + prob.operation_by_id[o].time_on(
                sol.stations[i].kind
            )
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
    taken = {fs for fs in fstations}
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
        if st.frozen_id is not None:
            fs = fstations[st.frozen_id]
            setup_s, ready_s = fs.setup_start_s, fs.ready_s
        else:
            setup_s = seconds(st.setup)
            ready_s = setup_s + kind.setup_s
        planned_st.append(
            PlannedStation(
                ids[i], st.kind, st.cell, list(station_units[i]), setup_s, ready_s, dissolve_s[i]
            )
        )
    for mv in moves:
        mv.station = ids[int(mv.station[1:])]
    if state.history is not None:
        moves = [*state.history.equipment_moves, *moves]
    # ----- operations
    planned_ops = []
    for o in prob.operations:
        i = sol.op_station[o.id]
        start = prob.frozen[o.id].start_s if o.id in prob.frozen else seconds(sol.op_start[o.id])
        planned_ops.append(
            PlannedOperation(
                o.id, o.assembly, o.order, o.operation_type, ids[i], start, op_end[o.id]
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
            if tr_free[t] + prob.travel_s(tr_speed[t], tr_pos[t], cx) <= start + 1e-9
        ]
        if given is not None and y in given:
            free = [t for t in free if t == given[y]]
        if not free:
            raise RuntimeError(f"no free transporter for {asm} at {start} s")
        t = min(free, key=lambda t: (prob.cells_apart(tr_pos[t], cx), tr_free[t], t))
        used_by[y] = t
        end = start + prob.travel_s(tr_speed[t], cx, cy)
        transports.append(PlannedTransport(asm, t, cx, cy, start, end))
        tr_pos[t] = cy
        tr_free[t] = end
    makespan = max((op.end_s for op in planned_ops), default=0.0)
    sched = Schedule(
        case=prob.name,
        status=status,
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


def _colour_units(inst: Instance, sol: Solution, dissolve_s: dict[int, float]):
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
                and unit_free[u] + prob.travel_s(unit_speed[u], unit_pos[u], st.cell)
                <= setup_s + 1e-9
            ]
            if len(cands) < n:
                raise RuntimeError(f"no free {e} unit for a {st.kind} station at {setup_s} s")
            cands.sort(key=lambda u: (prob.cells_apart(unit_pos[u], st.cell), unit_free[u], u))
            chosen.extend(cands[:n])
        for u in chosen:
            travel = prob.travel_s(unit_speed[u], unit_pos[u], st.cell)
            start = setup_s - travel
            moves.append(PlannedMove(u, f"#{i}", unit_pos[u], st.cell, start, setup_s))
            unit_pos[u] = st.cell
            unit_free[u] = dissolve_s[i]
            unit_seq[u].append(i)
        station_units[i] = chosen
    return station_units, moves, unit_seq


def _follow_units(
    inst: Instance, sol: Solution, dissolve_s: dict[int, float], seqs: dict[str, list[int]]
):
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
                travel = prob.travel_s(u.speed_m_s, pos, st.cell)
                if setup_s - travel < free - 1e-9:
                    raise RuntimeError(f"{u_id} cannot reach station #{i} in time")
                moves.append(PlannedMove(u_id, f"#{i}", pos, st.cell, setup_s - travel, setup_s))
                station_units[i].append(u_id)
            pos, free = st.cell, dissolve_s[i]
    return station_units, moves


def fstations_ready(fstations, st: Station) -> float:
    if st.frozen_id is None:
        return 0.0
    return fstations[st.frozen_id].ready_s


# --------------------------------------------------------------------------- driver


@dataclass
class SearchResult:
    solution: Solution | None
    schedule: Schedule | None
    bound_ticks: int
    status: str  # optimal | feasible | timeout | infeasible
    first_solution_s: float | None
    best_solution_s: float | None
    log: list[str] = field(default_factory=list)


def search(
    problem: PlanningProblem,
    *,
    time_limit_s: float,
    threads: int = 2,
    tracker: ProgressTracker | None = None,
    seed: int = 0,
    log: bool = False,
    tighten_share: float = 0.35,
    grasp_share: float = 0.25,
    mode: str = "mono",
    after_first=None,
    candidates: int | None = None,
) -> SearchResult:
    """Greedy (first plan), randomised greedy restarts, CP-SAT over the slot pool (LNS or
    monolithic), exact-travel tightening of the best plan."""
    tracker = tracker or ProgressTracker()
    t0 = time.monotonic()
    notes: list[str] = []
    inst = Instance.build(problem)
    tracker.set_phase("greedy")
    hint = greedy(inst)
    if hint is None:
        hint = best_greedy(inst, seed=seed, budget_s=min(2.0, 0.04 * time_limit_s + 0.2))
    if hint is None:
        return SearchResult(None, None, 0, "infeasible", None, None, ["greedy found no plan"])
    real0 = realise(inst, hint)
    best, best_sched = hint, real0.schedule
    tracker.solution(best_sched.makespan_s, "greedy")
    notes.append(f"greedy makespan {best_sched.makespan_s:.1f} s")
    if after_first is not None:
        after_first()  # e.g. the lower bounds, once a first schedule is in hand
    if is_small(problem):
        return exact_search(
            inst, hint, real0, t0 + time_limit_s, threads, tracker, seed, notes, log=log
        )
    # randomised restarts of both list schedulers (allowance: the CP hint; exact: plans)
    tracker.set_phase("restarts")
    rng = random.Random(seed)
    # at least a tenth of the time even when the bounds took a while
    grasp_end = min(
        t0 + 0.5 * time_limit_s,
        max(t0 + time_limit_s * grasp_share, time.monotonic() + 0.1 * time_limit_s),
    )
    hint, pool, runs = grasp(inst, hint, rng, grasp_end, tracker)
    for sol in pool:
        sched = realise(inst, sol).schedule
        if sched.makespan_s < best_sched.makespan_s - 1e-9:
            best, best_sched = sol, sched
    notes.append(f"restarts: {runs} runs, best {best_sched.makespan_s:.1f} s")
    open_ops = problem.open_operations
    avg_options = sum(len(inst.p[o.id]) for o in open_ops) / max(1, len(open_ops))
    if candidates is None:
        candidates = CANDIDATES if avg_options > CANDIDATES_ABOVE else 0
    kinds_for = candidate_kinds(inst, hint, candidates) if candidates else None
    if kinds_for is not None:
        notes.append(f"candidate station types per operation: best {candidates}")
    slots = slot_pool(inst, hint, kinds_for=kinds_for)
    mapping = map_hint(inst, slots, hint)
    model = PlanningModel(inst, slots, horizon=hint.makespan, kinds_for=kinds_for)
    tracker.set_phase("search")
    deadline = t0 + time_limit_s * (1.0 - tighten_share)
    optimal = False
    if mode == "lns" and mapping is not None:
        sol, stats = lns(model, hint, mapping, deadline, threads, tracker, seed)
        notes.append(f"lns: {stats}")
    else:
        if mapping is not None:
            model.add_hint(hint, mapping)
        res = model.solve(
            deadline - time.monotonic(),
            threads,
            tracker,
            log=log,
            seed=seed,
            stall_s=max(4.0, STALL_SHARE * time_limit_s),
        )
        notes.append(f"cp-sat {res.status} in {res.wall_s:.1f} s, {len(slots)} slots")
        sol = res.solution
        optimal = res.status == "OPTIMAL"
        if not optimal and time.monotonic() < deadline - 0.5:
            # the CP search stalled: spend the rest of its share on more restarts
            _, more, runs2 = grasp(inst, hint, rng, deadline, tracker)
            ex = [_better(inst, _at(pool, 1), _at(more, 1))]
            pool = [_better(inst, pool[0], more[0]), *[x for x in ex if x is not None]]
            notes.append(f"cp-sat stalled; {runs2} more restarts")
            for cand in pool:
                sched = realise(inst, cand).schedule
                if sched.makespan_s < best_sched.makespan_s - 1e-9:
                    best, best_sched = cand, sched
    if sol is not None:
        r = realise(inst, sol)
        if r.schedule.makespan_s <= best_sched.makespan_s + 1e-9:
            best, best_sched = sol, r.schedule
    # exact travel: fix unit sequences and cells, re-optimise timing and assignment, for
    # the CP plan (the most slack in its allowances) and the best exact-greedy plan
    tracker.set_phase("exact-travel")
    todo = [sol if sol is not None else hint] + [x for x in pool[1:] if x is not None]
    for n, cand in enumerate(todo):
        remaining = time_limit_s - (time.monotonic() - t0)
        share = remaining * (0.6 if n == 0 and len(todo) > 1 else 1.0)
        if share < 0.3:
            break
        better = tighten(inst, cand, share, threads, tracker, seed)
        if better is not None:
            sol2, sched2 = better
            if sched2.makespan_s < best_sched.makespan_s - 1e-9:
                notes.append(
                    f"exact travel: {best_sched.makespan_s:.1f} -> {sched2.makespan_s:.1f} s"
                )
                best, best_sched = sol2, sched2
    tracker.solution(best_sched.makespan_s)
    return SearchResult(
        best,
        best_sched,
        0,
        "feasible",
        tracker.first_solution_s,
        tracker.best_solution_s,
        notes + ([] if not optimal else ["restricted model solved to optimality"]),
    )


def grasp(
    inst: Instance,
    hint: Solution,
    rng: random.Random,
    deadline: float,
    tracker: ProgressTracker | None = None,
) -> tuple[Solution, list[Solution], int]:
    """Randomised restarts of the list schedulers until `deadline`.

    Each run draws a priority noise, a conflict window (how much later than the earliest
    finish an operation may still be preferred for its assembly's remaining work) and a
    formation penalty. Returns the best allowance plan (the CP hint: a point of the
    allowance model), the best plans of both schedulers, and the number of runs.
    """
    p_min = [min(v.values()) for v in inst.p.values() if v]
    avg = sum(p_min) / max(1, len(p_min))
    best_allow, best_exact = hint, None
    runs = 0
    while time.monotonic() < deadline:
        runs += 1
        kw = {
            "noise": rng.choice((0.1, 0.3, 0.6)),
            "window": int(rng.choice((0.0, 0.0, 0.5, 1.0, 2.0)) * avg),
            "penalty": rng.choice((0.0, 0.0, 0.5, 1.0)),
        }
        if runs % 3 == 0:
            s = greedy_exact(inst, rng, **kw)
            if s is not None and (best_exact is None or s.makespan < best_exact.makespan):
                best_exact = s
                if tracker is not None:
                    tracker.solution(seconds(s.makespan))
        else:
            s = greedy(inst, rng, **kw)
            if s is not None and s.makespan < best_allow.makespan:
                best_allow = s
                if tracker is not None:
                    tracker.solution(seconds(s.makespan))
    pool = [best_allow] + ([best_exact] if best_exact is not None else [])
    return best_allow, pool, runs


STALL_SHARE = 0.12  # the CP phase stops after this share of the limit without progress


def _at(xs: list, i: int):
    return xs[i] if i < len(xs) else None


def _better(inst: Instance, a: Solution | None, b: Solution | None) -> Solution | None:
    if a is None or b is None:
        return a or b
    return a if a.makespan <= b.makespan else b


CANDIDATES = 3  # station types per operation in the CP model of flexible cases...
CANDIDATES_ABOVE = 8.0  # ...when operations have more options than this on average
EXACT_MAX_OPS = 10  # the exact model (all cells, explicit routing) up to this size...
EXACT_MAX_SLOTS = 32  # ...and this many slots (one per operation and capable type)


def is_small(problem: PlanningProblem) -> bool:
    """Small enough for the exact model: few operations, planned from scratch."""
    st = problem.state
    slots = sum(len(problem.options(o)) for o in problem.open_operations)
    return (
        0 < len(problem.open_operations) <= EXACT_MAX_OPS
        and slots <= EXACT_MAX_SLOTS
        and not st.operations
        and not st.stations
        and bool(problem.allowed_cells)
    )


def exact_slot_pool(inst: Instance) -> list[Slot]:
    """One slot per operation a station type can do (never fewer than an optimum needs:
    a station holds at least one operation), each with every allowed cell."""
    prob = inst.problem
    demand: dict[str, int] = {}
    for o in prob.open_operations:
        for k in inst.p[o.id]:
            demand[k] = demand.get(k, 0) + 1
    slots: list[Slot] = []
    for kind in prob.buildable_kinds:
        for _ in range(demand.get(kind.id, 0)):
            slots.append(Slot(len(slots), kind.id, tuple(prob.allowed_cells)))
    return slots


def exact_in_ticks(inst: Instance) -> bool:
    """Are all durations whole ticks (so the exact model's bound bounds the problem)?"""
    prob = inst.problem

    def whole(x: float) -> bool:
        return abs(x * TICKS_PER_S - round(x * TICKS_PER_S)) < 1e-6

    times = [t for o in prob.operations for _, t in o.options]
    times += [k.setup_s for k in prob.station_kinds] + [o.release_s for o in prob.operations]
    times += [u.release_s for u in (*prob.units, *prob.transporters)]
    dmax = prob.rows + prob.cols
    for v in {u.speed_m_s for u in (*prob.units, *prob.transporters)}:
        times += [d * prob.cell_size_m / v for d in range(dmax + 1)]
    if len({t.speed_m_s for t in prob.transporters}) > 1:
        return False
    return all(whole(t) for t in times)


def exact_search(
    inst: Instance,
    hint: Solution,
    real0: Realised,
    deadline: float,
    threads: int,
    tracker: ProgressTracker,
    seed: int,
    notes: list[str],
    log: bool = False,
) -> SearchResult:
    """Small problems: the exact model (every allowed cell, one slot per operation a type
    can do, explicit unit and transporter routing), warm-started from the greedy."""
    best, best_sched = hint, real0.schedule
    slots = exact_slot_pool(inst)
    mapping = map_hint(inst, slots, best)
    model = PlanningModel(inst, slots, horizon=best.makespan, exact=True)
    if mapping is not None:
        model.add_hint(best, mapping, real0.unit_sequences, real0.transporter_of)
    tracker.set_phase("exact")
    res = model.solve(max(0.2, deadline - time.monotonic()), threads, tracker, log=log, seed=seed)
    notes.append(f"exact model {res.status} in {res.wall_s:.1f} s, {len(slots)} slots")
    if res.solution is not None:
        sched = realise(inst, res.solution).schedule
        if sched.makespan_s <= best_sched.makespan_s + 1e-9:
            best, best_sched = res.solution, sched
    bound = 0
    if exact_in_ticks(inst):
        if res.status == "OPTIMAL":
            bound = ticks(best_sched.makespan_s, up=False)
        elif res.status == "FEASIBLE":
            bound = res.bound
        if bound:
            notes.append(f"exact model bound {seconds(bound):.1f} s")
    return SearchResult(
        best,
        best_sched,
        bound,
        "feasible",
        tracker.first_solution_s,
        tracker.best_solution_s,
        notes,
    )


LNS_PARAMS = {"cp_model_probing_level": 0, "symmetry_level": 0}


def lns(
    model: PlanningModel,
    hint: Solution,
    mapping: dict[int, int],
    deadline: float,
    threads: int,
    tracker: ProgressTracker | None,
    seed: int = 0,
) -> tuple[Solution | None, str]:
    """Large-neighbourhood search over the full model.

    Each step fixes the station (slot) choice of every operation outside a neighbourhood
    (a time window, one or two assemblies, or the operations of a few stations), keeps all
    times free, and lets CP-SAT re-optimise from a complete hint; improvements are kept
    and the neighbourhood size adapts to how quickly the steps close.
    """
    inst, prob = model.inst, model.inst.problem
    rng = random.Random(seed)
    # step 0: complete the greedy hint by fixing every assignment to it
    fixed_all = {
        k: (1 if mapping[hint.op_station[k[0]]] == k[1] else 0)
        for k in model.assign
        if k[0] not in prob.frozen
    }
    values, sol, status = _lns_step(model, None, fixed_all, {}, 3.0, threads, hint, mapping)
    step_limit = 1.5
    if values is None:
        return None, "hint completion failed"
    cur_obj = sol.makespan
    if tracker is not None:
        tracker.solution(seconds(cur_obj))
    open_ops = [o.id for o in prob.open_operations]
    size = max(4, min(len(open_ops) // 4, 14))
    steps = improved = 0
    kinds_of = {o: set(inst.p[o]) for o in open_ops}
    while time.monotonic() < deadline - 0.2:
        steps += 1
        kind = rng.choice(("window", "window", "window", "assembly", "station"))
        starts = {o: values[model.start[o].Index()] for o in open_ops}
        t1 = -1
        if kind == "window":
            o0 = rng.choice(open_ops)
            order = sorted(open_ops, key=lambda o: abs(starts[o] - starts[o0]))
            relax = set(order[:size])
            t1 = min(starts[o] for o in relax)
        elif kind == "assembly":
            asms = list(prob.assemblies)
            rng.shuffle(asms)
            relax = set()
            for a in asms:
                relax |= {o for o in a.operations if o not in prob.frozen}
                if len(relax) >= size:
                    break
        else:
            used = sorted(
                {si for (o, si), y in model.assign.items() if o in starts and values[y.Index()]}
            )
            rng.shuffle(used)
            relax = set()
            for si in used:
                relax |= {
                    o
                    for (o, sj), y in model.assign.items()
                    if sj == si and o in starts and values[y.Index()]
                }
                if len(relax) >= size:
                    break
        fixed = {
            k: values[y.Index()]
            for k, y in model.assign.items()
            if k[0] not in relax and k[0] not in prob.frozen
        }
        free_kinds = set().union(*(kinds_of[o] for o in relax)) if relax else set()
        fixed_slots = {
            s.index: values[model.present[s.index].Index()]
            for s in model.slots
            if s.frozen_id is None and s.kind not in free_kinds
        }
        # keep the order of the operations that stay: per station and per assembly
        chains: list[tuple[str, str]] = []
        per_slot: dict[int, list[str]] = {}
        for (o, si), y in model.assign.items():
            if o in starts and o not in relax and values[y.Index()]:
                per_slot.setdefault(si, []).append(o)
        for lst in per_slot.values():
            lst.sort(key=lambda o: starts[o])
            chains.extend(itertools.pairwise(lst))
        for o_list in sol.sequence.values():
            keep = [o for o in o_list if o in starts and o not in relax]
            chains.extend(itertools.pairwise(keep))
        fixed_cells = {k: values[z.Index()] for k, z in model.zcell.items() if k[0] in fixed_slots}
        # everything that starts before the window stays exactly where it is
        pinned = {o: starts[o] for o in open_ops if o not in relax and starts[o] < t1}
        limit = min(step_limit, deadline - time.monotonic())
        if limit < 0.1:
            break
        v2, sol2, status = _lns_step(
            model,
            values,
            fixed,
            fixed_slots,
            limit,
            threads,
            chains=chains,
            cells=fixed_cells,
            pinned=pinned,
        )
        if v2 is not None and sol2.makespan <= cur_obj:
            if sol2.makespan < cur_obj:
                improved += 1
                if tracker is not None:
                    tracker.solution(seconds(sol2.makespan))
            values, sol, cur_obj = v2, sol2, sol2.makespan
        size = min(len(open_ops), size + 1) if status == "OPTIMAL" else max(3, size - 1)
    return sol, f"{steps} steps, {improved} improving, final size {size}"


def _lns_step(
    model: PlanningModel,
    values: list[int] | None,
    fixed: dict[tuple[str, int], int],
    fixed_slots: dict[int, int],
    limit: float,
    threads: int,
    hint: Solution | None = None,
    mapping: dict[int, int] | None = None,
    chains: list[tuple[str, str]] = (),
    cells: dict[tuple[int, Cell], int] | None = None,
    pinned: dict[str, int] | None = None,
):
    m2 = model.m.Clone()
    m2.ClearHints()
    for a, b in chains:
        sb = m2.GetIntVarFromProtoIndex(model.start[b].Index())
        ea = m2.GetIntVarFromProtoIndex(model.end[a].Index())
        m2.Add(sb >= ea)
    for o, v in (pinned or {}).items():
        m2.Add(m2.GetIntVarFromProtoIndex(model.start[o].Index()) == v)
    for (si, c), v in (cells or {}).items():
        z = model.zcell[(si, c)]
        if isinstance(z, cp_model.IntVar) and z.Index() >= 0:
            m2.Add(m2.GetIntVarFromProtoIndex(z.Index()) == v)
    for k, v in fixed.items():
        m2.Add(m2.GetIntVarFromProtoIndex(model.assign[k].Index()) == v)
    for si, v in fixed_slots.items():
        m2.Add(m2.GetIntVarFromProtoIndex(model.present[si].Index()) == v)
    if values is not None:
        for i, v in enumerate(values):
            m2.AddHint(m2.GetIntVarFromProtoIndex(i), v)
    elif hint is not None and mapping is not None:
        saved = model.m
        model.m = m2
        try:
            model.add_hint(hint, mapping)
        finally:
            model.m = saved
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.05, limit)
    solver.parameters.num_workers = threads
    for k, v in LNS_PARAMS.items():
        setattr(solver.parameters, k, v)
    st = solver.Solve(m2)
    name = solver.StatusName(st)
    if st not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None, None, name
    vals = list(solver.ResponseProto().solution)
    return vals, model.extract(solver), name


def tighten(
    inst: Instance,
    sol: Solution,
    time_limit_s: float,
    threads: int,
    tracker: ProgressTracker | None,
    seed: int = 0,
) -> tuple[Solution, Schedule] | None:
    """Re-optimise with each station's cell and each unit's station sequence fixed, the
    travel allowances replaced by exact unit travel (op assignment and timing stay free)."""
    r = realise(inst, sol)
    slots = []
    for i, st in enumerate(sol.stations):
        slots.append(Slot(i, st.kind, (st.cell,), st.frozen_id))
    exact = {u: seq for u, seq in r.unit_sequences.items() if seq}
    model = PlanningModel(inst, slots, horizon=sol.makespan, exact_units=exact)
    # presence is fixed: every station of the plan stays
    for s in slots:
        if s.frozen_id is None:
            model.m.Add(model.present[s.index] == 1)
    # without allowances the transporter cumulative is still allowance-based (exact in
    # realise); unit travel is exact
    model.add_hint(sol, {i: i for i in range(len(sol.stations))})
    res = model.solve(time_limit_s, threads, tracker, seed=seed)
    if res.solution is None:
        return None
    # the units must stay on their sequences: realise with the same sequences
    sched = realise_fixed(inst, res.solution, exact)
    if sched is None:
        return None
    return res.solution, sched


def realise_fixed(inst: Instance, sol: Solution, unit_seq: dict[str, list[int]]) -> Schedule | None:
    """Like `realise`, but units follow the given station sequences (exact travel)."""
    try:
        return realise(inst, sol, unit_sequences=unit_seq).schedule
    except RuntimeError:
        return None


def solver_version() -> str:
    import ortools

    return ortools.__version__


def chain_bound_s(problem: PlanningProblem) -> float:
    """A simple lower bound (seconds) in case `lmas_kg.planning.bounds` is not available.

    max over assemblies of release + earliest possible first ready + sum of shortest
    processing times (an assembly's operations never overlap), and the work bound over
    the stations that can coexist.
    """
    inst = Instance.build(problem)
    frozen = problem.frozen
    now = problem.state.now_s
    first_ready: dict[str, float] = {}
    for k in problem.buildable_kinds:
        travel = 0.0
        for e, _ in k.needs:
            us = problem.units_of_type(e)
            nearest = min(
                (
                    u.release_s
                    + min(problem.travel_s(u.speed_m_s, u.cell, c) for c in problem.allowed_cells)
                    for u in us
                ),
                default=0.0,
            )
            travel = max(travel, nearest)
        first_ready[k.id] = max(now, travel) + k.setup_s
    standing = {
        fs.station_type: fs.ready_s
        for fs in problem.state.stations.values()
        if fs.dissolve_s is None and fs.accepts_new_work
    }
    for t, r in standing.items():
        first_ready[t] = min(first_ready.get(t, math.inf), r)
    best = 0.0
    total_work = 0.0
    earliest = math.inf
    for a in problem.assemblies:
        open_ops = [o for o in a.operations if o not in frozen]
        done_end = max((frozen[o].end_s for o in a.operations if o in frozen), default=0.0)
        work = sum(problem.operation_by_id[o].min_time_s for o in open_ops)
        total_work += work
        if not open_ops:
            best = max(best, done_end)
            continue
        firsts = [o for o in open_ops if all(q in frozen for q in a.predecessors[o])]
        start = min(
            max(
                problem.operation_by_id[o].release_s,
                done_end,
                min(
                    first_ready.get(t, math.inf)
                    for t, _ in problem.options(problem.operation_by_id[o])
                ),
            )
            for o in firsts
        )
        earliest = min(earliest, start)
        best = max(best, start + work)
    if math.isfinite(earliest) and inst.concurrency > 0:
        best = max(best, earliest + total_work / inst.concurrency)
    return best


__all__ = [
    "TICKS_PER_S",
    "Instance",
    "PlanningModel",
    "SearchResult",
    "Solution",
    "chain_bound_s",
    "greedy",
    "realise",
    "search",
    "solver_version",
]
