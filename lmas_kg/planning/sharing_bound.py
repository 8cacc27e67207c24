"""The `station-sharing` lower bound: how few stations a makespan C leaves room for.

The `work` bound charges the L station slots with the setups of one set cover of the
station types, as if every station served every assembly that needs its type. When the
makespan is close to the chains, that sharing is impossible: each operation must run
inside its window [head, C - tail], and one station processes one operation at a time,
so two operations can be consecutive on one station only if both fit, one after the
other, inside their windows. This bound makes that precise for a trial makespan C:

* a node (o, k) is operation o on a station of type k; it exists when o fits its window
  on k (start >= max(head(o), ready time of k), end <= C - tail(o));
* an edge (o, k) -> (o', k) says o' may follow o directly on the same station: o' ends
  by its deadline even when it starts after the earliest end of o. An edge whose o'
  comes from the same assembly is dropped when o' must precede o;
* the stations of a schedule are vertex-disjoint paths over these edges (a station's
  operations in time order), so the number of stations of type k is the number of its
  nodes used minus the number of its edges used; each station costs its setup, and an
  edge whose o' cannot start before o's deadline costs the idle time in between;
* the L slots hold every station from its setup start to its dissolve time, inside
  [a0, C]: processing + setups + forced idle <= L * (C - a0); likewise each equipment
  type's units hold the stations that need them from their earliest arrival to C; and
  each assembly's processing fits between its start and C.

The linear relaxation of that assignment and path-cover programme (x = node used,
f = edge used, 0..1) is solved with HiGHS. When its least slot time exceeds L * (C - a0),
or it has no solution, no schedule has makespan C or less. Refuting C also refutes every
smaller makespan (windows only shrink), so a bisection between the other bounds and the
incumbent finds the largest refuted C: the bound. Planning from scratch only (standing
stations need no setup and frozen operations have no window).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import highspy
import numpy as np

from lmas_kg.planning.bound_facts import BoundFacts

# a refutation needs the LP's least slot time to exceed the budget by more than this
# (seconds plus a share of the budget: room for the LP solver's tolerances)
_MARGIN_S = 1.0
_MARGIN_SHARE = 1e-6
# the bisection stops when the interval is this narrow (seconds, and share of the value)
_RESOLUTION_S = 1.0
_RESOLUTION_SHARE = 1e-4
# rounds of set cuts (cycles and overfull chains of the LP's stations) per trial makespan
_CUT_ROUNDS = 40
# node pairs the edges are drawn from, at most (h9: 0.3 M; its mix x2: 1.25 M, x4: 5 M, a graph
# of gigabytes and minutes): beyond it the part gives the other parts' bound
_MAX_PAIRS = 600_000


@dataclass(frozen=True)
class _Node:
    op: str
    assembly: str
    kind: str
    p: float  # processing time of op on kind
    est: float  # earliest start on kind
    tail: float  # least work after op in its assembly


def station_sharing_bound(
    b: BoundFacts, floor_s: float, ceiling_s: float, time_limit_s: float
) -> float:
    """The largest makespan in [floor_s, ceiling_s] the sharing LP refutes (else floor_s)."""
    if not b.state.is_empty or not b.open_ops or b.slots <= 0 or ceiling_s <= floor_s:
        return floor_s
    step = max(_RESOLUTION_S, _RESOLUTION_SHARE * floor_s)
    if floor_s + step >= ceiling_s:
        return floor_s
    deadline = time.monotonic() + time_limit_s
    lp = _SharingLP(b, deadline)
    if lp.pairs > _MAX_PAIRS or not lp.refutes(
        floor_s + step
    ):  # nothing to gain: the usual case, one LP
        return floor_s
    lo, hi = floor_s + step, ceiling_s
    while hi - lo > step and time.monotonic() < deadline:
        mid = 0.5 * (lo + hi)
        if lp.refutes(mid):
            lo = mid
        else:
            hi = mid
    return lo


@dataclass
class _Graph:
    """The nodes and edges for one trial makespan, with each node's outgoing edges."""

    makespan: float
    nodes: list[_Node]
    edges: list[tuple[int, int, float]]  # (from, to, saving)
    out: dict[int, list[tuple[int, int]]] = field(default_factory=dict)  # node -> (edge, to)

    def __post_init__(self) -> None:
        for e, (i, j, _) in enumerate(self.edges):
            self.out.setdefault(i, []).append((e, j))

    def deadline(self, i: int) -> float:
        return self.makespan - self.nodes[i].tail

    def edge_column(self, e: int) -> int:
        return len(self.nodes) + e


class _SharingLP:
    def __init__(self, b: BoundFacts, deadline: float) -> None:
        self.b = b
        self.deadline = deadline
        ht = b.heads_tails()
        self.nodes = [
            _Node(o.id, o.assembly, k, p, max(ht[o.id][0], b.ready[k]), ht[o.id][1])
            for o in b.open_ops
            for k, p in b.options(o)
        ]
        self.ancestors = {a.id: a.ancestors for a in b.p.assemblies}
        self.a0 = min(b.setup_start.values())
        ops_of = b.assembly_ops()
        self.assembly_budget = {
            a: b.assembly_start(a, ops) + b.switches[a] for a, ops in ops_of.items()
        }
        self.etypes = sorted({e for kind in b.kinds.values() for e, _ in kind.needs})
        self.unit_arrivals = {
            e: [b.unit_arrival[u.id] for u in b.p.units_of_type(e)] for e in self.etypes
        }
        per_kind: dict[str, int] = {}
        for n in self.nodes:
            per_kind[n.kind] = per_kind.get(n.kind, 0) + 1
        self.pairs = sum(m * m for m in per_kind.values())
        self.cuts: list[frozenset[tuple[str, str]]] = []  # node sets, kept across makespans
        self._between_cache: dict[tuple[str, str], float] = {}

    def _between(self, assembly: str, first: str, last: str) -> float:
        """The least work of the operations that come after `first` and before `last`."""
        key = (first, last)
        if key not in self._between_cache:
            asm = self.b.p.assembly_by_id[assembly]
            ops = self.b.p.operation_by_id
            middle = asm.descendants[first] & asm.ancestors[last]
            self._between_cache[key] = sum(self.b.p_min(ops[o]) for o in middle)
        return self._between_cache[key]

    def refutes(self, makespan: float) -> bool:
        """True when no schedule can have this makespan or less (see the module docstring)."""
        nodes = [n for n in self.nodes if n.est + n.p <= makespan - n.tail + 1e-9]
        if {n.op for n in nodes} != {o.id for o in self.b.open_ops}:
            return True  # some operation fits on no station type
        edges = self._edges(nodes, makespan)
        if edges is None:
            return False  # out of time
        g = _Graph(makespan, nodes, edges)
        budget = self.b.slots * (makespan - self.a0)
        limit = budget * (1 + _MARGIN_SHARE) + _MARGIN_S
        cost = self._cost(g)
        lp = _LP(len(nodes) + len(g.edges), cost)
        for row in self._rows(g, cost):
            lp.add_row(*row)
        index = {(n.op, n.kind): i for i, n in enumerate(nodes)}
        for key_set in self.cuts:
            present = [index[k] for k in key_set if k in index]
            if len(present) > 1:
                lp.add_row(*self._set_cut(g, present))
        for _ in range(_CUT_ROUNDS):
            if time.monotonic() > self.deadline:
                return False
            value = lp.solve(self.deadline - time.monotonic())
            if value is None or value > limit:
                return True
            if value == -math.inf:
                return False
            found = self._violated_sets(g, lp.values)
            if not found:
                return False
            for members, cut in found:
                self.cuts.append(frozenset((nodes[i].op, nodes[i].kind) for i in members))
                lp.add_row(*cut)
        return False

    def _edges(self, nodes: list[_Node], makespan: float) -> list[tuple[int, int, float]] | None:
        """(from, to, saving): the setup a shared station saves, less the forced idle (None
        when the deadline passes first).

        The station idles from o's end to o''s start: at least until o''s earliest start
        after o's deadline, and, when both are of one assembly, while that assembly does
        the operations that must come between them (elsewhere, else they would be on the
        path between the two)."""
        by_kind: dict[str, list[int]] = {}
        for i, n in enumerate(nodes):
            by_kind.setdefault(n.kind, []).append(i)
        out = []
        for k, members in by_kind.items():
            setup = self.b.kinds[k].setup_s
            for i in members:
                if time.monotonic() > self.deadline:
                    return None
                v = nodes[i]
                v_end = v.est + v.p
                v_deadline = makespan - v.tail
                for j in members:
                    w = nodes[j]
                    w_deadline = makespan - w.tail
                    if w.op == v.op or v_end + w.p > w_deadline + 1e-9:
                        continue
                    idle = max(0.0, w.est - v_deadline)
                    if w.assembly == v.assembly:
                        if w.op in self.ancestors[v.assembly][v.op]:
                            continue
                        between = self._between(v.assembly, v.op, w.op)
                        if v_end + between + w.p > w_deadline + 1e-9:
                            continue
                        idle = max(idle, between)
                    saving = setup - idle
                    if saving > 0:
                        out.append((i, j, saving))
        return out

    def _cost(self, g: _Graph) -> np.ndarray:
        """Slot time: a node holds its processing and a setup, an edge gives back its saving."""
        held = [n.p + self.b.kinds[n.kind].setup_s for n in g.nodes]
        return np.array(held + [-saving for _, _, saving in g.edges], dtype=float)

    def _rows(self, g: _Graph, cost: np.ndarray) -> list[_Row]:
        kinds, nodes, edges = self.b.kinds, g.nodes, g.edges
        rows: list[_Row] = []
        by_op: dict[str, list[int]] = {}
        by_assembly: dict[str, list[int]] = {}
        for i, n in enumerate(nodes):
            by_op.setdefault(n.op, []).append(i)
            by_assembly.setdefault(n.assembly, []).append(i)
        for members in by_op.values():  # each operation on one station type
            rows.append((members, [1.0] * len(members), 1.0, 1.0))
        ins: dict[int, list[int]] = {}
        for e, (_, j, _) in enumerate(edges):
            ins.setdefault(j, []).append(g.edge_column(e))
        outs = {i: [g.edge_column(e) for e, _ in pairs] for i, pairs in g.out.items()}
        for adjacency in (outs, ins):  # paths: one successor and one predecessor at most
            for i, cols in adjacency.items():
                rows.append(([i, *cols], [-1.0] + [1.0] * len(cols), -math.inf, 0.0))
        for a, members in by_assembly.items():  # an assembly's operations never overlap
            cap = g.makespan - self.assembly_budget[a]
            rows.append((members, [nodes[i].p for i in members], -math.inf, cap))
        for etype in self.etypes:  # units hold their stations from arrival to C
            need = {k: c for k, kind in kinds.items() for t, c in kind.needs if t == etype}
            cols = [i for i, n in enumerate(nodes) if n.kind in need]
            vals = [need[nodes[i].kind] * cost[i] for i in cols]
            for e, (i, _, _) in enumerate(edges):
                if nodes[i].kind in need:
                    cols.append(g.edge_column(e))
                    vals.append(need[nodes[i].kind] * cost[g.edge_column(e)])
            cap = sum(g.makespan - arrival for arrival in self.unit_arrivals[etype])
            if cols:
                rows.append((cols, vals, -math.inf, cap))
        return rows

    def _set_cut(self, g: _Graph, members: list[int]) -> _Row:
        """Edges inside a node set <= its size - the stations it needs at least.

        One station does its operations one after the other inside the set's span (first
        earliest start to last deadline), so covering the set takes at least
        ceil(work / span) stations, and at least one."""
        inside = set(members)
        cols = [g.edge_column(e) for i in members for e, j in g.out.get(i, ()) if j in inside]
        span = max(g.deadline(i) for i in members) - min(g.nodes[i].est for i in members)
        work = sum(g.nodes[i].p for i in members)
        paths = max(1, math.ceil(work / span - 1e-9)) if span > 0 else len(members)
        return cols, [1.0] * len(cols), -math.inf, float(len(members) - paths)

    def _violated_sets(self, g: _Graph, values: np.ndarray) -> list[tuple[list[int], _Row]]:
        """Node sets of the LP solution's stations (chains and cycles of its edges above
        one half) whose set cut the solution violates, each with that cut."""
        succ: dict[int, int] = {}
        pred: dict[int, int] = {}
        for e, (i, j, _) in enumerate(g.edges):
            if values[g.edge_column(e)] > 0.5 + 1e-6:
                succ[i], pred[j] = j, i
        found, seen = [], set()
        for start in list(succ):
            if start in seen:
                continue
            head, walked = start, {start}
            while head in pred and pred[head] not in walked:  # back to the chain's head
                head = pred[head]
                walked.add(head)
            members: list[int] = []
            v: int | None = head
            while v is not None and v not in seen:
                seen.add(v)
                members.append(v)
                v = succ.get(v)
            if len(members) < 2:
                continue
            cut = self._set_cut(g, members)
            cols, _, _, upper = cut
            if sum(values[c] for c in cols) > upper + 1e-6:
                found.append((members, cut))
        return found


_Row = tuple[list[int], list[float], float, float]  # columns, values, lower, upper


class _LP:
    """min cost.x over 0 <= x <= 1 and rows added one by one (HiGHS, warm-started)."""

    def __init__(self, n_cols: int, cost: np.ndarray) -> None:
        self.h = highspy.Highs()
        self.h.setOptionValue("output_flag", False)
        self.h.setOptionValue("threads", 1)
        self.h.addVars(n_cols, np.zeros(n_cols), np.ones(n_cols))
        self.h.changeColsCost(n_cols, np.arange(n_cols, dtype=np.int32), cost)
        self.values = np.zeros(n_cols)

    def add_row(self, cols: list[int], vals: list[float], lower: float, upper: float) -> None:
        inf = highspy.kHighsInf
        self.h.addRow(
            -inf if lower == -math.inf else lower,
            upper,
            len(cols),
            np.array(cols, dtype=np.int32),
            np.array(vals, dtype=float),
        )

    def solve(self, time_limit_s: float) -> float | None:
        """The optimum; None when there is no solution; -inf when HiGHS could not tell
        (within `time_limit_s`)."""
        self.h.setOptionValue("time_limit", max(0.01, time_limit_s))
        self.h.run()
        status = self.h.getModelStatus()
        if status == highspy.HighsModelStatus.kInfeasible:
            return None
        if status != highspy.HighsModelStatus.kOptimal:
            return -math.inf
        self.values = np.array(self.h.getSolution().col_value)
        return self.h.getInfo().objective_function_value
