"""The quantities every lower bound reads, derived once from a `PlanningProblem`.

Formation: a station type's earliest setup start at a cell is when its last needed unit
can arrive there (the n-th nearest unit of each needed type, for n units needed); its
earliest ready time adds the setup time; the earliest over all allowed cells counts.
Also here: the small exact IPs these quantities need (L, the fewest station types that
cover a set of operations), solved by HiGHS through Pyomo's `appsi` interface.
"""

from __future__ import annotations

import math
from functools import cached_property

import pyomo.environ as pyo
from pyomo.contrib.appsi.base import Results
from pyomo.contrib.appsi.solvers import Highs

from lmas_kg.planning.problem import Operation, PlanningProblem, StationKind


def solve_highs(model: pyo.ConcreteModel, time_limit_s: float = 10.0) -> Results:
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
    res = solve_highs(m)
    bound: float | None = res.best_objective_bound
    if bound is None or not math.isfinite(bound):
        return min(len(problem.allowed_cells), len(problem.units))
    return math.floor(bound + 1e-6)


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
    res = solve_highs(m)
    bound = res.best_objective_bound
    return 0.0 if bound is None or not math.isfinite(bound) else max(0.0, bound - 1e-6)


class BoundFacts:
    """What the bound parts share, derived from the problem once: each station type's
    earliest formation, the operations' earliest starts, heads and tails, the least cost
    of a station change, and L (the most stations at once)."""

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
                (self.p.travel_s(cell, c, speed) for c in self.p.allowed_cells), default=0.0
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
                        free + self.p.travel_s(cell, c, speed)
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

    @cached_property
    def slots(self) -> int:
        return max_coexisting_stations(self.p, list(self.kinds.values()))

    def instances(self, kind: StationKind) -> int:
        """At most this many stations of `kind` at once (its scarcest equipment, and L)."""
        limit = min(self.p.unit_count.get(e, 0) // n for e, n in kind.needs) if kind.needs else 0
        if not kind.needs:
            limit = len(self.p.allowed_cells)
        return max(0, min(limit, self.slots))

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
