"""List schedulers: the first plan in well under a second, and randomised restarts.

`greedy` is a Giffler-Thompson list scheduler that forms, uses and dissolves stations
within the travel allowances, so its plan is a point of the slot model (a CP-SAT hint);
`greedy_exact` is the same with exact unit and transporter travel (its plans are valid
as they stand); `grasp` restarts both with random priorities (docs/planning.md, §2).

One piece (over 500 lines): the two schedulers are one Giffler-Thompson loop with two
ways of timing a formation and a transport, and share its state (`GStation`,
`_Progress`) and helpers; `grasp` alternates them on one random stream.
"""

from __future__ import annotations

import functools
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.greedy_step import (
    INF,
    Changes,
    Formation,
    FreeCells,
    GStation,
    KindVectors,
    Option,
    Places,
    Ready,
    Standing,
    alive_cells,
    shapes,
    soonest,
    step_options,
)
from lmas_kg.planning.instance import Instance, Solution, Station
from lmas_kg.planning.objective import MAKESPAN, solution_key, urgency_by_assembly
from lmas_kg.planning.problem import Operation, StationKind, seconds, ticks
from lmas_kg.planning.progress import ProgressTracker

# where an assembly can be when: (time or -1, transport start, transporter)
Reach = tuple[int, int | None, str | None]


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
    stations: list[GStation],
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
        g = GStation(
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


def _cells_free(stations: list[GStation], cells: list[Cell]) -> dict[Cell, int]:
    """When each cell is free of the dissolved stations on it."""
    free = {c: 0 for c in cells}
    for g in stations:
        if g.dissolve is not None:
            free[g.cell] = max(free.get(g.cell, 0), g.dissolve)
    return free


def _best_standing(
    stations: list[GStation],
    standing: list[int],
    p: int,
    release: int,
    arrival: Callable[[Cell], tuple[Any, ...]],
) -> Option | None:
    """Among the `standing` stations (indices, all of the operation's type), the one where
    the operation ends soonest: ((end, start), ("old", index, *how the assembly gets
    there)); `arrival(cell)` gives (time the assembly can be there, or -1 if it cannot,
    *how)."""
    best: Option | None = None
    for i in standing:
        g = stations[i]
        arr, *how = arrival(g.cell)
        if arr < 0:
            continue
        est = max(release, g.free_at, g.ready, arr)
        key = (est + p, est)
        if best is None or key < best[0]:
            best = (key, ("old", i, *how))
    return best


def _starts(
    inst: Instance,
    kinds: KindVectors,
    standing: Standing,
    formation: Callable[[str], Formation | None],
) -> tuple[np.ndarray, np.ndarray]:
    """Per station type, the earliest start on a standing station and on a new one
    (`formation(type)`: when its units can be there, or a lower bound of it), as vectors."""
    new = {}
    for k in kinds.names:
        if (fm := formation(k)) is not None:
            new[k] = float(fm[0] + inst.setup[k])
    return standing.starts(kinds), kinds.vector(new)


def _soonest_option(
    inst: Instance,
    kinds: KindVectors,
    stations: list[GStation],
    standing: Standing,
    op: Operation,
    lower: np.ndarray,
    reach: Callable[[Cell], tuple[Any, ...]],
    on_new: Callable[[str], Option | None],
) -> Option | None:
    """The soonest way to do `op` now: on a standing station (`reach(cell)`: when its
    assembly can be there) or a new one (`on_new(type)`), `soonest` of both."""
    rel = inst.release[op.id]
    return soonest(
        kinds,
        op.id,
        lower,
        lambda k: _best_standing(stations, standing.of(k), inst.p[op.id][k], rel, reach),
        on_new,
    )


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
    def start(cls, inst: Instance, stations: list[GStation], sid_of: dict[str, int]) -> _Progress:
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

    def commit(self, inst: Instance, op: Operation, i: int, g: GStation, start: int) -> None:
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


def _stations_out(stations: list[GStation]) -> list[Station]:
    """The solution's stations; one still standing dissolves when it is done."""
    out = []
    for g in stations:
        d = g.dissolve if g.dissolve is not None else max(g.free_at, g.ready)
        out.append(Station(g.kind, g.cell, g.setup, d, g.frozen_id))
    return out


def _form_station(
    stations: list[GStation],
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
    stations.append(GStation(kind_id, cell, setup, ready, ready, units=list(chosen)))
    i = len(stations) - 1
    for u in chosen:
        unit_holder[u] = i
    return i


def _units_by_type(inst: Instance) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for u in inst.problem.units:
        out.setdefault(u.equipment_type, []).append(u.id)
    return out


# a unit a new station may take: (when it can be there, held by a standing station, unit,
# that station's index)
Offer = tuple[int, bool, str, int | None]


def _unit_offers(
    units: list[str],
    stations: list[GStation],
    unit_holder: dict[str, int | None],
    unit_avail: dict[str, int],
    arrive: Callable[[str, int], int],
) -> list[Offer]:
    """The `units` (of one type) a new station may take, the soonest there first: free
    ones, or ones in a standing station it would dissolve for them (`arrive(unit, free
    at)` says when a unit is there)."""
    offers = []
    for u in units:
        h = unit_holder[u]
        if h is None:
            free = unit_avail[u]
        else:
            g = stations[h]
            if g.frozen_id is not None and not g.accepts:
                continue
            free = max(g.free_at, g.ready)
        offers.append((arrive(u, free), h is not None, u, h))
    offers.sort()
    return offers


def _take_units(
    kind: StationKind, now: int, offers: Callable[[str], list[Offer]]
) -> Formation | None:
    """The units a new station of `kind` takes: per needed type the ones that can be there
    soonest (`offers(type)`). Returns (when the last is there, the units, the stations to
    dissolve), or None when a type has too few units."""
    chosen: list[str] = []
    kills: set[int] = set()
    f = now
    for e, n in kind.needs:
        cands = offers(e)
        if len(cands) < n:
            return None
        for arr, _, u, h in cands[:n]:
            chosen.append(u)
            if h is not None:
                kills.add(h)
            f = max(f, arr)
    return f, chosen, kills


def _station_for(
    choice: tuple[Any, ...],
    stations: list[GStation],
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
    deadline: float | None = None,
) -> Solution | None:
    """Giffler-Thompson list scheduling with most-work-remaining priority (`urgency`
    first when given, see `_pick_candidate`).

    Forms a station when no standing one of a capable type is better, taking units from
    the free pool or dissolving the standing stations that free them earliest. The result
    respects the CP model's allowances, so it is a valid hint. With a `deadline`
    (`time.monotonic()`), None once it passes (a restart out of time).
    """
    prob = inst.problem
    stations: list[GStation] = []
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
        ts = max(asm_free[asm], t_free)
        return ts + inst.tt(here, cell), ts

    changes = Changes(inst)

    def offers(e: str) -> list[Offer]:
        return changes.by_type(e, (e,), lambda: _unit_offers(
            by_type.get(e, []), stations, unit_holder, unit_avail,
            lambda u, free: free + inst.unit_delta[e],
        ))  # fmt: skip

    forms: dict[str, Formation | None] = {}  # this step's

    def formation(kind_id: str) -> Formation | None:
        """Earliest arrival of all units for a new station of `kind_id` (before the cell)."""
        if kind_id not in forms:
            forms[kind_id] = _take_units(prob.kind_by_id[kind_id], inst.now, offers)
        return forms[kind_id]

    places = Places(inst, stations, cell_free)

    def free_cells(kind_id: str, fm: Formation) -> FreeCells:
        return changes.cached(("cells", kind_id), True, lambda: places.free_cells(fm[0], fm[2]))

    t_free = 0  # when the first transporter is free (plus its allowance), for `arrival`

    def new_station(op: Operation, kind_id: str) -> Option | None:
        """The soonest way to do `op` on a new station of `kind_id`."""
        fm = formation(kind_id)
        if fm is None:
            return None
        f, chosen, kills = fm
        pc = places.pick(free_cells(kind_id, fm), asm_cell[op.assembly], bool(tr_avail), f)
        if pc is None:
            return None
        cell, f2, more_kills = pc
        arr, ts = arrival(op.assembly, cell)
        if arr < 0:
            return None
        est = max(inst.release[op.id], f2 + inst.setup[kind_id], arr)
        key = (est + inst.p[op.id][kind_id] + int(penalty * inst.setup[kind_id]), est)
        return key, ("new", kind_id, cell, f2, chosen, kills | more_kills, ts)

    kinds = KindVectors(inst, penalty)

    def starts(standing: Standing) -> tuple[np.ndarray, np.ndarray]:
        """Per type, no operation starts before these on a standing or a new station."""
        return _starts(inst, kinds, standing, formation)

    def option_for(standing: Standing, op: Operation, lower: np.ndarray) -> Option | None:
        """The soonest way to do `op` now: on a standing station or a new one."""
        reach = functools.partial(arrival, op.assembly)
        return _soonest_option(
            inst, kinds, stations, standing, op, lower, reach, lambda k: new_station(op, k)
        )

    shape, ready = shapes(inst), Ready(inst, done)

    while ready_ops := ready.now():
        if deadline is not None and time.monotonic() > deadline:
            return None  # a restart out of time
        standing = Standing(stations)
        places.new_step()
        forms.clear()
        bounds = starts(standing)
        t_free = min(tr_avail.values()) + tr_delta if tr_avail else 0
        cands = step_options(
            inst, kinds, shape, ready_ops, (asm_free, asm_cell), bounds,
            functools.partial(option_for, standing),
        )  # fmt: skip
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
        ready.placed(op.id)
        changes.after(stations, i, best[1])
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
    deadline: float | None = None,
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
    stations: list[GStation] = []
    unit_speed = {u.id: u.speed_m_s for u in prob.units}
    unit_avail = {u.id: ticks(u.release_s) for u in prob.units}
    unit_pos: dict[str, Cell] = {u.id: u.cell for u in prob.units}
    unit_holder: dict[str, int | None] = {u.id: None for u in prob.units}
    unit_seq: dict[str, list[int]] = {u.id: [] for u in prob.units}
    by_type = _units_by_type(inst)
    trip_cache: dict[tuple[str, Cell, Cell], int] = {}
    travel_cache: dict[tuple[Cell, Cell, float], int] = {}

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

    def travel(a: Cell, b: Cell, speed: float) -> int:
        k = (a, b, speed)
        if k not in travel_cache:
            travel_cache[k] = prob.travel_ticks(a, b, speed)
        return travel_cache[k]

    def pickups(asm: str) -> list[tuple[int, str, float]]:
        """Per transporter speed, the transporter that can pick the assembly up soonest:
        (pick-up time, transporter, speed). Among transporters of one speed the first
        pick-up also delivers soonest to any cell."""
        here = asm_cell[asm]
        first: dict[float, tuple[int, str]] = {}
        if here is None:
            return []
        for t in tr_avail:
            ts = max(asm_free[asm], tr_avail[t] + travel(tr_pos[t], here, tr_speed[t]))
            if tr_speed[t] not in first or (ts, t) < first[tr_speed[t]]:
                first[tr_speed[t]] = (ts, t)
        return [(ts, t, speed) for speed, (ts, t) in first.items()]

    def arrival(asm: str, cell: Cell, offers: list[tuple[int, str, float]] | None = None) -> Reach:
        """Earliest time the assembly can be at `cell`, the transport start and the
        transporter used (`offers`: its `pickups`, when known)."""
        here = asm_cell[asm]
        if here is None or here == cell:
            return asm_free[asm], None, None
        if not tr_avail:
            return -1, None, None
        best: tuple[int, int, str] | None = None
        for ts, t, speed in pickups(asm) if offers is None else offers:
            end = ts + travel(here, cell, speed)
            if best is None or (end, ts, t) < best:
                best = (end, ts, t)
        assert best is not None  # tr_avail is not empty
        return best

    def offers_at(c: Cell) -> Callable[[str], list[Offer]]:
        def offers(e: str) -> list[Offer]:
            return changes.by_type(e, (e, c), lambda: _unit_offers(
                by_type.get(e, []), stations, unit_holder, unit_avail,
                lambda u, free: free + trip(u, unit_pos[u], c),
            ))  # fmt: skip

        return offers

    def formation(kind_id: str, c: Cell) -> Formation | None:
        """Earliest setup start at cell c, with the units and the stations to dissolve."""
        return _take_units(prob.kind_by_id[kind_id], inst.now, offers_at(c))

    def cell_time(c: Cell, f: int, kills: set[int], alive_cells: dict[Cell, int]) -> int | None:
        if c in alive_cells and alive_cells[c] not in kills:
            return None
        t = max(f, cell_free.get(c, 0))
        for i in kills:
            if stations[i].cell == c:
                t = max(t, max(stations[i].free_at, stations[i].ready))
        return t

    Sites = tuple[list[tuple[Cell, int, list[str], set[int]]], float]
    changes = Changes(inst)

    def sites_for(kind_id: str) -> Sites:
        """The cells a new station of `kind_id` may take now: (cell, setup start, units,
        stations dissolved for them), and the soonest setup start."""

        def compute() -> Sites:
            alive = alive_cells(stations)
            out = []
            for c in cells:
                fm = formation(kind_id, c)
                if fm is None:
                    continue
                f, chosen, kills = fm
                f2 = cell_time(c, f, kills, alive)
                if f2 is not None:
                    out.append((c, f2, chosen, kills))
            return out, min((x[1] for x in out), default=INF)

        return changes.cached(("sites", kind_id), True, compute)

    def new_station(op: Operation, kind_id: str, reach: Callable[[Cell], Reach]) -> Option | None:
        """The soonest way to do `op` on a new station of `kind_id`."""
        here = asm_cell[op.assembly]
        p, setup, rel = inst.p[op.id][kind_id], inst.setup[kind_id], inst.release[op.id]
        best: Option | None = None
        for c, f2, chosen, kills in sites_for(kind_id)[0]:
            if not tr_avail and here is not None and c != here:
                continue
            arr, ts, tr = reach(c)
            if arr < 0:
                continue
            est = max(rel, f2 + setup, arr)
            key = (est + p + int(penalty * setup), est)
            if best is None or key < best[0]:
                best = (key, ("new", kind_id, c, f2, chosen, kills, ts, tr))
        return best

    kinds = KindVectors(inst, penalty)

    def free_offers(e: str) -> list[Offer]:
        return changes.by_type(e, (e, None), lambda: _unit_offers(
            by_type.get(e, []), stations, unit_holder, unit_avail, lambda u, free: free,
        ))  # fmt: skip

    def starts(standing: Standing) -> tuple[np.ndarray, np.ndarray]:
        """Per type, no operation starts before these on a standing or a new station (a
        new one: its units' free times, before any travel)."""
        return _starts(
            inst, kinds, standing, lambda k: _take_units(prob.kind_by_id[k], inst.now, free_offers)
        )

    def option_for(standing: Standing, op: Operation, lower: np.ndarray) -> Option | None:
        """The soonest way to do `op` now: on a standing station or a new one."""
        reach = functools.partial(arrival, op.assembly, offers=pickups(op.assembly))
        return _soonest_option(
            inst, kinds, stations, standing, op, lower, reach, lambda k: new_station(op, k, reach)
        )

    shape, ready = shapes(inst), Ready(inst, done)

    while ready_ops := ready.now():
        if deadline is not None and time.monotonic() > deadline:
            return None  # a restart out of time
        standing = Standing(stations)
        bounds = starts(standing)
        cands = step_options(
            inst, kinds, shape, ready_ops, (asm_free, asm_cell), bounds,
            functools.partial(option_for, standing),
        )  # fmt: skip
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
        ready.placed(op.id)
        changes.after(stations, i, choice)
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
            s = greedy_exact(
                inst, rng, noise, window=window, penalty=penalty, urgency=rule, deadline=deadline
            )
            if s is not None and (best_exact is None or key(s) < key(best_exact)):
                best_exact = s
                if tracker is not None:
                    tracker.solution(seconds(s.makespan))
        else:
            s = greedy(inst, rng, noise, window, penalty, urgency=rule, deadline=deadline)
            if s is not None and key(s) < key(best_allow):
                best_allow = s
                if tracker is not None:
                    tracker.solution(seconds(s.makespan))
    pool = [best_allow] + ([best_exact] if best_exact is not None else [])
    return best_allow, pool, runs
