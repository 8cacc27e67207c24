"""Lower bounds on the makespan of a `PlanningProblem` (Pyomo + HiGHS).

Every part is a bound on its own; `lower_bound` returns their maximum and each part:

* `release`: no open operation starts before its release (order start or `now`), and
  frozen operations end where they end.
* `chain`: per assembly, its operations never overlap, so it needs its release and first
  formation, the sum of its shortest processing times, and one station change per extra
  station it must visit (each change costs at least the shortest transport between two
  station cells or, in the same cell, the new station's setup); also, per operation,
  its earliest start on any capable station type plus the work of everything after it.
* `work`: at most L stations exist at once (L: the largest set of stations the equipment
  and the cells allow together); each station holds its slot from its setup start to its
  last operation's end, so L * (C - a0) >= total shortest work + setups, where the setups
  are at least those of a set of station types covering every operation, and at least L
  times the least setup time (N stations fill at most min(N, L) slots, each of which
  starts with a setup); a0 is the earliest setup start.
* `equipment-limited`: a station type needing k units of a type with n units has at most
  floor(n / k) instances at once; operations only it can do need its ready time plus
  their work spread over those instances.
* `scarce-equipment`: per equipment type e, the stations needing e coexist at most
  m = floor(n_e / least need) at a time (m = 1: they form one machine), so the operations
  that only such stations can do are processed at most m at a time; any subset of them
  whose heads (earliest starts, from the assembly's start and its ancestors' shortest
  work) are >= h and tails (its descendants' shortest work) >= t is processed inside
  [h, C - t]: C >= h + t + work / m. On one machine (m = 1, from scratch), every further
  station of those types that the subset needs (at least the largest set of its
  operations with pairwise disjoint station types) sets up inside [h, C - t] too.
* `assignment-lp`: a linear programme (operations fractionally assigned to station
  types) that combines all of this: chains and tails per operation with its station
  type's ready time, per equipment type the unit time that stations of each type hold
  (setup and work, times units needed) against that type's units' time from their
  earliest arrival to C, per station type its instance limit, and the L cells/slots.
* `station-sharing` (`sharing_bound.py`): the setups of every station that the
  operations' time windows force, not of one set cover: for a trial makespan, stations
  are paths of operations that fit one after the other in their windows; an LP with
  cuts refutes makespans whose stations cannot fit the L slots and the units' time.

Formation: a station type's earliest setup start at a cell is when its last needed unit
can arrive there (the n-th nearest unit of each needed type, for n units needed); its
earliest ready time adds the setup time; the earliest over all allowed cells counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import pyomo.environ as pyo
from pyomo.contrib.appsi.base import Results
from pyomo.contrib.appsi.solvers import Highs

from lmas_kg.planning.problem import Operation, PlanningProblem, StationKind
from lmas_kg.planning.sharing_bound import station_sharing_bound


@dataclass(frozen=True)
class BoundReport:
    value: float
    parts: dict[str, float] = field(default_factory=dict)

    def __float__(self) -> float:
        return float(self.value)


def lower_bound(
    problem: PlanningProblem,
    *,
    use_lp: bool = True,
    time_limit_s: float = 20.0,
    mip_time_s: float = 0.0,
    ceiling_s: float | None = None,
) -> BoundReport:
    """The best lower bound on the makespan, and every part it is the maximum of.

    `ceiling_s` (a known makespan, e.g. the first plan's) caps the bisection of the
    `station-sharing` part; without it the part searches up to 1.25 x the other parts."""
    b = _Bounds(problem)
    parts = {
        "release": b.release_bound(),
        "chain": b.chain_bound(),
        "work": b.work_bound(),
        "equipment-limited": b.equipment_limited_bound(),
        "scarce-equipment": b.scarce_equipment_bound(),
    }
    if use_lp and b.open_ops:
        parts["assignment-lp"] = b.assignment_lp_bound(max(parts.values()), time_limit_s)
        if mip_time_s > 0:
            parts["assignment-mip"] = b.assignment_lp_bound(
                max(parts.values()), min(time_limit_s, mip_time_s), integer_types=True
            )
    if use_lp and b.open_ops:
        floor = max(parts.values())
        ceiling = ceiling_s if ceiling_s is not None else 1.25 * floor
        parts["station-sharing"] = station_sharing_bound(b, floor, ceiling, 0.5 * time_limit_s)
    return BoundReport(max(parts.values()), parts)


# ---------------------------------------------------------------- small exact IPs


def _solve(model: pyo.ConcreteModel, time_limit_s: float = 10.0) -> Results:
    """Solve with HiGHS (appsi) on one thread; the results carry bounds even without a solution."""
    solver = Highs()
    solver.config.time_limit = time_limit_s
    solver.config.load_solution = False
    solver.highs_options = {"threads": 1, "output_flag": False}
    return solver.solve(model)


def max_coexisting_stations(problem: PlanningProblem, kinds: list[StationKind]) -> int:
    """L: the most stations the equipment and the station cells allow at the same time."""
    if not kinds:
        return 0
    m = pyo.ConcreteModel()
    m.y = pyo.Var(range(len(kinds)), domain=pyo.NonNegativeIntegers)
    types = sorted({e for k in kinds for e, _ in k.needs})
    m.eq = pyo.ConstraintList()
    for e in types:
        use = [n * m.y[i] for i, k in enumerate(kinds) for t, n in k.needs if t == e]
        m.eq.add(sum(use) <= problem.unit_count.get(e, 0))
    m.eq.add(sum(m.y.values()) <= len(problem.allowed_cells))
    m.obj = pyo.Objective(expr=sum(m.y.values()), sense=pyo.maximize)
    res = _solve(m)
    if res.best_objective_bound is None or not math.isfinite(res.best_objective_bound):
        return min(len(problem.allowed_cells), len(problem.units))
    return math.floor(res.best_objective_bound + 1e-6)


def min_cover(option_sets: list[set[str]], weight: dict[str, float]) -> float:
    """The least total weight of station types such that each set holds one of them."""
    kinds = sorted({k for s in option_sets for k in s})
    if not option_sets or any(not s for s in option_sets):
        return 0.0 if not option_sets else math.inf
    m = pyo.ConcreteModel()
    m.z = pyo.Var(kinds, domain=pyo.Binary)
    m.cover = pyo.ConstraintList()
    for s in {frozenset(s) for s in option_sets}:
        m.cover.add(sum(m.z[k] for k in s) >= 1)
    m.obj = pyo.Objective(expr=sum(weight[k] * m.z[k] for k in kinds))
    res = _solve(m)
    bound = res.best_objective_bound
    return 0.0 if bound is None or not math.isfinite(bound) else max(0.0, bound - 1e-6)


def _packing(option_sets: list[set[str]]) -> int:
    """The size of a greedy family of pairwise disjoint sets: at most the fewest station
    types covering all the sets (each type covers at most one set of the family)."""
    used: set[str] = set()
    n = 0
    for s in sorted(option_sets, key=len):
        if not (s & used):
            used |= s
            n += 1
    return n


# ------------------------------------------------------------------------ bounds


class _Bounds:
    def __init__(self, problem: PlanningProblem) -> None:
        self.p = problem
        self.state = problem.state
        self.now = problem.state.now_s
        self.open_ops: list[Operation] = problem.open_operations
        self.kinds = {k.id: k for k in problem.buildable_kinds}

    # formation ---------------------------------------------------------------

    def _unit_avail(self) -> list[tuple[str, tuple[int, int], float, float]]:
        """(type, cell, free from, speed) of each station-building unit."""
        standing = {
            u: s.cell
            for s in self.state.stations.values()
            if s.dissolve_s is None
            for u in s.equipment
        }
        out = []
        for u in self.p.units:
            if u.id in standing:  # free only when its station dissolves, at its cell
                out.append((u.equipment_type, standing[u.id], max(self.now, u.release_s), 1.0))
            else:
                out.append((u.equipment_type, u.cell, max(self.now, u.release_s), u.speed_m_s))
        return out

    @cached_property
    def unit_arrival(self) -> dict[str, float]:
        """Per unit, the earliest it can be at any station cell."""
        out = {}
        for (etype, cell, free, speed), u in zip(self._unit_avail(), self.p.units, strict=True):
            del etype
            out[u.id] = free + min(
                (self.p.travel_s(speed, cell, c) for c in self.p.allowed_cells), default=0.0
            )
        return out

    @cached_property
    def setup_start(self) -> dict[str, float]:
        """Per station type, its earliest setup start anywhere (its last unit's arrival)."""
        avail = self._unit_avail()
        out: dict[str, float] = {}
        for kind in self.kinds.values():
            best = math.inf
            for c in self.p.allowed_cells:
                last = 0.0
                for etype, n in kind.needs:
                    times = sorted(
                        free + self.p.travel_s(speed, cell, c)
                        for t, cell, free, speed in avail
                        if t == etype
                    )
                    last = max(last, times[n - 1] if len(times) >= n else math.inf)
                best = min(best, last)
            out[kind.id] = best
        return out

    @cached_property
    def ready(self) -> dict[str, float]:
        """Per station type, the earliest an instance can be ready (or a standing one is)."""
        out = {k: self.setup_start[k] + kind.setup_s for k, kind in self.kinds.items()}
        for s in self.state.stations.values():
            if s.dissolve_s is None and s.accepts_new_work and s.station_type in out:
                out[s.station_type] = min(out[s.station_type], max(self.now, s.ready_s))
        return out

    def options(self, op: Operation) -> list[tuple[str, float]]:
        return [(k, p) for k, p in op.options if k in self.kinds]

    def p_min(self, op: Operation) -> float:
        return min((p for _, p in self.options(op)), default=math.inf)

    def est(self, op: Operation) -> float:
        """Earliest start of an open operation: release and a capable station ready."""
        start = max(op.release_s, self.now, self._frozen_end(op.assembly))
        return max(start, min((self.ready[k] for k, _ in self.options(op)), default=math.inf))

    def _frozen_end(self, assembly: str) -> float:
        ends = [
            f.end_s for f in self.state.operations.values() if f.id.startswith(f"{assembly}-OP-")
        ]
        return max(ends, default=0.0)

    @cached_property
    def switch_s(self) -> float:
        """The least time a change of station costs an assembly (transport or new setup)."""
        cells = self.p.allowed_cells
        speed = max((t.speed_m_s for t in self.p.transporters), default=0.0)
        hop = math.inf
        if speed > 0 and len(cells) > 1:
            hop = (
                min(self.p.distance_m(a, b) for i, a in enumerate(cells) for b in cells[i + 1 :])
                / speed
            )
        setup = min((k.setup_s for k in self.kinds.values()), default=0.0)
        return min(hop, setup)

    # closed-form parts -------------------------------------------------------

    def release_bound(self) -> float:
        ends = [f.end_s for f in self.state.operations.values()]
        starts = [self.est(o) + self.p_min(o) for o in self.open_ops]
        return max([0.0, *ends, *starts])

    def assembly_ops(self) -> dict[str, list[Operation]]:
        out: dict[str, list[Operation]] = {}
        for o in self.open_ops:
            out.setdefault(o.assembly, []).append(o)
        return out

    def assembly_start(self, assembly: str, ops: list[Operation]) -> float:
        """The earliest the assembly's next open operation can start."""
        asm = self.p.assembly_by_id[assembly]
        ids = {o.id for o in ops}
        first = [o for o in ops if not (asm.predecessors[o.id] & ids)]
        return min(self.est(o) for o in first)

    def switch_cost(self, ops: list[Operation]) -> float:
        """Unavoidable station changes of one assembly times the least cost of one."""
        sets = [{k for k, _ in self.options(o)} for o in ops]
        changes = min_cover(sets, dict.fromkeys(self.kinds, 1.0)) - 1.0
        return max(0.0, math.ceil(changes - 1e-6)) * self.switch_s

    @cached_property
    def switches(self) -> dict[str, float]:
        return {a: self.switch_cost(ops) for a, ops in self.assembly_ops().items()}

    def chain_bound(self) -> float:
        best = 0.0
        for a, ops in self.assembly_ops().items():
            asm = self.p.assembly_by_id[a]
            work = sum(self.p_min(o) for o in ops)
            best = max(best, self.assembly_start(a, ops) + work + self.switches[a])
            by_id = {o.id: o for o in ops}
            for o in ops:
                tail = sum(self.p_min(by_id[d]) for d in asm.descendants[o.id] if d in by_id)
                best = max(best, self.est(o) + self.p_min(o) + tail)
        return best

    @cached_property
    def slots(self) -> int:
        return max_coexisting_stations(self.p, list(self.kinds.values()))

    def instances(self, kind: StationKind) -> int:
        """At most this many stations of `kind` at once (its scarcest equipment, and L)."""
        limit = min(self.p.unit_count.get(e, 0) // n for e, n in kind.needs) if kind.needs else 0
        if not kind.needs:
            limit = len(self.p.allowed_cells)
        return max(0, min(limit, self.slots))

    def work_bound(self) -> float:
        if not self.open_ops or self.slots <= 0:
            return 0.0
        work = sum(self.p_min(o) for o in self.open_ops)
        if self.state.is_empty:
            sets = [{k for k, _ in self.options(o)} for o in self.open_ops]
            cover = min_cover(sets, {k: kind.setup_s for k, kind in self.kinds.items()})
            # N stations use at most min(N, L) slots, each holding a setup: whatever N,
            # C - a0 >= (W + max(cover, L * least setup)) / L
            least = min(self.kinds[k].setup_s for s in sets for k in s)
            setups = max(cover, self.slots * least)
            a0 = min(self.setup_start.values())
        else:
            setups, a0 = 0.0, self.now
        return a0 + (work + setups) / self.slots

    def equipment_limited_bound(self) -> float:
        best = 0.0
        for kid, kind in self.kinds.items():
            only = [o for o in self.open_ops if [k for k, _ in self.options(o)] == [kid]]
            m = self.instances(kind)
            if only and m > 0:
                work = sum(self.p_min(o) for o in only)
                best = max(best, self.ready[kid] + work / m)
        return best

    def heads_tails(self) -> dict[str, tuple[float, float]]:
        """Per open operation: earliest start (head) and the least work after it (tail)."""
        out: dict[str, tuple[float, float]] = {}
        for a, ops in self.assembly_ops().items():
            asm = self.p.assembly_by_id[a]
            by_id = {o.id: o for o in ops}
            start = self.assembly_start(a, ops)
            for o in ops:
                before = sum(self.p_min(by_id[x]) for x in asm.ancestors[o.id] if x in by_id)
                after = sum(self.p_min(by_id[x]) for x in asm.descendants[o.id] if x in by_id)
                out[o.id] = (max(self.est(o), start + before), after)
        return out

    def scarce_equipment_bound(self) -> float:
        if not self.open_ops:
            return 0.0
        ht = self.heads_tails()
        best = 0.0
        etypes = sorted({e for kind in self.kinds.values() for e, _ in kind.needs})
        for e in etypes:
            need = {k: n for k, kind in self.kinds.items() for t, n in kind.needs if t == e}
            m = min(self.slots, self.p.unit_count.get(e, 0) // min(need.values()))
            if m <= 0:
                continue
            ops = [
                o
                for o in self.open_ops
                if self.options(o) and all(k in need for k, _ in self.options(o))
            ]
            if not ops:
                continue
            heads = sorted({ht[o.id][0] for o in ops})
            tails = sorted({ht[o.id][1] for o in ops})
            least_setup = min(self.kinds[k].setup_s for o in ops for k, _ in self.options(o))
            for h in heads:
                for t in tails:
                    sub = [o for o in ops if ht[o.id][0] >= h and ht[o.id][1] >= t]
                    if not sub:
                        break
                    value = h + t + sum(self.p_min(o) for o in sub) / m
                    if m == 1 and self.state.is_empty:
                        value += (_packing([{k for k, _ in self.options(o)} for o in sub]) - 1) * (
                            least_setup
                        )
                    best = max(best, value)
        return best

    # the assignment LP -------------------------------------------------------

    def assignment_lp_bound(
        self, floor_s: float, time_limit_s: float, integer_types: bool = False
    ) -> float:
        """min C over fractional assignments (see the module docstring); >= floor_s.

        With `integer_types` the station types used (`y`) are binary: a MIP whose dual
        bound (not necessarily its optimum) is returned, valid whenever HiGHS stops."""
        p, ops = self.p, self.open_ops
        pairs = [(o.id, k, t) for o in ops for k, t in self.options(o)]
        m = pyo.ConcreteModel()
        m.makespan = pyo.Var(domain=pyo.NonNegativeReals)
        m.x = pyo.Var([(o, k) for o, k, _ in pairs], bounds=(0, 1))
        if integer_types:
            m.y = pyo.Var(list(self.kinds), domain=pyo.Binary)
        else:
            m.y = pyo.Var(list(self.kinds), bounds=(0, 1))
        m.c = pyo.ConstraintList()
        m.c.add(m.makespan >= floor_s)
        by_op: dict[str, list[tuple[str, float]]] = {}
        by_kind: dict[str, list[tuple[str, float]]] = {k: [] for k in self.kinds}
        for o, k, t in pairs:
            by_op.setdefault(o, []).append((k, t))
            by_kind[k].append((o, t))
        work = {o: sum(t * m.x[o, k] for k, t in by_op[o]) for o in by_op}
        for o in ops:
            m.c.add(sum(m.x[o.id, k] for k, _ in by_op[o.id]) == 1)
            for k, _ in by_op[o.id]:
                m.c.add(m.y[k] >= m.x[o.id, k])
        # chains: per assembly, and per operation its ready time plus its tail
        for a, a_ops in self.assembly_ops().items():
            asm = p.assembly_by_id[a]
            ids = {o.id for o in a_ops}
            total = sum(work[o.id] for o in a_ops)
            m.c.add(m.makespan >= self.assembly_start(a, a_ops) + total + self.switches[a])
            for o in a_ops:
                start = sum(max(self.ready[k], self.est(o)) * m.x[o.id, k] for k, _ in by_op[o.id])
                tail = sum(work[d] for d in asm.descendants[o.id] if d in ids)
                m.c.add(m.makespan >= start + work[o.id] + tail)
        # station time: setup + work held per station type
        held = {
            k: kind.setup_s * (1 if self.state.is_empty else 0) * m.y[k]
            + sum(t * m.x[o, k] for o, t in by_kind[k])
            for k, kind in self.kinds.items()
        }
        # per equipment type: units' time from their earliest arrival to C
        for etype in sorted({e for kind in self.kinds.values() for e, _ in kind.needs}):
            arrivals = [self.unit_arrival[u.id] for u in p.units_of_type(etype)]
            capacity = sum(m.makespan - min(a, floor_s) for a in arrivals)
            use = [
                n * held[k] for k, kind in self.kinds.items() for e, n in kind.needs if e == etype
            ]
            m.c.add(sum(use) <= capacity)
        # per station type: its instance limit, from its ready time on
        for k, kind in self.kinds.items():
            n = self.instances(kind)
            if by_kind[k]:
                lanes = n * m.makespan - n * min(self.ready[k], floor_s) * m.y[k]
                m.c.add(sum(t * m.x[o, k] for o, t in by_kind[k]) <= lanes)
        # slots: at most L stations at once
        a0 = min(self.setup_start.values()) if self.state.is_empty else self.now
        m.c.add(sum(held.values()) <= self.slots * (m.makespan - min(a0, floor_s)))
        m.obj = pyo.Objective(expr=m.makespan)
        res = _solve(m, time_limit_s)
        bound = res.best_objective_bound
        if bound is None or not math.isfinite(bound):
            return floor_s
        return max(floor_s, bound - 1e-6 * max(1.0, abs(bound)))
