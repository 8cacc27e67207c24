"""The CP-SAT slot model (docs/planning.md, §0 and §3).

A pool of optional station slots (type fixed, cell chosen among the cluster), operations
assigned to slots with exact processing times, per-assembly circuits over the precedence
DAG (any topological order), exact transport times between the chosen cells, equipment
types as cumulative resources over the slots' lifetimes widened by the travel allowance,
transporters likewise, one station per cell at a time, order release times; objective
makespan. With `exact=True` (small cases) units and transporters are routed explicitly
instead of by allowances.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from dataclasses import dataclass

from ortools.sat.python import cp_model

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.instance import Instance, Solution, Station
from lmas_kg.planning.problem import TICKS_PER_S, Unit, seconds, ticks
from lmas_kg.planning.progress import ProgressTracker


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
                for u in prob.units_of_type(e):
                    r = ticks(u.release_s)
                    if r > inst.now and not self._held_until_release(u):
                        ivs.append(m.NewIntervalVar(inst.now, r - inst.now, r, ""))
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
    def _held_until_release(self, unit: Unit) -> bool:
        """Does a kept station's interval above already hold `unit` from now to its release
        (a standing one, or one from before now that dissolves then)? Otherwise the unit is
        still busy elsewhere (e.g. on its way to an abandoned formation) until then."""
        now = seconds(self.inst.now)
        return any(
            fs.dissolve_s is None
            or (fs.setup_start_s <= now + 1e-9 and fs.dissolve_s >= unit.release_s - 1e-9)
            for fs in self.inst.problem.state.stations.values()
            if unit.id in fs.equipment
        )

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
        for k, v in (params or {}).items():
            if isinstance(v, list):
                getattr(solver.parameters, k).extend(v)
            else:
                setattr(solver.parameters, k, v)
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
