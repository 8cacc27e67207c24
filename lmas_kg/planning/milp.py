"""An exact MILP of the planning problem (Pyomo + HiGHS), for SMALL cases.

It is the same problem as the CP-SAT search solves, written as a big-M disjunctive
model; HiGHS can prove optimality on cases of roughly ten operations, three station
types, a handful of cells and units. It is warm-started (a MIP start through Pyomo's
`appsi_highs` interface) from a given schedule, whose makespan also caps the horizon, and
it starts from the lower bound of `bounds.lower_bound`.

Model (times in seconds, M a horizon-sized constant):
* Station slots: for each buildable station type k, one optional slot per operation k can
  do (a station without operations is useless, so this loses no solution). Slot s has
  `used[s]`, a cell (`w[s,c]`, one allowed cell if used), its units (`u[s,j]`, exactly
  the counts its type needs), a setup start `ss[s]` (every unit arrives just then),
  `ready = ss + setup_k` and a dissolve time `ds[s]`.
* Operations: `a[o,s]` puts o on one slot of a capable type; `st[o]`, end = st + the
  processing time on the chosen type; `st >= ready`, `ds >= end`, `st >= release`.
* Two operations on one slot do not overlap (`q[o,o']` orders them).
* Assemblies: `nxt[o,o']` (only where o' may directly follow o in the precedence DAG)
  forms a path through the assembly's operations; along it, the next starts after the
  previous ends (so any topological order is possible and operations never overlap).
* Slot pairs: `b[s,s']` = s dissolves before s' sets up; if neither is before the other
  they share no unit and no cell. A unit in both travels between their cells:
  `ss[s'] >= ds[s] + D[s,s'] * cell_size / speed` (D >= the Manhattan distance of the
  chosen cells); its first station is reached from its location after its release.
* Transports: `tn[o,o']` when o' follows o on another cell; a transporter `v[.,t]` then
  carries it within [end o, start o'] taking distance / speed; two transports of one
  transporter are ordered (`tq`) with the empty trip from drop-off to pick-up between
  them, and the first one starts after the trip from the transporter's starting cell.
* Objective: the makespan `Cmax >= end[o]`.

The solution's decisions (assignment, cells, units, all orders) are re-timed to their
earliest times exactly, so the returned schedule passes `check_schedule` without
depending on solver tolerances.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import highspy
import pyomo.environ as pyo
from pyomo.contrib.appsi.base import TerminationCondition
from pyomo.contrib.appsi.solvers import Highs

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.bounds import lower_bound
from lmas_kg.planning.problem import Operation, PlanningProblem, StationKind, Unit
from lmas_kg.planning.schedule import (
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)


class MilpTooLarge(ValueError):
    """The problem is beyond what the exact MILP is meant for."""


def solve_milp(
    problem: PlanningProblem,
    *,
    time_limit_s: float = 60.0,
    warm_start: Schedule | None = None,
    max_operations: int = 16,
) -> Schedule:
    """Solve the problem exactly on a small case.

    Status `optimal` when HiGHS proves it, `feasible` when the time ran out with a
    schedule (the warm start's, if nothing better was found), `timeout` without one,
    `infeasible` when proven so. `lower_bound_s` is the better of `bounds.lower_bound`
    and HiGHS's dual bound.
    """
    if not problem.state.is_empty:
        raise MilpTooLarge("the exact MILP plans from scratch only (no frozen state)")
    if len(problem.operations) > max_operations:
        raise MilpTooLarge(
            f"{len(problem.operations)} operations: the exact MILP is for small cases "
            f"(at most {max_operations}); use the CP-SAT planner"
        )
    started = time.monotonic()
    bound = lower_bound(problem).value
    model = _Model(problem, horizon=_horizon(problem, warm_start), floor=bound)
    started_from = warm_start is not None and model.set_start(warm_start)
    solver = Highs()
    solver.config.time_limit = max(1.0, time_limit_s - (time.monotonic() - started))
    solver.config.mip_gap = 0.0
    solver.config.load_solution = False
    solver.config.warmstart = started_from
    solver.highs_options = {"threads": 1, "output_flag": False, "mip_abs_gap": 1e-4}
    res = solver.solve(model.m)
    elapsed = time.monotonic() - started
    best_bound = res.best_objective_bound
    if best_bound is not None and math.isfinite(best_bound):
        bound = max(bound, best_bound)
    if res.best_feasible_objective is None:
        if warm_start is not None:
            return _answer(warm_start, "feasible", bound, elapsed)
        status = "infeasible" if res.termination_condition in _INFEASIBLE else "timeout"
        return Schedule(
            case=problem.name, status=status, makespan_s=None, lower_bound_s=bound,
            gap=None, solve_time_s=elapsed, solver=_solver_info(),
        )  # fmt: skip
    res.solution_loader.load_vars()
    schedule = model.extract()
    optimal = res.termination_condition == TerminationCondition.optimal
    if warm_start is not None and (warm_start.makespan_s or math.inf) < schedule.makespan_s:
        schedule = warm_start
    if optimal:
        bound = max(bound, min(schedule.makespan_s, res.best_feasible_objective))
    return _answer(schedule, "optimal" if optimal else "feasible", bound, elapsed)


_INFEASIBLE = (
    TerminationCondition.infeasible,
    TerminationCondition.infeasibleOrUnbounded,
)


def _solver_info() -> dict[str, str]:
    v = (highspy.HIGHS_VERSION_MAJOR, highspy.HIGHS_VERSION_MINOR, highspy.HIGHS_VERSION_PATCH)
    return {"name": "highs", "version": ".".join(map(str, v)), "engine": "milp"}


def _answer(schedule: Schedule, status: str, bound: float, elapsed: float) -> Schedule:
    ms = schedule.makespan_s or 0.0
    bound = min(bound, ms) if status == "optimal" else bound
    return Schedule(
        case=schedule.case,
        status=status,
        makespan_s=ms,
        lower_bound_s=bound,
        gap=max(0.0, (ms - bound) / ms) if ms > 0 else 0.0,
        solve_time_s=round(elapsed, 3),
        solver=_solver_info(),
        objective="makespan",
        stations=schedule.stations,
        operations=schedule.operations,
        transports=schedule.transports,
        equipment_moves=schedule.equipment_moves,
    )


def _horizon(problem: PlanningProblem, warm_start: Schedule | None) -> float:
    """An upper bound on the optimal makespan: the warm start's, or a serial schedule's."""
    if warm_start is not None and warm_start.makespan_s:
        return float(warm_start.makespan_s) + 1e-3
    cells = [*problem.allowed_cells, problem.resource_area]
    cells += [u.cell for u in (*problem.units, *problem.transporters)]
    diameter = max(problem.distance_m(a, b) for a in cells for b in cells)
    slow_unit = min((u.speed_m_s for u in problem.units), default=1.0)
    slow_t = min((t.speed_m_s for t in problem.transporters), default=1.0)
    setup = max((k.setup_s for k in problem.station_kinds), default=0.0)
    per_op = setup + diameter / slow_unit + 2 * diameter / slow_t
    release = max((o.release_s for o in problem.operations), default=0.0)
    work = sum(max((p for _, p in problem.options(o)), default=0.0) for o in problem.operations)
    return (
        release
        + work
        + per_op * len(problem.operations)
        + max((u.release_s for u in problem.units), default=0.0)
    )


# --------------------------------------------------------------------------- model


@dataclass
class _Slot:
    id: str
    kind: StationKind
    index: int  # among the slots of its kind


@dataclass
class _Model:
    p: PlanningProblem
    horizon: float
    floor: float
    m: pyo.ConcreteModel = field(init=False)

    def __post_init__(self) -> None:
        p = self.p
        self.cells: list[Cell] = list(p.allowed_cells)
        self.ops: list[Operation] = list(p.operations)
        self.op_by_id = {o.id: o for o in self.ops}
        kinds = {k.id: k for k in p.buildable_kinds}
        self.slots: list[_Slot] = []
        for k in kinds.values():
            n = sum(1 for o in self.ops if any(t == k.id for t, _ in p.options(o)))
            self.slots += [_Slot(f"{k.id}#{i}", k, i) for i in range(n)]
        self.slot_by_id = {s.id: s for s in self.slots}
        self.units: list[Unit] = [
            u
            for u in p.units
            if any(u.equipment_type == e for k in kinds.values() for e, _ in k.needs)
        ]
        self.transporters: list[Unit] = list(p.transporters)
        self.arcs: list[tuple[str, str]] = [
            (a, b)
            for asm in p.assemblies
            for a, b in itertools.permutations(asm.operations, 2)
            if asm.may_follow_directly(a, b)
        ]
        self.M = self.horizon + self._longest_lag()
        self._build()

    # helpers -----------------------------------------------------------------

    def _longest_lag(self) -> float:
        cells = [*self.cells, self.p.resource_area, *(u.cell for u in self.p.units)]
        cells += [t.cell for t in self.transporters]
        diameter = max(self.p.distance_m(a, b) for a in cells for b in cells)
        speeds = [u.speed_m_s for u in (*self.units, *self.transporters)] or [1.0]
        setup = max((k.setup_s for k in self.p.station_kinds), default=0.0)
        work = max((p for o in self.ops for _, p in o.options), default=0.0)
        return 2 * diameter / min(speeds) + setup + work + 1.0

    def slot_options(self, op: Operation) -> list[tuple[_Slot, float]]:
        times = dict(self.p.options(op))
        return [(s, times[s.kind.id]) for s in self.slots if s.kind.id in times]

    def uses(self, slot: _Slot, unit: Unit) -> bool:
        return any(e == unit.equipment_type for e, _ in slot.kind.needs)

    # building ----------------------------------------------------------------

    def _build(self) -> None:
        p, M, cs = self.p, self.M, self.p.cell_size_m
        m = pyo.ConcreteModel()
        self.m = m
        S = [s.id for s in self.slots]
        C = list(range(len(self.cells)))
        op_ids = [o.id for o in self.ops]
        T = [t.id for t in self.transporters]
        time_var = {"domain": pyo.NonNegativeReals, "bounds": (0, self.horizon)}
        m.Cmax = pyo.Var(domain=pyo.NonNegativeReals, bounds=(self.floor, self.horizon))
        m.used = pyo.Var(S, domain=pyo.Binary)
        m.w = pyo.Var(S, C, domain=pyo.Binary)
        m.u = pyo.Var(
            [(s.id, u.id) for s in self.slots for u in self.units if self.uses(s, u)],
            domain=pyo.Binary,
        )
        m.ss = pyo.Var(S, **time_var)
        m.ds = pyo.Var(S, **time_var)
        m.a = pyo.Var([(o.id, s.id) for o in self.ops for s, _ in self.slot_options(o)],
                      domain=pyo.Binary)  # fmt: skip
        m.st = pyo.Var(op_ids, **time_var)
        m.cell = pyo.Var(op_ids, C, domain=pyo.Binary)
        m.nxt = pyo.Var(self.arcs, domain=pyo.Binary)
        m.tn = pyo.Var(self.arcs, domain=pyo.Binary)
        m.v = pyo.Var([(a, b, t) for a, b in self.arcs for t in T], domain=pyo.Binary)
        m.ts = pyo.Var(self.arcs, **time_var)
        m.te = pyo.Var(self.arcs, **time_var)
        m.c = pyo.ConstraintList()
        add = m.c.add
        row = {c: self.cells[c][0] for c in C}
        col = {c: self.cells[c][1] for c in C}

        def proc(o: str):
            return sum(t * m.a[o, s.id] for s, t in self.slot_options(self.op_by_id[o]))

        self.end = {o: m.st[o] + proc(o) for o in op_ids}
        end = self.end
        # stations: one cell, exact equipment, ready, dissolve; symmetry by kind
        for s in self.slots:
            add(sum(m.w[s.id, c] for c in C) == m.used[s.id])
            for etype, n in s.kind.needs:
                units = [u for u in self.units if u.equipment_type == etype]
                add(sum(m.u[s.id, u.id] for u in units) == n * m.used[s.id])
            add(m.ds[s.id] >= m.ss[s.id] + s.kind.setup_s)
            add(m.ds[s.id] <= m.Cmax)
            if s.index > 0:
                prev = f"{s.kind.id}#{s.index - 1}"
                add(m.used[prev] >= m.used[s.id])
                add(m.ss[prev] <= m.ss[s.id] + M * (1 - m.used[s.id]))
            for u in self.units:
                if self.uses(s, u):
                    travel = sum(
                        m.w[s.id, c] * p.travel_s(u.speed_m_s, u.cell, self.cells[c]) for c in C
                    )
                    add(m.ss[s.id] >= u.release_s + travel - M * (1 - m.u[s.id, u.id]))
        # operations: one slot, release, within the station's working life
        for o in self.ops:
            opts = self.slot_options(o)
            add(sum(m.a[o.id, s.id] for s, _ in opts) == 1)
            add(m.st[o.id] >= o.release_s)
            add(m.Cmax >= end[o.id])
            for s, _ in opts:
                add(m.used[s.id] >= m.a[o.id, s.id])
                ready = m.ss[s.id] + s.kind.setup_s
                add(m.st[o.id] >= ready - M * (1 - m.a[o.id, s.id]))
                add(m.ds[s.id] >= end[o.id] - M * (1 - m.a[o.id, s.id]))
                for c in C:
                    add(m.cell[o.id, c] >= m.a[o.id, s.id] + m.w[s.id, c] - 1)
            add(sum(m.cell[o.id, c] for c in C) == 1)
        # two operations of different assemblies on one slot
        m.q = pyo.Var(
            [(a.id, b.id) for a, b in itertools.combinations(self.ops, 2)
             if a.assembly != b.assembly and self._share_slot(a, b)],
            domain=pyo.Binary,
        )  # fmt: skip
        for a_id, b_id in m.q.index_set():
            a, b = self.op_by_id[a_id], self.op_by_id[b_id]
            shared = {s.id for s, _ in self.slot_options(a)} & {
                s.id for s, _ in self.slot_options(b)
            }
            for s in shared:
                both = 2 - m.a[a_id, s] - m.a[b_id, s]
                add(m.st[b_id] >= end[a_id] - M * (1 - m.q[a_id, b_id]) - M * both)
                add(m.st[a_id] >= end[b_id] - M * m.q[a_id, b_id] - M * both)
        # assemblies: a path through their operations, precedence, transports
        R = {o: sum(row[c] * m.cell[o, c] for c in C) for o in op_ids}
        K = {o: sum(col[c] * m.cell[o, c] for c in C) for o in op_ids}
        m.TD = pyo.Var(self.arcs, domain=pyo.NonNegativeReals)
        for asm in p.assemblies:
            ids = list(asm.operations)
            arcs = [(a, b) for a, b in self.arcs if a in ids]
            add(sum(m.nxt[x] for x in arcs) == len(ids) - 1)
            for o in ids:
                outs = [m.nxt[x] for x in arcs if x[0] == o]
                ins = [m.nxt[x] for x in arcs if x[1] == o]
                if outs:
                    add(sum(outs) <= 1)
                if ins:
                    add(sum(ins) <= 1)
            for a, b in asm.precedence:
                add(m.st[b] >= end[a])
        for a, b in self.arcs:
            add(m.st[b] >= end[a] - M * (1 - m.nxt[a, b]))
            for sr, sc in itertools.product((1, -1), repeat=2):
                add(m.TD[a, b] >= sr * (R[b] - R[a]) + sc * (K[b] - K[a]))
            for c in C:
                add(m.tn[a, b] >= m.nxt[a, b] + m.cell[a, c] - m.cell[b, c] - 1)
            add(sum(m.v[a, b, t] for t in T) == m.tn[a, b])
            add(m.ts[a, b] >= end[a] - M * (1 - m.tn[a, b]))
            add(m.st[b] >= m.te[a, b] - M * (1 - m.tn[a, b]))
            for t in self.transporters:
                from_start = sum(
                    m.cell[a, c] * p.travel_s(t.speed_m_s, t.cell, self.cells[c]) for c in C
                )
                add(m.ts[a, b] >= t.release_s + from_start - M * (1 - m.v[a, b, t.id]))
                add(m.te[a, b] >= m.ts[a, b] + m.TD[a, b] * cs / t.speed_m_s
                    - M * (1 - m.v[a, b, t.id]))  # fmt: skip
        # transporters: one load at a time, empty trips between loads
        pairs = list(itertools.combinations(self.arcs, 2)) if T else []
        m.tq = pyo.Var(range(len(pairs)), domain=pyo.Binary)
        m.ED = pyo.Var(range(len(pairs)), [0, 1], domain=pyo.NonNegativeReals)
        self.transport_pairs = pairs
        for i, (x, y) in enumerate(pairs):
            # ED[i,0]: drop-off of x to pick-up of y; ED[i,1]: drop-off of y to pick-up of x
            for sr, sc in itertools.product((1, -1), repeat=2):
                add(m.ED[i, 0] >= sr * (R[y[0]] - R[x[1]]) + sc * (K[y[0]] - K[x[1]]))
                add(m.ED[i, 1] >= sr * (R[x[0]] - R[y[1]]) + sc * (K[x[0]] - K[y[1]]))
            for t in self.transporters:
                both = 2 - m.v[(*x, t.id)] - m.v[(*y, t.id)]
                add(m.ts[y] >= m.te[x] + m.ED[i, 0] * cs / t.speed_m_s
                    - M * (1 - m.tq[i]) - M * both)  # fmt: skip
                add(m.ts[x] >= m.te[y] + m.ED[i, 1] * cs / t.speed_m_s - M * m.tq[i] - M * both)
        # slot pairs: before, after, or side by side with no shared unit or cell
        spairs = [(s, r) for s, r in itertools.permutations(self.slots, 2)]
        m.b = pyo.Var([(s.id, r.id) for s, r in spairs], domain=pyo.Binary)
        m.D = pyo.Var([(s.id, r.id) for s, r in spairs], domain=pyo.NonNegativeReals)
        srow = {s: sum(row[c] * m.w[s, c] for c in C) for s in S}
        scol = {s: sum(col[c] * m.w[s, c] for c in C) for s in S}
        for s, r in spairs:
            sid, rid = s.id, r.id
            add(m.ss[rid] >= m.ds[sid] - M * (1 - m.b[sid, rid]))
            for sr, sc in itertools.product((1, -1), repeat=2):
                add(m.D[sid, rid] >= sr * (srow[rid] - srow[sid]) + sc * (scol[rid] - scol[sid]))
            if sid < rid:
                add(m.b[sid, rid] + m.b[rid, sid] <= 1)
                apart = m.b[sid, rid] + m.b[rid, sid]
                for c in C:
                    add(m.w[sid, c] + m.w[rid, c] <= 1 + apart)
                for u in self.units:
                    if self.uses(s, u) and self.uses(r, u):
                        add(m.u[sid, u.id] + m.u[rid, u.id] <= 1 + apart)
            for u in self.units:
                if self.uses(s, u) and self.uses(r, u):
                    off = 3 - m.b[sid, rid] - m.u[sid, u.id] - m.u[rid, u.id]
                    add(m.ss[rid] >= m.ds[sid] + m.D[sid, rid] * cs / u.speed_m_s - M * off)
        m.obj = pyo.Objective(expr=m.Cmax)

    def _share_slot(self, a: Operation, b: Operation) -> bool:
        ka = {k for k, _ in self.p.options(a)}
        return any(k in ka for k, _ in self.p.options(b))

    # warm start --------------------------------------------------------------

    def set_start(self, schedule: Schedule) -> bool:
        """Give every variable the value the schedule implies (a MIP start)."""
        m, p = self.m, self.p
        cell_index = {c: i for i, c in enumerate(self.cells)}
        ops = {o.id: o for o in schedule.operations if o.id in self.op_by_id}
        if len(ops) != len(self.ops):
            return False
        by_station: dict[str, list[PlannedOperation]] = {}
        for o in ops.values():
            by_station.setdefault(o.station, []).append(o)
        slot_of: dict[str, _Slot] = {}
        for kind in p.buildable_kinds:
            mine = sorted(
                (s for s in schedule.stations if s.station_type == kind.id and s.id in by_station),
                key=lambda s: s.setup_start_s,
            )
            free = [s for s in self.slots if s.kind.id == kind.id]
            if len(mine) > len(free):
                return False
            slot_of.update({st.id: sl for st, sl in zip(mine, free, strict=False)})
        for v in m.component_data_objects(pyo.Var):
            v.set_value(0, skip_validation=True)
        for slot in self.slots:
            m.ds[slot.id].set_value(slot.kind.setup_s)
        st_data = {s.id: s for s in schedule.stations}
        times: dict[str, tuple[float, float]] = {}  # slot -> (setup start, dissolve)
        for st_id, slot in slot_of.items():
            st = st_data[st_id]
            if tuple(st.cell) not in cell_index:
                return False
            last = max(o.end_s for o in by_station[st_id])
            times[slot.id] = (st.setup_start_s, max(last, st.ready_s))
            m.used[slot.id].set_value(1)
            m.w[slot.id, cell_index[tuple(st.cell)]].set_value(1)
            for u in st.equipment:
                if (slot.id, u) in m.u:
                    m.u[slot.id, u].set_value(1)
            m.ss[slot.id].set_value(st.setup_start_s)
            m.ds[slot.id].set_value(times[slot.id][1])
        for o in ops.values():
            slot = slot_of.get(o.station)
            if slot is None or (o.id, slot.id) not in m.a:
                return False
            m.a[o.id, slot.id].set_value(1)
            m.st[o.id].set_value(o.start_s)
            m.cell[o.id, cell_index[tuple(st_data[o.station].cell)]].set_value(1)
        makespan = max(o.end_s for o in ops.values())
        m.Cmax.set_value(max(makespan, self.floor))
        for (a, b), q in m.q.items():
            q.set_value(1 if ops[a].start_s <= ops[b].start_s else 0)
        cell_of = {o: tuple(st_data[r.station].cell) for o, r in ops.items()}
        transport_of = {}
        for tr in schedule.transports:
            transport_of.setdefault(tr.assembly, []).append(tr)
        for asm in p.assemblies:
            seq = sorted(asm.operations, key=lambda o: ops[o].start_s)
            for a, b in itertools.pairwise(seq):
                if (a, b) not in m.nxt:
                    return False
                m.nxt[a, b].set_value(1)
                if cell_of[a] != cell_of[b]:
                    m.tn[a, b].set_value(1)
                    tr = min(
                        transport_of.get(asm.id, []),
                        key=lambda t, e=ops[a].end_s: abs(t.start_s - e),
                        default=None,
                    )
                    if tr is None or (a, b, tr.transporter) not in m.v:
                        return False
                    m.v[a, b, tr.transporter].set_value(1)
                    m.ts[a, b].set_value(tr.start_s)
                    m.te[a, b].set_value(tr.end_s)
        for i, (x, y) in enumerate(self.transport_pairs):
            m.tq[i].set_value(1 if m.ts[x].value <= m.ts[y].value else 0)
            m.ED[i, 0].set_value(p.cells_apart(cell_of[x[1]], cell_of[y[0]]))
            m.ED[i, 1].set_value(p.cells_apart(cell_of[y[1]], cell_of[x[0]]))
        for (s, r), b in m.b.items():
            if s in times and r in times:
                b.set_value(1 if times[s][1] <= times[r][0] + 1e-6 else 0)
            # an unused slot has no cell: its row and column expressions are 0
            m.D[s, r].set_value(p.cells_apart(self._slot_cell(s) or (0, 0),
                                              self._slot_cell(r) or (0, 0)))  # fmt: skip
        for a, b in self.arcs:
            m.TD[a, b].set_value(p.cells_apart(cell_of[a], cell_of[b]))
        for s in self.slots:
            for r in self.slots:
                if s.id < r.id and m.b[s.id, r.id].value and m.b[r.id, s.id].value:
                    m.b[r.id, s.id].set_value(0)
        return True

    def _slot_cell(self, slot_id: str) -> Cell | None:
        for c, cell in enumerate(self.cells):
            if (self.m.w[slot_id, c].value or 0) > 0.5:
                return cell
        return None

    # extraction --------------------------------------------------------------

    def extract(self) -> Schedule:
        """The solution's decisions, re-timed to their earliest times."""
        m = self.m
        on = {}  # op -> slot
        for (o, s), var in m.a.items():
            if (var.value or 0) > 0.5:
                on[o] = s
        stations = sorted({s for s in on.values()}, key=lambda s: (m.ss[s].value, s))
        cell = {s: self._slot_cell(s) for s in stations}
        units = {
            s: [u.id for u in self.units if (s, u.id) in m.u and (m.u[s, u.id].value or 0) > 0.5]
            for s in stations
        }
        start = {o: m.st[o].value for o in on}
        carrier: dict[tuple[str, str], str] = {}
        for (a, b, t), var in m.v.items():
            if (var.value or 0) > 0.5:
                carrier[a, b] = t
        plan = _Decisions(
            problem=self.p,
            slot_kind={s: self.slot_by_id[s].kind for s in stations},
            cell=cell,
            units=units,
            on=on,
            order_hint=start,
            station_hint={s: m.ss[s].value for s in stations},
            carrier=carrier,
            transport_hint={x: m.ts[x].value for x in carrier},
        )
        return plan.retime()


# ------------------------------------------------------------------------ re-timing


@dataclass
class _Decisions:
    """Assignment, cells, units and orders of a solution; `retime` gives exact times."""

    problem: PlanningProblem
    slot_kind: dict[str, StationKind]
    cell: dict[str, Cell]
    units: dict[str, list[str]]
    on: dict[str, str]  # operation -> station
    order_hint: dict[str, float]  # operation -> start (orders on stations and assemblies)
    station_hint: dict[str, float]  # station -> setup start (orders of units and cells)
    carrier: dict[tuple[str, str], str]  # (op, next op) -> transporter
    transport_hint: dict[tuple[str, str], float]

    def retime(self) -> Schedule:
        p = self.problem
        ops = {o.id: o for o in p.operations}
        stations = list(self.slot_kind)
        by_hint = sorted(stations, key=lambda s: (self.station_hint[s], s))
        names = {s: f"S{i + 1}_{self.slot_kind[s].id}" for i, s in enumerate(by_hint)}
        proc = {o: p.operation_by_id[o].time_on(self.slot_kind[s].id) for o, s in self.on.items()}
        unit_by_id = p.unit_by_id
        # sequences
        unit_seq: dict[str, list[str]] = {}
        for s in by_hint:
            for u in self.units[s]:
                unit_seq.setdefault(u, []).append(s)
        cell_seq: dict[Cell, list[str]] = {}
        for s in by_hint:
            cell_seq.setdefault(self.cell[s], []).append(s)
        station_ops = {s: [] for s in stations}
        for o in sorted(self.on, key=lambda o: (self.order_hint[o], o)):
            station_ops[self.on[o]].append(o)
        asm_seq = {
            a.id: sorted(a.operations, key=lambda o: (self.order_hint[o], o)) for a in p.assemblies
        }
        legs = [
            (a, b)
            for seq in asm_seq.values()
            for a, b in itertools.pairwise(seq)
            if self.cell[self.on[a]] != self.cell[self.on[b]]
        ]
        carrier = {}
        for leg in legs:
            carrier[leg] = self.carrier.get(leg) or p.transporters[0].id
        hint = {leg: self.transport_hint.get(leg, self.order_hint[leg[0]]) for leg in legs}
        t_seq: dict[str, list[tuple[str, str]]] = {}
        for leg in sorted(legs, key=lambda x: (hint[x], x)):
            t_seq.setdefault(carrier[leg], []).append(leg)
        inbound = {b: (a, b) for a, b in legs}
        prev_in_asm = {b: a for seq in asm_seq.values() for a, b in itertools.pairwise(seq)}
        prev_on_station = {b: a for seq in station_ops.values() for a, b in itertools.pairwise(seq)}
        # earliest times by fixpoint (all lags are non-negative; orders are acyclic)
        ss = dict.fromkeys(stations, 0.0)
        st = dict.fromkeys(self.on, 0.0)
        ts = dict.fromkeys(legs, 0.0)

        def end(o: str) -> float:
            return st[o] + proc[o]

        def ready(s: str) -> float:
            return ss[s] + self.slot_kind[s].setup_s

        def dissolve(s: str) -> float:
            return max([ready(s), *(end(o) for o in station_ops[s])])

        def te(leg: tuple[str, str]) -> float:
            t = unit_by_id[carrier[leg]]
            a, b = leg
            return ts[leg] + p.travel_s(t.speed_m_s, self.cell[self.on[a]], self.cell[self.on[b]])

        for _ in range(10 * (len(stations) + len(st) + len(legs)) + 10):
            changed = False
            for s in by_hint:
                new = 0.0
                for u_id in self.units[s]:
                    u = unit_by_id[u_id]
                    seq = unit_seq[u_id]
                    i = seq.index(s)
                    if i == 0:
                        new = max(new, u.release_s + p.travel_s(u.speed_m_s, u.cell, self.cell[s]))
                    else:
                        prev = seq[i - 1]
                        trip = p.travel_s(u.speed_m_s, self.cell[prev], self.cell[s])
                        new = max(new, dissolve(prev) + trip)
                seq = cell_seq[self.cell[s]]
                i = seq.index(s)
                if i > 0:
                    new = max(new, dissolve(seq[i - 1]))
                if new > ss[s] + 1e-9:
                    ss[s], changed = new, True
            for o in st:
                s = self.on[o]
                new = max(ops[o].release_s, ready(s))
                if o in prev_on_station:
                    new = max(new, end(prev_on_station[o]))
                if o in inbound:
                    new = max(new, te(inbound[o]))
                elif o in prev_in_asm:
                    new = max(new, end(prev_in_asm[o]))
                if new > st[o] + 1e-9:
                    st[o], changed = new, True
            for t_id, seq in t_seq.items():
                t = unit_by_id[t_id]
                place, free = t.cell, t.release_s
                for leg in seq:
                    pick = self.cell[self.on[leg[0]]]
                    new = max(end(leg[0]), free + p.travel_s(t.speed_m_s, place, pick))
                    if new > ts[leg] + 1e-9:
                        ts[leg], changed = new, True
                    place, free = self.cell[self.on[leg[1]]], te(leg)
            if not changed:
                break
        else:
            raise RuntimeError("the MILP's orders are cyclic; cannot re-time the solution")
        return self._schedule(names, ss, st, ts, carrier, unit_seq, station_ops, proc, legs)

    def _schedule(self, names, ss, st, ts, carrier, unit_seq, station_ops, proc, legs):
        p = self.problem
        ops = p.operation_by_id
        r = lambda x: round(x, 6)  # noqa: E731
        stations, moves = [], []
        for s, name in sorted(names.items(), key=lambda x: x[1]):
            kind = self.slot_kind[s]
            ready = ss[s] + kind.setup_s
            last = max([ready, *(st[o] + proc[o] for o in station_ops[s])])
            stations.append(
                PlannedStation(name, kind.id, self.cell[s], list(self.units[s]), r(ss[s]),
                               r(ready), r(last))
            )  # fmt: skip
        for u_id, seq in unit_seq.items():
            u = p.unit_by_id[u_id]
            place = u.cell
            for s in seq:
                trip = p.travel_s(u.speed_m_s, place, self.cell[s])
                moves.append(PlannedMove(u_id, names[s], place, self.cell[s], r(ss[s] - trip),
                                         r(ss[s])))  # fmt: skip
                place = self.cell[s]
        operations = [
            PlannedOperation(o, ops[o].assembly, ops[o].order, ops[o].operation_type,
                             names[self.on[o]], r(st[o]), r(st[o] + proc[o]))
            for o in sorted(st, key=lambda o: (st[o], o))
        ]  # fmt: skip
        transports = []
        for leg in sorted(legs, key=lambda x: ts[x]):
            a, b = leg
            t = p.unit_by_id[carrier[leg]]
            fc, tc = self.cell[self.on[a]], self.cell[self.on[b]]
            transports.append(
                PlannedTransport(ops[a].assembly, t.id, fc, tc, r(ts[leg]),
                                 r(ts[leg] + p.travel_s(t.speed_m_s, fc, tc)))
            )  # fmt: skip
        makespan = max(o.end_s for o in operations)
        return Schedule(
            case=p.name, status="feasible", makespan_s=makespan, lower_bound_s=None, gap=None,
            solve_time_s=0.0, solver=_solver_info(), stations=stations, operations=operations,
            transports=transports, equipment_moves=moves,
        )  # fmt: skip
