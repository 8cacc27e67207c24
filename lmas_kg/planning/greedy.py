"""List schedulers: the first plan in well under a second, and randomised restarts.

`greedy` is a Giffler-Thompson list scheduler that forms, uses and dissolves stations
within the travel allowances, so its plan is a point of the slot model (a CP-SAT hint);
`greedy_exact` is the same with exact unit and transporter travel (its plans are valid
as they stand); `grasp` restarts both with random priorities (docs/planning.md, §2).

One piece (over 500 lines): the two schedulers are one Giffler-Thompson loop with two
ways of timing a formation and a transport, and share its state (`_GStation`,
`_Progress`) and helpers; `grasp` alternates them on one random stream.
"""

from __future__ import annotations

import functools
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.instance import Instance, Solution, Station
from lmas_kg.planning.objective import MAKESPAN, solution_key, urgency_by_assembly
from lmas_kg.planning.problem import Operation, StationKind, seconds, ticks
from lmas_kg.planning.progress import ProgressTracker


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


# an option for an operation: ((end, start), how: ("old", station index, *transport) or
# ("new", type, cell, setup start, units, stations dissolved, *transport))
Option = tuple[tuple[int, int], tuple[Any, ...]]


def _pick_candidate(
    cands: list[tuple[Option, Operation]],
    window: int,
    remaining: dict[str, int],
    noise: float,
    rng: random.Random | None,
    urgency: dict[str, int] | None = None,
) -> tuple[Option, Operation]:
    """Giffler-Thompson choice: among the candidates that can start before the earliest
    completion (plus `window`), the one whose assembly has the most work left (randomised by
    `noise` when an `rng` is given); with `urgency` (weighted tardiness), the most urgent
    assembly first, then the most work left."""
    t_star = min(b[0][0] for b, _ in cands) + window
    conflict = [(b, op) for b, op in cands if b[0][1] < t_star] or cands
    if urgency is not None:
        return _most_urgent(conflict, remaining, urgency, noise, rng)
    if noise and rng is not None:
        return max(conflict, key=lambda x: remaining[x[1].assembly] * (1 + noise * rng.random()))
    return max(conflict, key=lambda x: (remaining[x[1].assembly], -x[0][0][1]))


def _most_urgent(
    conflict: list[tuple[Option, Operation]],
    remaining: dict[str, int],
    urgency: dict[str, int],
    noise: float,
    rng: random.Random | None,
) -> tuple[Option, Operation]:
    def key(x: tuple[Option, Operation]) -> tuple[float, int, int]:
        u = float(urgency[x[1].assembly])
        if noise and rng is not None:
            u *= 1 + noise * rng.random()
        return (u, remaining[x[1].assembly], -x[0][0][1])

    return max(conflict, key=key)


def _add_kept_stations(
    stations: list[_GStation],
    inst: Instance,
    unit_holder: dict[str, int | None],
    unit_avail: dict[str, int],
) -> dict[str, int]:
    """Append the stations the state keeps (formed or forming) to `stations`, as the greedy
    schedulers see them, with their units held (standing) or released (dissolved); return
    each kept station's index by its id."""
    state, frozen = inst.problem.state, inst.problem.frozen
    usable = {u.id for u in inst.problem.units}  # failed units are not among them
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
            units=[u for u in fs.equipment if u in usable],
        )
        if fs.dissolve_s is not None:
            g.dissolve = ticks(fs.dissolve_s)
        elif not fs.accepts_new_work:
            g.dissolve = free_at
        for u in g.units:
            if g.dissolve is None:
                unit_holder[u] = len(stations)
            else:
                unit_avail[u] = max(unit_avail[u], g.dissolve)
        stations.append(g)
    return sid_of


def _cells_free(stations: list[_GStation], cells: list[Cell]) -> dict[Cell, int]:
    """When each cell is free of the dissolved stations on it."""
    free = {c: 0 for c in cells}
    for g in stations:
        if g.dissolve is not None:
            free[g.cell] = max(free.get(g.cell, 0), g.dissolve)
    return free


def _ready_operations(inst: Instance, done: set[str]) -> list[Operation]:
    """The operations not placed yet whose predecessors all are."""
    prob = inst.problem
    return [
        prob.operation_by_id[o]
        for a in prob.assemblies
        for o in a.operations
        if o not in done and all(q in done for q in a.predecessors[o])
    ]


def _best_standing(
    stations: list[_GStation],
    kind_id: str,
    p: int,
    release: int,
    arrival: Callable[[Cell], tuple[Any, ...]],
) -> Option | None:
    """Among the standing stations of `kind_id`, the one where the operation ends soonest:
    ((end, start), ("old", index, *how the assembly gets there)); `arrival(cell)` gives
    (time the assembly can be there, or -1 if it cannot, *how)."""
    best: Option | None = None
    for i, g in enumerate(stations):
        if g.kind != kind_id or g.dissolve is not None or not g.accepts:
            continue
        arr, *how = arrival(g.cell)
        if arr < 0:
            continue
        est = max(release, g.free_at, g.ready, arr)
        key = (est + p, est)
        if best is None or key < best[0]:
            best = (key, ("old", i, *how))
    return best


def _sooner(a: Option | None, b: Option | None) -> Option | None:
    """The candidate with the smaller key; `a` on ties."""
    return b if a is None or (b is not None and b[0] < a[0]) else a


@dataclass
class _Progress:
    """What a list scheduler has placed so far: per operation its station and start, per
    assembly its order, where it is and when it is free, and its work still to do."""

    op_station: dict[str, int] = field(default_factory=dict)
    op_start: dict[str, int] = field(default_factory=dict)
    sequence: dict[str, list[str]] = field(default_factory=dict)
    transport_start: dict[str, int] = field(default_factory=dict)
    asm_free: dict[str, int] = field(default_factory=dict)
    asm_cell: dict[str, Cell | None] = field(default_factory=dict)
    done: set[str] = field(default_factory=set)
    remaining: dict[str, int] = field(default_factory=dict)

    @classmethod
    def start(cls, inst: Instance, stations: list[_GStation], sid_of: dict[str, int]) -> _Progress:
        """The frozen operations of the state, placed as they are."""
        pl = cls()
        frozen = inst.problem.frozen
        for a in inst.problem.assemblies:
            fr = sorted((frozen[o] for o in a.operations if o in frozen), key=lambda f: f.start_s)
            pl.sequence[a.id] = [f.id for f in fr]
            for f in fr:
                pl.op_station[f.id] = sid_of[f.station]
                pl.op_start[f.id] = ticks(f.start_s, up=False)
                pl.done.add(f.id)
            pl.asm_free[a.id] = max([inst.now, *(ticks(f.end_s) for f in fr)])
            pl.asm_cell[a.id] = stations[sid_of[fr[-1].station]].cell if fr else None
            pl.remaining[a.id] = sum(
                min(inst.p[o].values()) for o in a.operations if o not in pl.done and inst.p[o]
            )
        return pl

    def commit(self, inst: Instance, op: Operation, i: int, g: _GStation, start: int) -> None:
        """Place `op` on station `i` (= `g`) at `start`."""
        end = start + inst.p[op.id][g.kind]
        self.op_station[op.id] = i
        self.op_start[op.id] = start
        g.free_at = end
        self.asm_free[op.assembly] = end
        self.asm_cell[op.assembly] = g.cell
        self.sequence[op.assembly].append(op.id)
        self.remaining[op.assembly] -= min(inst.p[op.id].values())
        self.done.add(op.id)


def _stations_out(stations: list[_GStation]) -> list[Station]:
    """The solution's stations; one still standing dissolves when it is done."""
    out = []
    for g in stations:
        d = g.dissolve if g.dissolve is not None else max(g.free_at, g.ready)
        out.append(Station(g.kind, g.cell, g.setup, d, g.frozen_id))
    return out


def _form_station(
    stations: list[_GStation],
    new: tuple[str, Cell, int, list[str], set[int]],
    inst: Instance,
    cell_free: dict[Cell, int],
    unit_holder: dict[str, int | None],
    unit_avail: dict[str, int],
) -> int:
    """Dissolve the stations whose units the new one takes, append it, return its index.

    `new` is (station type, cell, setup start, units, stations dissolved for them)."""
    kind_id, cell, setup, chosen, kills = new
    for k in kills:
        gk = stations[k]
        gk.dissolve = max(gk.free_at, gk.ready)
        cell_free[gk.cell] = max(cell_free.get(gk.cell, 0), gk.dissolve)
        for u in gk.units:
            unit_holder[u] = None
            unit_avail[u] = gk.dissolve
    ready = setup + inst.setup[kind_id]
    stations.append(_GStation(kind_id, cell, setup, ready, ready, units=list(chosen)))
    i = len(stations) - 1
    for u in chosen:
        unit_holder[u] = i
    return i


def _units_by_type(inst: Instance) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for u in inst.problem.units:
        out.setdefault(u.equipment_type, []).append(u.id)
    return out


def _take_units(
    kind: StationKind,
    inst: Instance,
    stations: list[_GStation],
    unit_holder: dict[str, int | None],
    unit_avail: dict[str, int],
    by_type: dict[str, list[str]],
    arrive: Callable[[str, str, int], int],
) -> tuple[int, list[str], set[int]] | None:
    """The units a new station of `kind` takes: per needed type the ones that can be there
    soonest, free or in a standing station dissolved for them (`arrive(unit, type, free
    at)` says when a unit is there). Returns (when the last is there, the units, the
    stations to dissolve), or None when a type has too few units."""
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
            cands.append((arrive(u, e, free), h is not None, u, h))
        if len(cands) < n:
            return None
        cands.sort()
        for arr, _, u, h in cands[:n]:
            chosen.append(u)
            if h is not None:
                kills.add(h)
            f = max(f, arr)
    return f, chosen, kills


def _station_for(
    choice: tuple[Any, ...],
    stations: list[_GStation],
    inst: Instance,
    cell_free: dict[Cell, int],
    unit_holder: dict[str, int | None],
    unit_avail: dict[str, int],
) -> int:
    """The index of the chosen station: a standing one ("old", i, ...) or one formed now
    ("new", type, cell, setup start, units, stations dissolved, ...)."""
    if choice[0] == "old":
        index: int = choice[1]
        return index
    return _form_station(stations, choice[1:6], inst, cell_free, unit_holder, unit_avail)


def greedy(
    inst: Instance,
    rng: random.Random | None = None,
    noise: float = 0.0,
    window: int = 0,
    penalty: float = 0.0,
    urgency: dict[str, int] | None = None,
) -> Solution | None:
    """Giffler-Thompson list scheduling with most-work-remaining priority (`urgency`
    first when given, see `_pick_candidate`).

    Forms a station when no standing one of a capable type is better, taking units from
    the free pool or dissolving the standing stations that free them earliest. The result
    respects the CP model's allowances, so it is a valid hint.
    """
    prob = inst.problem
    stations: list[_GStation] = []
    unit_avail = {u.id: ticks(u.release_s) for u in prob.units}
    unit_holder: dict[str, int | None] = {u.id: None for u in prob.units}
    by_type = _units_by_type(inst)
    sid_of = _add_kept_stations(stations, inst, unit_holder, unit_avail)
    cell_free = _cells_free(stations, list(inst.cluster))
    tr_avail = {t.id: ticks(t.release_s) for t in prob.transporters}
    tr_delta = inst.transporter_delta

    pl = _Progress.start(inst, stations, sid_of)
    op_station, op_start, sequence = pl.op_station, pl.op_start, pl.sequence
    transport_start, asm_free, asm_cell = pl.transport_start, pl.asm_free, pl.asm_cell
    done, remaining = pl.done, pl.remaining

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
        return _take_units(
            prob.kind_by_id[kind_id], inst, stations, unit_holder, unit_avail, by_type,
            lambda u, e, free: free + inst.unit_delta[e],
        )  # fmt: skip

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

    while ready_ops := _ready_operations(inst, done):
        forms: dict[str, tuple[int, list[str], set[int]] | None] = {}
        cands = []
        for op in ready_ops:
            best = None
            reach = functools.partial(arrival, op.assembly)
            for kind_id, p in inst.p[op.id].items():
                rel = inst.release[op.id]
                best = _sooner(best, _best_standing(stations, kind_id, p, rel, reach))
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
        (best, op) = _pick_candidate(cands, window, remaining, noise, rng, urgency)
        i = _station_for(best[1], stations, inst, cell_free, unit_holder, unit_avail)
        g = stations[i]
        # recompute the timing with the committed station (transporter may be the same)
        arr, ts = arrival(op.assembly, g.cell)
        est = max(inst.release[op.id], g.free_at, g.ready, arr)
        if ts is not None:
            tid = min(tr_avail, key=lambda t: tr_avail[t])
            tr_avail[tid] = ts + inst.tt(asm_cell[op.assembly], g.cell)
            transport_start[op.id] = ts
        pl.commit(inst, op, i, g, est)
    sol = Solution(_stations_out(stations), op_station, op_start, sequence, transport_start)
    sol.finish(inst)
    return sol


def greedy_exact(
    inst: Instance,
    rng: random.Random | None = None,
    noise: float = 0.0,
    cells: list[Cell] | None = None,
    window: int = 0,
    penalty: float = 0.0,
    urgency: dict[str, int] | None = None,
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
    cells = list(cells or inst.cluster)
    stations: list[_GStation] = []
    unit_speed = {u.id: u.speed_m_s for u in prob.units}
    unit_avail = {u.id: ticks(u.release_s) for u in prob.units}
    unit_pos: dict[str, Cell] = {u.id: u.cell for u in prob.units}
    unit_holder: dict[str, int | None] = {u.id: None for u in prob.units}
    unit_seq: dict[str, list[int]] = {u.id: [] for u in prob.units}
    by_type = _units_by_type(inst)
    trip_cache: dict[tuple[str, Cell, Cell], int] = {}

    def trip(u: str, a: Cell, b: Cell) -> int:
        k = (u, a, b)
        if k not in trip_cache:
            trip_cache[k] = prob.travel_ticks(a, b, unit_speed[u])
        return trip_cache[k]

    sid_of = _add_kept_stations(stations, inst, unit_holder, unit_avail)
    for idx, g in enumerate(stations):
        for u in g.units:  # units: their latest kept station decides where they are
            unit_seq[u].append(idx)
            unit_pos[u] = g.cell
    cell_free = _cells_free(stations, cells)
    tr_avail = {t.id: ticks(t.release_s) for t in prob.transporters}
    tr_pos = {t.id: t.cell for t in prob.transporters}
    tr_speed = {t.id: t.speed_m_s for t in prob.transporters}
    if state.history is not None:
        for t in state.history.transports:
            if t.transporter in tr_pos and ticks(t.end_s) >= tr_avail[t.transporter]:
                tr_avail[t.transporter] = ticks(t.end_s)
                tr_pos[t.transporter] = as_cell(t.to_cell)

    pl = _Progress.start(inst, stations, sid_of)
    op_station, op_start, sequence = pl.op_station, pl.op_start, pl.sequence
    transport_start, asm_free, asm_cell = pl.transport_start, pl.asm_free, pl.asm_cell
    done, remaining = pl.done, pl.remaining
    transporter_of: dict[str, str] = {}

    def arrival(asm: str, cell: Cell) -> tuple[int, int | None, str | None]:
        here = asm_cell[asm]
        if here is None or here == cell:
            return asm_free[asm], None, None
        if not tr_avail:
            return -1, None, None
        best: tuple[int, int, str] | None = None
        for t in tr_avail:
            ts = max(asm_free[asm], tr_avail[t] + prob.travel_ticks(tr_pos[t], here, tr_speed[t]))
            end = ts + prob.travel_ticks(here, cell, tr_speed[t])
            if best is None or (end, ts, t) < best:
                best = (end, ts, t)
        assert best is not None  # tr_avail is not empty
        return best

    def formation(kind_id: str, c: Cell) -> tuple[int, list[str], set[int]] | None:
        """Earliest setup start at cell c, with the units and the stations to dissolve."""
        return _take_units(
            prob.kind_by_id[kind_id], inst, stations, unit_holder, unit_avail, by_type,
            lambda u, e, free: free + trip(u, unit_pos[u], c),
        )  # fmt: skip

    def cell_time(c: Cell, f: int, kills: set[int], alive_cells: dict[Cell, int]) -> int | None:
        if c in alive_cells and alive_cells[c] not in kills:
            return None
        t = max(f, cell_free.get(c, 0))
        for i in kills:
            if stations[i].cell == c:
                t = max(t, max(stations[i].free_at, stations[i].ready))
        return t

    while ready_ops := _ready_operations(inst, done):
        alive_cells = {g.cell: i for i, g in enumerate(stations) if g.dissolve is None}
        forms: dict[tuple[str, Cell], tuple[int, list[str], set[int]] | None] = {}
        cands = []
        for op in ready_ops:
            best = None
            here = asm_cell[op.assembly]
            reach = functools.partial(arrival, op.assembly)
            for kind_id, p in inst.p[op.id].items():
                rel = inst.release[op.id]
                best = _sooner(best, _best_standing(stations, kind_id, p, rel, reach))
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
        (best, op) = _pick_candidate(cands, window, remaining, noise, rng, urgency)
        choice = best[1]
        i = _station_for(choice, stations, inst, cell_free, unit_holder, unit_avail)
        g = stations[i]
        if choice[0] == "new":
            for u in g.units:
                unit_pos[u] = g.cell
                unit_seq[u].append(i)
        arr, ts, tr = arrival(op.assembly, g.cell)
        est = max(inst.release[op.id], g.free_at, g.ready, arr)
        if ts is not None:
            here = asm_cell[op.assembly]
            assert here is not None and tr is not None  # a transport comes from a cell
            tr_avail[tr] = ts + prob.travel_ticks(here, g.cell, tr_speed[tr])
            tr_pos[tr] = g.cell
            transport_start[op.id] = ts
            transporter_of[op.id] = tr
        pl.commit(inst, op, i, g, est)
    sol = Solution(_stations_out(stations), op_station, op_start, sequence, transport_start)
    sol.unit_seq = unit_seq
    sol.transporter_of = transporter_of
    sol.finish(inst)
    return sol


def best_greedy(
    inst: Instance, tries: int = 12, seed: int = 0, budget_s: float = 2.0
) -> Solution | None:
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
    # weighted tardiness: every other run ranks by urgency (objective.urgency_by_assembly)
    tardy = inst.problem.objective != MAKESPAN
    urgency = urgency_by_assembly(inst.problem) if tardy else None
    key = functools.partial(solution_key, inst)
    runs = 0
    while time.monotonic() < deadline:
        runs += 1
        noise = rng.choice((0.1, 0.3, 0.6))
        window = int(rng.choice((0.0, 0.0, 0.5, 1.0, 2.0)) * avg)
        penalty = rng.choice((0.0, 0.0, 0.5, 1.0))
        rule = urgency if runs % 2 == 0 else None
        if runs % 3 == 0:
            s = greedy_exact(inst, rng, noise, window=window, penalty=penalty, urgency=rule)
            if s is not None and (best_exact is None or key(s) < key(best_exact)):
                best_exact = s
                if tracker is not None:
                    tracker.solution(seconds(s.makespan))
        else:
            s = greedy(inst, rng, noise, window, penalty, urgency=rule)
            if s is not None and key(s) < key(best_allow):
                best_allow = s
                if tracker is not None:
                    tracker.solution(seconds(s.makespan))
    pool = [best_allow] + ([best_exact] if best_exact is not None else [])
    return best_allow, pool, runs
