"""The CP-SAT slot model (docs/planning.md, §0 and §3).

A pool of optional station slots (type fixed, cell chosen among the cluster), operations
assigned to slots with exact processing times, per-assembly circuits over the precedence
DAG (any topological order), exact transport times between the chosen cells, equipment
types as cumulative resources over the slots' lifetimes widened by the travel allowance,
transporters likewise, one station per cell at a time, order release times; objective
makespan (or weighted tardiness, then makespan: `_add_objective`). With `exact=True`
(small cases) units and transporters are routed explicitly instead of by allowances;
with `exact_units` (exact-travel tightening, §5) each unit follows a given sequence of
slots.

`PlanningModel` stays one class (and this module one piece, over 500 lines): its constraint
groups (one method each, named as in docs/planning.md), the hint, and the extraction of a
solution all read the same variables, and the groups must be added in one fixed order so
that CP-SAT gets an identical model, and a fixed seed gives identical plans.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

from ortools.sat.python import cp_model

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning import objective
from lmas_kg.planning.cp_solve import run_cp_sat
from lmas_kg.planning.instance import Instance, Solution, Station
from lmas_kg.planning.problem import Assembly, Operation, Unit, seconds, ticks
from lmas_kg.planning.progress import ProgressTracker
from lmas_kg.planning.slot_pool import Slot

# a linear term of the model: a variable, an expression or a constant
Expr = cp_model.LinearExpr | int
# an operation's possible predecessors on its assembly's circuit, with the arc literal
# (None: the operation comes first)
_Incoming = list[tuple[str | None, cp_model.IntVar]]


class _Inbound(NamedTuple):
    """The exact model's inbound transport of an operation."""

    start: cp_model.IntVar
    end: cp_model.IntVar
    moved: cp_model.IntVar
    pickup_row: cp_model.IntVar
    pickup_col: cp_model.IntVar


@dataclass
class CpResult:
    """A solve of the model: its plan (None without one), status, bound and wall time."""

    solution: Solution | None
    status: str  # OPTIMAL | FEASIBLE | INFEASIBLE | UNKNOWN | MODEL_INVALID
    bound: int
    wall_s: float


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
    ) -> None:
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
        # slots
        self.frozen_setup: dict[int, int] = {}
        self.present: dict[int, cp_model.IntVar] = {}
        self.zcell: dict[tuple[int, Cell], cp_model.IntVar] = {}
        self.setup_v: dict[int, cp_model.IntVar] = {}
        self.dissolve_v: dict[int, cp_model.IntVar] = {}
        self.row: dict[int, Expr] = {}
        self.col: dict[int, Expr] = {}
        # equipment (exact model): unit j in slot s
        self.unit_lit: dict[tuple[int, str], cp_model.IntVar] = {}
        # operations
        self.start: dict[str, cp_model.IntVar] = {}
        self.end: dict[str, cp_model.IntVar] = {}
        self.assign: dict[tuple[str, int], cp_model.IntVar] = {}
        self.op_row: dict[str, cp_model.IntVar] = {}
        self.op_col: dict[str, cp_model.IntVar] = {}
        self.master: dict[str, cp_model.IntervalVar] = {}
        # assemblies and transports
        self.arcs: dict[tuple[str, str, str], cp_model.IntVar] = {}
        self.tinfo: dict[str, _Inbound] = {}
        self.tstart: dict[str, cp_model.IntVar] = {}
        self.moved: dict[str, cp_model.IntVar] = {}
        self.tr_lit: dict[tuple[str, str], cp_model.IntVar] = {}
        self._transport_intervals: list[cp_model.IntervalVar] = []
        self._transport_demands: list[int] = []
        self._hinted: set[int] = set()
        # weighted tardiness: per order its tardiness variable and due tick
        self.tardiness: dict[str, tuple[cp_model.IntVar, int]] = {}
        self._build()

    # ..................................................................... build
    def _build(self) -> None:
        """The constraint groups of docs/planning.md §3 (§0 for `exact`), in this order."""
        self._add_slots()
        self._add_symmetry()
        self._add_equipment()
        self._add_operations()
        self._add_assemblies()
        self._add_transporters()
        self._add_objective()

    # ............................................................ slots
    def _add_slots(self) -> None:
        """Slot: presence, cell, setup start and dissolve; one station per cell at a time."""
        inst, fstations = self.inst, self.inst.problem.state.stations
        cells_all = sorted(
            set(inst.cluster)
            | {fs.cell for fs in fstations.values()}
            | {c for s in self.slots for c in s.cells}
        )
        cell_intervals: dict[Cell, list[cp_model.IntervalVar]] = {c: [] for c in cells_all}
        for s in self.slots:
            if s.frozen_id is not None:
                self._add_kept_slot(s, cell_intervals)
            else:
                self._add_new_slot(s, cell_intervals)
        for ivs in cell_intervals.values():
            if len(ivs) > 1:
                self.m.add_no_overlap(ivs)

    def _add_kept_slot(
        self, s: Slot, cell_intervals: dict[Cell, list[cp_model.IntervalVar]]
    ) -> None:
        """A station of the state: formed where and when it was; dissolves when the plan says
        (or at once after its running operation, when it takes no new work)."""
        inst, prob, m, H = self.inst, self.inst.problem, self.m, self.H
        assert s.frozen_id is not None
        fs = prob.state.stations[s.frozen_id]
        pres = m.new_constant(1)
        st_int = ticks(fs.setup_start_s, up=False)
        st = m.new_constant(st_int)
        self.frozen_setup[s.index] = st_int
        if fs.dissolve_s is not None:
            dis = m.new_constant(ticks(fs.dissolve_s))
        else:
            lo = max(
                [inst.now, ticks(fs.ready_s)]
                + [ticks(f.end_s) for f in prob.frozen.values() if f.station == fs.id]
            )
            dis = m.new_int_var(lo, max(lo, H), f"dis{s.index}")
            if not fs.accepts_new_work:
                m.add(dis == lo)
        self.row[s.index] = fs.cell[0]
        self.col[s.index] = fs.cell[1]
        z = m.new_constant(1)
        self.zcell[(s.index, fs.cell)] = z
        iv = m.new_interval_var(st_int, dis - st_int, dis, f"cell{s.index}")
        cell_intervals[fs.cell].append(iv)
        self.present[s.index] = pres
        self.setup_v[s.index] = st
        self.dissolve_v[s.index] = dis

    def _add_new_slot(
        self, s: Slot, cell_intervals: dict[Cell, list[cp_model.IntervalVar]]
    ) -> None:
        """An optional station: `δ ≥ σ + setup`, `σ ≥ now + allowance` (its units must
        arrive), one cell literal per candidate cell."""
        inst, prob, m, H = self.inst, self.inst.problem, self.m, self.H
        setup_t = inst.setup[s.kind]
        pres = m.new_bool_var(f"p{s.index}")
        st = m.new_int_var(inst.now, H, f"st{s.index}")
        dis = m.new_int_var(inst.now, H, f"dis{s.index}")
        m.add(dis >= st + setup_t).only_enforce_if(pres)
        if self.exact_units is None and not self.exact:
            lead = max(
                (inst.unit_delta[e] for e, _ in prob.kind_by_id[s.kind].needs),
                default=0,
            )
            m.add(st >= inst.now + lead).only_enforce_if(pres)
        m.add(st == inst.now).only_enforce_if(~pres)
        m.add(dis == inst.now).only_enforce_if(~pres)
        zs = []
        for c in s.cells:
            z = m.new_bool_var(f"z{s.index}_{c[0]}_{c[1]}")
            self.zcell[(s.index, c)] = z
            zs.append(z)
            size = m.new_int_var(0, H, "")
            iv = m.new_optional_interval_var(st, size, dis, z, f"cell{s.index}_{c}")
            cell_intervals[c].append(iv)
        m.add(sum(zs) == pres)
        self.row[s.index] = sum(self.zcell[(s.index, c)] * c[0] for c in s.cells)
        self.col[s.index] = sum(self.zcell[(s.index, c)] * c[1] for c in s.cells)
        self.present[s.index] = pres
        self.setup_v[s.index] = st
        self.dissolve_v[s.index] = dis

    def _add_symmetry(self) -> None:
        """Symmetry: slots of one type are used in order and set up in order."""
        m = self.m
        by_kind: dict[str, list[Slot]] = {}
        for s in self.slots:
            if s.frozen_id is None:
                by_kind.setdefault(s.kind, []).append(s)
        for lst in by_kind.values():
            for a, b in itertools.pairwise(lst):
                m.add_implication(self.present[b.index], self.present[a.index])
                m.add(self.setup_v[a.index] <= self.setup_v[b.index]).only_enforce_if(
                    self.present[b.index]
                )

    # ............................................................ equipment
    def _add_equipment(self) -> None:
        """Equipment: explicit units (exact model), cumulatives over the slots' lifetimes
        widened by the allowance (main model), or fixed unit sequences (tightening)."""
        if self.exact:
            self._add_exact_units()
        elif self.exact_units is None:
            self._add_equipment_cumulatives()
        else:
            self._add_unit_sequences(self.exact_units)

    def _add_equipment_cumulatives(self) -> None:
        """Per equipment type, `Cumulative` (capacity = its units) over `[σ − allowance, δ)`
        with demand = count needed; kept stations hold their own units; a unit released
        later that no kept station holds until then occupies `[now, release)`."""
        inst, prob, m, H = self.inst, self.inst.problem, self.m, self.H
        fstations = prob.state.stations
        for e, capacity in inst.capacity.items():
            ivs: list[cp_model.IntervalVar] = []
            dem: list[int] = []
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
                    fst, fdis = self.frozen_setup[s.index], self.dissolve_v[s.index]
                    ivs.append(m.new_interval_var(fst, fdis - fst, fdis, ""))
                    dem.append(n)
                    continue
                need = dict(prob.kind_by_id[s.kind].needs).get(e, 0)
                if need == 0:
                    continue
                d = inst.unit_delta[e]
                st, dis = self.setup_v[s.index], self.dissolve_v[s.index]
                size = m.new_int_var(0, H + d, "")
                ivs.append(
                    m.new_optional_interval_var(st - d, size, dis, self.present[s.index], "")
                )
                dem.append(need)
            for u in prob.units_of_type(e):
                r = ticks(u.release_s)
                if r > inst.now and not self._held_until_release(u):
                    ivs.append(m.new_interval_var(inst.now, r - inst.now, r, ""))
                    dem.append(1)
            if ivs and sum(dem) > capacity:
                m.add_cumulative(ivs, dem, capacity)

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

    def _add_unit_sequences(self, sequences: dict[str, list[int]]) -> None:
        """Exact travel (§5): each unit's sequence of slots is fixed, and it travels from
        one slot's cell to the next (from its start cell after its release, first)."""
        prob, m = self.inst.problem, self.m
        for u_id, seq in sequences.items():
            u = prob.unit_by_id[u_id]
            prev_cell, prev_end = u.cell, ticks(u.release_s)
            prev_slot = None
            for si in seq:
                s = self.slots[si]
                st = self.setup_v[si]
                if s.frozen_id is None:
                    # the slot's cell is fixed in this mode (one candidate)
                    (c,) = s.cells
                    tr = prob.travel_ticks(prev_cell, c, u.speed_m_s)
                    if prev_slot is None:
                        m.add(st >= prev_end + tr)
                    else:
                        m.add(st >= self.dissolve_v[prev_slot] + tr)
                    prev_cell = c
                else:
                    prev_cell = prob.state.stations[s.frozen_id].cell
                prev_slot = si

    def _add_exact_units(self) -> None:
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
                    lit = m.new_bool_var(f"u{s.index}_{u.id}")
                    self.unit_lit[(s.index, u.id)] = lit
                    lits.append(lit)
                    trip = sum(
                        self.zcell[(s.index, c)] * prob.travel_ticks(u.cell, c, u.speed_m_s)
                        for c in s.cells
                    )
                    m.add(st >= ticks(u.release_s) + trip).only_enforce_if(lit)
                m.add(sum(lits) == n * pres)
        tables: dict[float, list[int]] = {}
        for a, b in itertools.combinations(new, 2):
            shared = set(needs[a.index]) & set(needs[b.index])
            if not shared:
                continue
            d = self._distance(self.row[a.index], self.col[a.index], self.row[b.index],
                               self.col[b.index])  # fmt: skip
            first = m.new_bool_var("")  # a before b
            timed: dict[float, Expr] = {}
            for e in sorted(shared):
                for u in prob.units_of_type(e):
                    v = u.speed_m_s
                    if v not in timed:
                        tables.setdefault(v, self._travel_table(v))
                        timed[v] = self._timed(d, tables[v])
                    la, lb = self.unit_lit[(a.index, u.id)], self.unit_lit[(b.index, u.id)]
                    sa, sb = self.setup_v[a.index], self.setup_v[b.index]
                    da, db = self.dissolve_v[a.index], self.dissolve_v[b.index]
                    m.add(sb >= da + timed[v]).only_enforce_if([la, lb, first])
                    m.add(sa >= db + timed[v]).only_enforce_if([la, lb, ~first])

    # ............................................................ operations
    def _add_operations(self) -> None:
        """Operation on slot, and order release: each operation on one slot of a capable
        type, within the slot's working life; frozen operations are constants on their
        slot; `NoOverlap` per slot; a present slot holds an operation."""
        prob, fstations = self.inst.problem, self.inst.problem.state.stations
        slot_intervals: dict[int, list[cp_model.IntervalVar]] = {s.index: [] for s in self.slots}
        slots_of_kind: dict[str, list[Slot]] = {}
        for s in self.slots:
            if s.frozen_id is None or (
                fstations[s.frozen_id].accepts_new_work
                and (fstations[s.frozen_id].dissolve_s is None)
            ):
                slots_of_kind.setdefault(s.kind, []).append(s)
        frozen_slot = {s.frozen_id: s.index for s in self.slots if s.frozen_id is not None}
        for op in prob.operations:
            if op.id in prob.frozen:
                self._add_frozen_operation(op, frozen_slot[prob.frozen[op.id].station],
                                           slot_intervals)  # fmt: skip
            else:
                self._add_open_operation(op, slots_of_kind, slot_intervals)
        self._add_slot_occupancy(slot_intervals)

    def _add_frozen_operation(
        self, op: Operation, si: int, slot_intervals: dict[int, list[cp_model.IntervalVar]]
    ) -> None:
        m, f = self.m, self.inst.problem.frozen[op.id]
        a, b = ticks(f.start_s, up=False), ticks(f.end_s)
        stv = m.new_constant(a)
        self.start[op.id] = stv
        self.end[op.id] = m.new_constant(b)
        y = m.new_constant(1)
        self.assign[(op.id, si)] = y
        iv = m.new_interval_var(stv, b - a, b, "")
        slot_intervals[si].append(iv)
        self.master[op.id] = iv
        self.op_row[op.id] = m.new_constant(self.slots[si].cells[0][0])
        self.op_col[op.id] = m.new_constant(self.slots[si].cells[0][1])

    def _add_open_operation(
        self,
        op: Operation,
        slots_of_kind: dict[str, list[Slot]],
        slot_intervals: dict[int, list[cp_model.IntervalVar]],
    ) -> None:
        """`y ⇒ p_s`, `S ≥ σ_s + setup`, `E ≤ δ_s`, its cell the slot's; `S ≥ release`."""
        inst, prob, m, H = self.inst, self.inst.problem, self.m, self.H
        rel = max(inst.release[op.id], inst.now)
        stv = m.new_int_var(rel, H, f"s_{op.id}")
        self.start[op.id] = stv
        ys, durs = [], []
        r = m.new_int_var(0, prob.rows - 1, "")
        c = m.new_int_var(0, prob.cols - 1, "")
        self.op_row[op.id], self.op_col[op.id] = r, c
        for kind_id, p in inst.p[op.id].items():
            if self.kinds_for is not None and kind_id not in self.kinds_for[op.id]:
                continue
            for s in slots_of_kind.get(kind_id, []):
                y = m.new_bool_var(f"y_{op.id}_{s.index}")
                self.assign[(op.id, s.index)] = y
                ys.append(y)
                durs.append(p)
                iv = m.new_optional_fixed_size_interval_var(stv, p, y, "")
                slot_intervals[s.index].append(iv)
                m.add_implication(y, self.present[s.index])
                m.add(stv >= self.setup_v[s.index] + inst.setup[kind_id]).only_enforce_if(y)
                m.add(stv + p <= self.dissolve_v[s.index]).only_enforce_if(y)
                m.add(r == self.row[s.index]).only_enforce_if(y)
                m.add(c == self.col[s.index]).only_enforce_if(y)
        m.add_exactly_one(ys)
        lo, hi = min(durs), max(durs)
        dur = m.new_int_var(lo, hi, "")
        m.add(dur == sum(p * y for p, y in zip(durs, ys, strict=True)))
        endv = m.new_int_var(rel + lo, H, f"e_{op.id}")
        m.add(endv == stv + dur)
        self.end[op.id] = endv
        self.master[op.id] = m.new_interval_var(stv, dur, endv, "")

    def _add_slot_occupancy(self, slot_intervals: dict[int, list[cp_model.IntervalVar]]) -> None:
        """`NoOverlap` of each slot's operations (SA11); a present slot holds an operation."""
        m = self.m
        for s in self.slots:
            ivs = slot_intervals[s.index]
            if len(ivs) > 1:
                m.add_no_overlap(ivs)
            if s.frozen_id is None:
                ys = [y for (o, si), y in self.assign.items() if si == s.index]
                if ys:
                    m.add(sum(ys) >= 1).only_enforce_if(self.present[s.index])
                else:
                    m.add(self.present[s.index] == 0)

    # ............................................................ assemblies
    def _add_assemblies(self) -> None:
        """Assembly: `NoOverlap` of its operations, DAG edges, a circuit over the arcs some
        topological order can use, and each operation's inbound transport."""
        prob, m = self.inst.problem, self.m
        for a in prob.assemblies:
            ops = list(a.operations)
            m.add_no_overlap([self.master[o] for o in ops])
            for x, y in a.precedence:
                m.add(self.start[y] >= self.end[x])
            incoming = self._add_circuit(a)
            for y in ops:
                self._add_inbound_transport(y, incoming[y])

    def _add_circuit(self, a: Assembly) -> dict[str, _Incoming]:
        """`AddCircuit` over the arcs (depot arcs for possible first and last operations);
        returns each operation's possible predecessors with their arc literals."""
        m = self.m
        ops = list(a.operations)
        node = {o: i + 1 for i, o in enumerate(ops)}
        arcs = []
        incoming: dict[str, _Incoming] = {o: [] for o in ops}
        for o in ops:
            if a.may_be_first(o):
                lit = m.new_bool_var("")
                arcs.append((0, node[o], lit))
                incoming[o].append((None, lit))
                self.arcs[(a.id, "", o)] = lit
            if a.may_be_last(o):
                lit = m.new_bool_var("")
                arcs.append((node[o], 0, lit))
                self.arcs[(a.id, o, "")] = lit
        for x in ops:
            for y in ops:
                if a.may_follow_directly(x, y):
                    lit = m.new_bool_var("")
                    arcs.append((node[x], node[y], lit))
                    incoming[y].append((x, lit))
                    self.arcs[(a.id, x, y)] = lit
        m.add_circuit(arcs)
        return incoming

    def _add_inbound_transport(self, y: str, incoming: _Incoming) -> None:
        """An active arc x→y gives `S_y ≥ E_x`, `d_y` = the Manhattan distance of their
        cells, `T_y ≥ E_x`, `T_y + tt(d_y) ≤ S_y`; a transport is present iff `d_y ≥ 1`."""
        inst, prob, m, H = self.inst, self.inst.problem, self.m, self.H
        if y in prob.frozen:
            for x, lit in incoming:
                if x is not None:
                    m.add(self.start[y] >= self.end[x]).only_enforce_if(lit)
            return
        dmax = prob.rows + prob.cols
        dist = m.new_int_var(0, dmax, "")
        for x, lit in incoming:
            if x is None:
                m.add(dist == 0).only_enforce_if(lit)
                continue
            dr = m.new_int_var(0, prob.rows, "")
            dc = m.new_int_var(0, prob.cols, "")
            m.add_abs_equality(dr, self.op_row[x] - self.op_row[y])
            m.add_abs_equality(dc, self.op_col[x] - self.op_col[y])
            m.add(dist == dr + dc).only_enforce_if(lit)
            m.add(self.start[y] >= self.end[x]).only_enforce_if(lit)
        if not prob.transporters:
            m.add(dist == 0)
            return
        moved = m.new_bool_var("")
        m.add(dist >= 1).only_enforce_if(moved)
        m.add(dist == 0).only_enforce_if(~moved)
        tdur = self._timed(dist, inst.transport_ticks)
        ts = m.new_int_var(0, H, f"ts_{y}")
        for x, lit in incoming:
            if x is not None:
                m.add(ts >= self.end[x]).only_enforce_if(lit)
        m.add(ts + tdur <= self.start[y])
        self.tstart[y] = ts
        self.moved[y] = moved
        if self.exact:
            prow = m.new_int_var(0, prob.rows - 1, "")
            pcol = m.new_int_var(0, prob.cols - 1, "")
            for x, lit in incoming:
                if x is not None:
                    m.add(prow == self.op_row[x]).only_enforce_if(lit)
                    m.add(pcol == self.op_col[x]).only_enforce_if(lit)
            tend_x = m.new_int_var(0, H, "")
            m.add(tend_x == ts + tdur)
            self.tinfo[y] = _Inbound(ts, tend_x, moved, prow, pcol)
            return
        tdelta = inst.transporter_delta
        size = m.new_int_var(0, H, "")
        m.add(size == tdur + tdelta)
        tend = m.new_int_var(0, H, "")
        m.add(tend == ts + tdur)
        self._transport_intervals.append(
            m.new_optional_interval_var(ts - tdelta, size, tend, moved, "")
        )
        self._transport_demands.append(1)

    # ............................................................ transporters
    def _add_transporters(self) -> None:
        """Transporters: explicit routing (exact model), or a `Cumulative` (capacity = the
        transporters) over `[T − allowance, T + tt(d))` and their release intervals."""
        prob, m = self.inst.problem, self.m
        ivs, dem = self._transport_intervals, self._transport_demands
        if self.exact:
            self._add_exact_transporters()
            ivs = []
        for t in prob.transporters:
            r = ticks(t.release_s)
            if r > 0 and not self.exact:
                ivs.append(m.new_interval_var(0, r, r, ""))
                dem.append(1)
        if ivs and len(ivs) > len(prob.transporters):
            m.add_cumulative(ivs, dem, len(prob.transporters))

    def _add_exact_transporters(self) -> None:
        """Each transport picks a transporter; two on one transporter are ordered with the
        empty trip from the first drop-off to the second pick-up (first trips from the
        transporter's start cell). Trips at the slowest transporter's speed."""
        m, prob, inst = self.m, self.inst.problem, self.inst
        trs = list(prob.transporters)
        if not trs or not self.tinfo:
            return
        table = inst.transport_ticks
        ys = sorted(self.tinfo)
        for y in ys:
            ts, _, moved, prow, pcol = self.tinfo[y]
            if len(trs) == 1:
                self.tr_lit[(y, trs[0].id)] = moved
            else:
                lits = [m.new_bool_var(f"q_{y}_{t.id}") for t in trs]
                for t, lit in zip(trs, lits, strict=True):
                    self.tr_lit[(y, t.id)] = lit
                m.add(sum(lits) == moved)
            for t in trs:
                d0 = self._distance(prow, pcol, t.cell[0], t.cell[1])
                m.add(ts >= ticks(t.release_s) + self._timed(d0, table)).only_enforce_if(
                    self.tr_lit[(y, t.id)]
                )
        for y1, y2 in itertools.combinations(ys, 2):
            ts1, te1, _, pr1, pc1 = self.tinfo[y1]
            ts2, te2, _, pr2, pc2 = self.tinfo[y2]
            e12 = self._timed(self._distance(self.op_row[y1], self.op_col[y1], pr2, pc2), table)
            e21 = self._timed(self._distance(self.op_row[y2], self.op_col[y2], pr1, pc1), table)
            first = m.new_bool_var("")
            for t in trs:
                l1, l2 = self.tr_lit[(y1, t.id)], self.tr_lit[(y2, t.id)]
                m.add(ts2 >= te1 + e12).only_enforce_if([l1, l2, first])
                m.add(ts1 >= te2 + e21).only_enforce_if([l1, l2, ~first])

    # ............................................................ objective
    def _add_objective(self) -> None:
        """Objective: minimise the makespan `≥ E_i`, within the horizon; under
        `weighted_tardiness`, `W · Σ_o w_o T_o + makespan` with `T_o ≥ E_i − d_o` for
        every operation i of order o, `T_o ≥ 0`, and `W = H + 1` > any makespan of the
        model: lexicographic (tardiness first, then makespan)."""
        inst, prob, m = self.inst, self.inst.problem, self.m
        lb = max([inst.now] + [ticks(f.end_s) for f in prob.frozen.values()])
        self.makespan = m.new_int_var(lb, self.H, "makespan")
        for o in prob.operations:
            m.add(self.makespan >= self.end[o.id])
        cost: cp_model.LinearExprT = self.makespan
        if prob.weighs_changes:
            cost = cp_model.LinearExpr.sum(
                [self.makespan, ticks(prob.state.stability_weight_s) * self._changes()]
            )
        if prob.objective == objective.MAKESPAN:
            m.minimize(cost)
            return
        # W above any value of `cost`: lexicographic (tardiness first)
        w = self.H + 1
        if prob.weighs_changes:
            w += ticks(prob.state.stability_weight_s) * len(prob.state.reference)
        m.minimize(cp_model.LinearExpr.sum([w * self._weighted_tardiness(), cost]))

    def _changes(self) -> cp_model.LinearExpr:
        """Σ over the plan in force's open operations of `moved_i`: unless moved, the
        operation keeps its cell and starts within `CHANGE_SHIFT_S` of its planned start."""
        m, prob = self.m, self.inst.problem
        shift = ticks(objective.CHANGE_SHIFT_S, up=False)
        moved: list[cp_model.IntVar] = []
        for op_id, (start, cell) in prob.state.reference.items():
            if op_id in prob.frozen or op_id not in self.start:
                continue
            b = m.new_bool_var(f"moved_{op_id}")
            ref = ticks(start, up=False)
            m.add(self.start[op_id] >= ref - shift).only_enforce_if(~b)
            m.add(self.start[op_id] <= ref + shift).only_enforce_if(~b)
            m.add(self.op_row[op_id] == cell[0]).only_enforce_if(~b)
            m.add(self.op_col[op_id] == cell[1]).only_enforce_if(~b)
            moved.append(b)
        return cp_model.LinearExpr.sum(moved)

    def _weighted_tardiness(self) -> cp_model.LinearExpr:
        """Σ_o w_o T_o in ticks over the orders with a due date and a positive weight."""
        prob, m = self.inst.problem, self.m
        terms: list[cp_model.LinearExpr] = []
        ends_of: dict[str, list[cp_model.IntVar]] = {}
        for o in prob.operations:
            ends_of.setdefault(o.order, []).append(self.end[o.id])
        for order in prob.order_windows:
            due, w = objective.due_s(prob, order), objective.weight(prob, order)
            ends = ends_of.get(order, [])
            if due is None or w == 0 or not ends:
                continue
            late = m.new_int_var(0, self.H, f"tardiness_{order}")
            due_ticks = ticks(due, up=False)
            self.tardiness[order] = (late, due_ticks)
            for end in ends:
                m.add(late >= end - due_ticks)
            terms.append(w * late)
        return cp_model.LinearExpr.sum(terms)

    # ............................................................ travel terms
    def _travel_table(self, speed_m_s: float) -> list[int]:
        prob = self.inst.problem
        return [ticks(d * prob.cell_size_m / speed_m_s) for d in range(prob.rows + prob.cols + 1)]

    def _distance(
        self,
        r1: Expr,
        c1: Expr,
        r2: Expr,
        c2: Expr,
    ) -> cp_model.IntVar:
        """Manhattan cell distance of two (row, col) expressions, as a variable."""
        m, prob = self.m, self.inst.problem
        dr = m.new_int_var(0, prob.rows, "")
        dc = m.new_int_var(0, prob.cols, "")
        m.add_abs_equality(dr, r1 - r2)
        m.add_abs_equality(dc, c1 - c2)
        d = m.new_int_var(0, prob.rows + prob.cols, "")
        m.add(d == dr + dc)
        return d

    def _timed(self, dist: cp_model.IntVar, table: list[int]) -> Expr:
        """The travel time `table[dist]`: linear when the table is, else an element."""
        if all(table[d] == d * table[1] for d in range(len(table))) if len(table) > 1 else True:
            return dist * (table[1] if len(table) > 1 else 0)
        t = self.m.new_int_var(0, max(table), "")
        self.m.add_element(dist, table, t)
        return t

    # ..................................................................... hint
    def add_hint(
        self,
        sol: Solution,
        mapping: dict[int, int],
        unit_seq: dict[str, list[int]] | None = None,
        transporter_of: dict[str, str] | None = None,
    ) -> None:
        """Hint every variable with the value `sol` gives it (`mapping`: its stations to
        slots); the exact model also takes the plan's units and transporters."""
        prob, inst = self.inst.problem, self.inst
        self._hinted = set()
        used = {mapping[i]: st for i, st in enumerate(sol.stations)}
        if self.unit_lit and unit_seq is not None:
            on = {(mapping[i], u) for u, seq in unit_seq.items() for i in seq}
            for k, lit in self.unit_lit.items():
                self._hint(lit, 1 if k in on else 0)
        if self.tr_lit and transporter_of is not None:
            for (y, t), lit in self.tr_lit.items():
                self._hint(lit, 1 if transporter_of.get(y) == t else 0)
        for s in self.slots:
            if s.frozen_id is not None:
                if s.index in used:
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
            for (o, sj), lit in self.assign.items():
                if o == op.id:
                    self._hint(lit, 1 if sj == si else 0)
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
        done = objective.completion_ticks(inst, sol)
        for order, (late, due) in self.tardiness.items():
            self._hint(late, max(0, done.get(order, 0) - due))

    def _hint(self, var: cp_model.IntVar, value: int) -> None:
        """Hint a variable once; constants (fixed domains) are left alone."""
        idx = var.index
        if idx < 0 or idx in self._hinted:
            return
        dom = list(self.m.proto.variables[idx].domain)
        if len(dom) == 2 and dom[0] == dom[1]:
            return
        self._hinted.add(idx)
        self.m.add_hint(var, int(value))

    # ..................................................................... solve
    def solve(
        self,
        time_limit_s: float,
        threads: int,
        tracker: ProgressTracker | None = None,
        log: bool = False,
        seed: int = 0,
        stall_s: float | None = None,
    ) -> CpResult:
        """Solve; `stall_s` stops the search when no better solution came for that long."""
        run = run_cp_sat(self.m, time_limit_s, threads, tracker, log=log, seed=seed,
                         stall_s=stall_s, reported=self._reported())  # fmt: skip
        if not run.has_solution:
            return CpResult(None, run.status, 0, run.wall_s)
        bound = math.ceil(run.solver.best_objective_bound)
        return CpResult(self.extract(run.solver), run.status, bound, run.wall_s)

    def _reported(self) -> cp_model.IntVar | None:
        """What progress reports show: the objective itself (None) when it is the makespan,
        else the makespan variable (a weighted sum is no time)."""
        return None if self.inst.problem.minimises_makespan else self.makespan

    def extract(self, solver: cp_model.CpSolver) -> Solution:
        """The plan in ticks that the solver's solution describes."""
        prob, inst = self.inst.problem, self.inst
        index_of: dict[int, int] = {}
        stations: list[Station] = []
        for s in self.slots:
            if not solver.value(self.present[s.index]):
                continue
            cell = next(c for c in s.cells if solver.value(self.zcell[(s.index, c)]))
            index_of[s.index] = len(stations)
            stations.append(
                Station(
                    s.kind,
                    cell,
                    solver.value(self.setup_v[s.index]),
                    solver.value(self.dissolve_v[s.index]),
                    s.frozen_id,
                )
            )
        op_station: dict[str, int] = {}
        op_start: dict[str, int] = {}
        for (o, si), lit in self.assign.items():
            if solver.value(lit):
                op_station[o] = index_of[si]
        for o in self.start:
            op_start[o] = solver.value(self.start[o])
        sequence: dict[str, list[str]] = {}
        for a in prob.assemblies:
            sequence[a.id] = sorted(a.operations, key=lambda o: (op_start[o], o))
            # zero-length operations: follow the circuit to break start-time ties exactly
            succ: dict[str, str] = {}
            for (aid, x, y), lit in self.arcs.items():
                if aid == a.id and solver.value(lit):
                    succ[x] = y
            seq: list[str] = []
            cur = succ.get("")
            while cur:
                seq.append(cur)
                cur = succ.get(cur)
            if len(seq) == len(a.operations):
                sequence[a.id] = seq
        transport_start = {
            y: solver.value(ts) for y, ts in self.tstart.items() if solver.value(self.moved[y])
        }
        sol = Solution(stations, op_station, op_start, sequence, transport_start)
        if self.exact:
            useq: dict[str, list[int]] = {u.id: [] for u in prob.units}
            for (si, u), lit in self.unit_lit.items():
                if solver.value(lit):
                    useq[u].append(index_of[si])
            for u in useq:
                useq[u].sort(key=lambda i: (stations[i].setup, i))
            sol.unit_seq = useq
            sol.transporter_of = {
                y: t
                for (y, t), lit in self.tr_lit.items()
                if y in transport_start and solver.value(lit)
            }
        sol.finish(inst)
        return sol
