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

The quantities the parts share (earliest formations, heads and tails, L) are computed
once, in `bound_facts.BoundFacts`.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field

import pyomo.environ as pyo

from lmas_kg.planning.bound_facts import BoundFacts, min_cover, solve_highs
from lmas_kg.planning.problem import PlanningProblem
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
    b = BoundFacts(problem)
    parts = {
        "release": release_bound(b),
        "chain": chain_bound(b),
        "work": work_bound(b),
        "equipment-limited": equipment_limited_bound(b),
        "scarce-equipment": scarce_equipment_bound(b),
    }
    if use_lp and b.open_ops:
        parts["assignment-lp"] = assignment_lp_bound(b, max(parts.values()), time_limit_s)
        if mip_time_s > 0:
            parts["assignment-mip"] = assignment_lp_bound(
                b, max(parts.values()), min(time_limit_s, mip_time_s), integer_types=True
            )
    if use_lp and b.open_ops:
        floor = max(parts.values())
        ceiling = ceiling_s if ceiling_s is not None else 1.25 * floor
        parts["station-sharing"] = station_sharing_bound(b, floor, ceiling, 0.5 * time_limit_s)
    return BoundReport(max(parts.values()), parts)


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


# ------------------------------------------------------------------------ parts


def release_bound(facts: BoundFacts) -> float:
    ends = [f.end_s for f in facts.state.operations.values()]
    starts = [facts.est(o) + facts.p_min(o) for o in facts.open_ops]
    return max([0.0, *ends, *starts])


def chain_bound(facts: BoundFacts) -> float:
    best = 0.0
    for a, ops in facts.assembly_ops().items():
        asm = facts.p.assembly_by_id[a]
        work = sum(facts.p_min(o) for o in ops)
        best = max(best, facts.assembly_start(a, ops) + work + facts.switches[a])
        by_id = {o.id: o for o in ops}
        for o in ops:
            tail = sum(facts.p_min(by_id[d]) for d in asm.descendants[o.id] if d in by_id)
            best = max(best, facts.est(o) + facts.p_min(o) + tail)
    return best


def work_bound(facts: BoundFacts) -> float:
    if not facts.open_ops or facts.slots <= 0:
        return 0.0
    work = sum(facts.p_min(o) for o in facts.open_ops)
    if facts.state.is_empty:
        sets = [{k for k, _ in facts.options(o)} for o in facts.open_ops]
        cover = min_cover(sets, {k: kind.setup_s for k, kind in facts.kinds.items()})
        # N stations use at most min(N, L) slots, each holding a setup: whatever N,
        # C - a0 >= (W + max(cover, L * least setup)) / L
        least = min(facts.kinds[k].setup_s for s in sets for k in s)
        setups = max(cover, facts.slots * least)
        a0 = min(facts.setup_start.values())
    else:
        setups, a0 = 0.0, facts.now
    return a0 + (work + setups) / facts.slots


def equipment_limited_bound(facts: BoundFacts) -> float:
    best = 0.0
    for kid, kind in facts.kinds.items():
        only = [o for o in facts.open_ops if [k for k, _ in facts.options(o)] == [kid]]
        m = facts.instances(kind)
        if only and m > 0:
            work = sum(facts.p_min(o) for o in only)
            best = max(best, facts.ready[kid] + work / m)
    return best


def scarce_equipment_bound(facts: BoundFacts) -> float:
    if not facts.open_ops:
        return 0.0
    ht = facts.heads_tails()
    best = 0.0
    etypes = sorted({e for kind in facts.kinds.values() for e, _ in kind.needs})
    for e in etypes:
        need = {k: n for k, kind in facts.kinds.items() for t, n in kind.needs if t == e}
        m = min(facts.slots, facts.p.unit_count.get(e, 0) // min(need.values()))
        if m <= 0:
            continue
        ops = [
            o
            for o in facts.open_ops
            if facts.options(o) and all(k in need for k, _ in facts.options(o))
        ]
        if not ops:
            continue
        heads = sorted({ht[o.id][0] for o in ops})
        tails = sorted({ht[o.id][1] for o in ops})
        least_setup = min(facts.kinds[k].setup_s for o in ops for k, _ in facts.options(o))
        for h in heads:
            # the operations with head >= h by tail; work_from[i]: the work of sub[i:]
            sub = sorted((o for o in ops if ht[o.id][0] >= h), key=lambda o: ht[o.id][1])
            by_tail = [ht[o.id][1] for o in sub]
            work_from = list(itertools.accumulate(reversed([facts.p_min(o) for o in sub])))
            work_from.reverse()
            for t in tails:
                i = bisect.bisect_left(by_tail, t)
                if i == len(sub):
                    break
                value = h + t + work_from[i] / m
                if m == 1 and facts.state.is_empty:
                    value += (_packing([{k for k, _ in facts.options(o)} for o in sub[i:]]) - 1) * (
                        least_setup
                    )
                best = max(best, value)
    return best


def assignment_lp_bound(
    facts: BoundFacts, floor_s: float, time_limit_s: float, integer_types: bool = False
) -> float:
    """min C over fractional assignments (see the module docstring); >= floor_s.

    With `integer_types` the station types used (`y`) are binary: a MIP whose dual
    bound (not necessarily its optimum) is returned, valid whenever HiGHS stops."""
    p, ops = facts.p, facts.open_ops
    pairs = [(o.id, k, t) for o in ops for k, t in facts.options(o)]
    m = pyo.ConcreteModel()
    m.makespan = pyo.Var(domain=pyo.NonNegativeReals)
    m.x = pyo.Var([(o, k) for o, k, _ in pairs], bounds=(0, 1))
    if integer_types:
        m.y = pyo.Var(list(facts.kinds), domain=pyo.Binary)
    else:
        m.y = pyo.Var(list(facts.kinds), bounds=(0, 1))
    m.c = pyo.ConstraintList()
    m.c.add(m.makespan >= floor_s)
    by_op: dict[str, list[tuple[str, float]]] = {}
    by_kind: dict[str, list[tuple[str, float]]] = {k: [] for k in facts.kinds}
    for op_id, k, t in pairs:
        by_op.setdefault(op_id, []).append((k, t))
        by_kind[k].append((op_id, t))
    work = {o: sum(t * m.x[o, k] for k, t in by_op[o]) for o in by_op}
    for o in ops:
        m.c.add(sum(m.x[o.id, k] for k, _ in by_op[o.id]) == 1)
        for k, _ in by_op[o.id]:
            m.c.add(m.y[k] >= m.x[o.id, k])
    # chains: per assembly, and per operation its ready time plus its tail
    for a, a_ops in facts.assembly_ops().items():
        asm = p.assembly_by_id[a]
        ids = {o.id for o in a_ops}
        total = sum(work[o.id] for o in a_ops)
        m.c.add(m.makespan >= facts.assembly_start(a, a_ops) + total + facts.switches[a])
        for o in a_ops:
            start = sum(max(facts.ready[k], facts.est(o)) * m.x[o.id, k] for k, _ in by_op[o.id])
            tail = sum(work[d] for d in asm.descendants[o.id] if d in ids)
            m.c.add(m.makespan >= start + work[o.id] + tail)
    # station time: setup + work held per station type
    held = {
        k: kind.setup_s * (1 if facts.state.is_empty else 0) * m.y[k]
        + sum(t * m.x[o, k] for o, t in by_kind[k])
        for k, kind in facts.kinds.items()
    }
    # per equipment type: units' time from their earliest arrival to C
    for etype in sorted({e for kind in facts.kinds.values() for e, _ in kind.needs}):
        arrivals = [facts.unit_arrival[u.id] for u in p.units_of_type(etype)]
        capacity = sum(m.makespan - min(a, floor_s) for a in arrivals)
        use = [n * held[k] for k, kind in facts.kinds.items() for e, n in kind.needs if e == etype]
        m.c.add(sum(use) <= capacity)
    # per station type: its instance limit, from its ready time on
    for k, kind in facts.kinds.items():
        n = facts.instances(kind)
        if by_kind[k]:
            lanes = n * m.makespan - n * min(facts.ready[k], floor_s) * m.y[k]
            m.c.add(sum(t * m.x[o, k] for o, t in by_kind[k]) <= lanes)
    # slots: at most L stations at once
    a0 = min(facts.setup_start.values()) if facts.state.is_empty else facts.now
    m.c.add(sum(held.values()) <= facts.slots * (m.makespan - min(a0, floor_s)))
    m.obj = pyo.Objective(expr=m.makespan)
    res = solve_highs(m, time_limit_s)
    bound: float | None = res.best_objective_bound
    if bound is None or not math.isfinite(bound):
        return floor_s
    return max(floor_s, bound - 1e-6 * max(1.0, abs(bound)))
