"""The exact MILP's model (Pyomo): variables, constraint groups, MIP start, extraction.

Times in seconds, M a horizon-sized constant. One method per constraint group of
docs/planning.md ("The exact MILP"), added in this order:
* `_add_slots`: for each buildable station type k, one optional slot per operation k can
  do (a station without operations is useless, so this loses no solution). Slot s has
  `used[s]`, a cell (`w[s,c]`, one allowed cell if used), its units (`u[s,j]`, exactly
  the counts its type needs), a setup start `ss[s]` (every unit arrives just then, after
  its release and the trip from its location), `ready = ss + setup_k` and a dissolve
  time `ds[s]`; slots of one type are used in order.
* `_add_operations`: `a[o,s]` puts o on one slot of a capable type; `st[o]`, end = st +
  the processing time on the chosen type; `st >= ready`, `ds >= end`, `st >= release`.
* `_add_operation_order`: two operations of different assemblies on one slot do not
  overlap (`q[o,o']` orders them).
* `_add_assemblies`: `nxt[o,o']` (only where o' may directly follow o in the precedence
  DAG) forms a path through the assembly's operations, which respect the DAG.
* `_add_transports`: along the path the next operation starts after the previous ends
  (so any topological order is possible and operations never overlap); `tn[o,o']` when
  o' follows o on another cell; a transporter `v[.,t]` then carries it within
  [end o, start o'] taking distance / speed, the first trip from its starting cell.
* `_add_transporter_order`: two transports of one transporter are ordered (`tq`) with
  the empty trip from drop-off to pick-up between them.
* `_add_slot_pairs`: `b[s,s']` = s dissolves before s' sets up; if neither is before the
  other they share no unit and no cell. A unit in both travels between their cells:
  `ss[s'] >= ds[s] + D[s,s'] * cell_size / speed` (D >= the Manhattan distance of the
  chosen cells).
* objective: the makespan `Cmax >= end[o]`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import pyomo.environ as pyo

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.milp_retime import MilpDecisions
from lmas_kg.planning.problem import Operation, PlanningProblem, StationKind, Unit
from lmas_kg.planning.schedule import PlannedOperation, PlannedTransport, Schedule


def _nearest(transports: list[PlannedTransport], at_s: float) -> PlannedTransport | None:
    """The transport that starts nearest `at_s` (the first of equals), if any."""
    return min(transports, key=lambda t: abs(t.start_s - at_s), default=None)


@dataclass
class MilpSlot:
    id: str
    kind: StationKind
    index: int  # among the slots of its kind


@dataclass
class MilpModel:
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
        self.slots: list[MilpSlot] = []
        for k in kinds.values():
            n = sum(1 for o in self.ops if any(t == k.id for t, _ in p.options(o)))
            self.slots += [MilpSlot(f"{k.id}#{i}", k, i) for i in range(n)]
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
        self._C = list(range(len(self.cells)))  # cell indices
        self._T = [t.id for t in self.transporters]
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

    def slot_options(self, op: Operation) -> list[tuple[MilpSlot, float]]:
        times = dict(self.p.options(op))
        return [(s, times[s.kind.id]) for s in self.slots if s.kind.id in times]

    def uses(self, slot: MilpSlot, unit: Unit) -> bool:
        return any(e == unit.equipment_type for e, _ in slot.kind.needs)

    # building ----------------------------------------------------------------

    def _build(self) -> None:
        """The groups of docs/planning.md ("The exact MILP"), added in this order."""
        self.m = pyo.ConcreteModel()
        self._declare_variables()
        self._add_slots()
        self._add_operations()
        self._add_operation_order()
        self._add_assemblies()
        self._add_transports()
        self._add_transporter_order()
        self._add_slot_pairs()
        self.m.obj = pyo.Objective(expr=self.m.Cmax)

    def _declare_variables(self) -> None:
        """The slots', operations' and assemblies' variables, and each operation's end."""
        m = self.m
        S = [s.id for s in self.slots]
        C = self._C
        op_ids = [o.id for o in self.ops]
        T = self._T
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

        def proc(o: str) -> Any:
            return sum(t * m.a[o, s.id] for s, t in self.slot_options(self.op_by_id[o]))

        self.end = {o: m.st[o] + proc(o) for o in op_ids}

    def _add_slots(self) -> None:
        """Slots: one cell, exactly the type's units, setup before dissolve, symmetry by
        type; each unit arrives after its release and the trip from its start cell."""
        p, m, M, C, add = self.p, self.m, self.M, self._C, self.m.c.add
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
                        m.w[s.id, c] * p.travel_s(u.cell, self.cells[c], u.speed_m_s) for c in C
                    )
                    add(m.ss[s.id] >= u.release_s + travel - M * (1 - m.u[s.id, u.id]))

    def _add_operations(self) -> None:
        """Operations: one slot, release, within the station's working life, its cell."""
        m, M, C, add, end = self.m, self.M, self._C, self.m.c.add, self.end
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

    def _add_operation_order(self) -> None:
        """`q[o,o']` orders two operations of different assemblies that share a slot."""
        m, M, add, end = self.m, self.M, self.m.c.add, self.end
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

    def _share_slot(self, a: Operation, b: Operation) -> bool:
        ka = {k for k, _ in self.p.options(a)}
        return any(k in ka for k, _ in self.p.options(b))

    def _add_assemblies(self) -> None:
        """Assemblies: `nxt` builds a path through each assembly's operations (only where
        the DAG lets o' follow o directly), and the DAG's precedences hold."""
        m, C, add, end = self.m, self._C, self.m.c.add, self.end
        op_ids = [o.id for o in self.ops]
        row = {c: self.cells[c][0] for c in C}
        col = {c: self.cells[c][1] for c in C}
        self._op_row = {o: sum(row[c] * m.cell[o, c] for c in C) for o in op_ids}
        self._op_col = {o: sum(col[c] * m.cell[o, c] for c in C) for o in op_ids}
        m.TD = pyo.Var(self.arcs, domain=pyo.NonNegativeReals)
        for asm in self.p.assemblies:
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

    def _add_transports(self) -> None:
        """Transports: along the path, `tn` is set when the cell changes; exactly one
        transporter `v` then carries the assembly inside [end o, start o'], taking
        distance / speed (`TD` >= the Manhattan distance), after reaching the pick-up."""
        p, m, M, C, T, add, end = self.p, self.m, self.M, self._C, self._T, self.m.c.add, self.end
        R, K, cs = self._op_row, self._op_col, p.cell_size_m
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
                    m.cell[a, c] * p.travel_s(t.cell, self.cells[c], t.speed_m_s) for c in C
                )
                add(m.ts[a, b] >= t.release_s + from_start - M * (1 - m.v[a, b, t.id]))
                add(m.te[a, b] >= m.ts[a, b] + m.TD[a, b] * cs / t.speed_m_s
                    - M * (1 - m.v[a, b, t.id]))  # fmt: skip

    def _add_transporter_order(self) -> None:
        """Two transports on one transporter are ordered (`tq`), with the empty trip from
        the earlier drop-off to the later pick-up between them (`ED`)."""
        m, M, add = self.m, self.M, self.m.c.add
        R, K, cs = self._op_row, self._op_col, self.p.cell_size_m
        pairs = list(itertools.combinations(self.arcs, 2)) if self._T else []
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

    def _add_slot_pairs(self) -> None:
        """Slot pairs: `b[s,s']` says s dissolves before s' sets up; two slots that overlap
        in time share no unit and no cell; a unit used by both travels `D` cells between."""
        m, M, C, add, cs = self.m, self.M, self._C, self.m.c.add, self.p.cell_size_m
        S = [s.id for s in self.slots]
        row = {c: self.cells[c][0] for c in C}
        col = {c: self.cells[c][1] for c in C}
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
        slot_of: dict[str, MilpSlot] = {}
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
            if as_cell(st.cell) not in cell_index:
                return False
            last = max(o.end_s for o in by_station[st_id])
            times[slot.id] = (st.setup_start_s, max(last, st.ready_s))
            m.used[slot.id].set_value(1)
            m.w[slot.id, cell_index[as_cell(st.cell)]].set_value(1)
            for u in st.equipment:
                if (slot.id, u) in m.u:
                    m.u[slot.id, u].set_value(1)
            m.ss[slot.id].set_value(st.setup_start_s)
            m.ds[slot.id].set_value(times[slot.id][1])
        for o in ops.values():
            on = slot_of.get(o.station)
            if on is None or (o.id, on.id) not in m.a:
                return False
            m.a[o.id, on.id].set_value(1)
            m.st[o.id].set_value(o.start_s)
            m.cell[o.id, cell_index[as_cell(st_data[o.station].cell)]].set_value(1)
        makespan = max(o.end_s for o in ops.values())
        m.Cmax.set_value(max(makespan, self.floor))
        for (a, b), q in m.q.items():
            q.set_value(1 if ops[a].start_s <= ops[b].start_s else 0)
        cell_of = {o: as_cell(st_data[r.station].cell) for o, r in ops.items()}
        transport_of: dict[str, list[PlannedTransport]] = {}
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
                    carried = _nearest(transport_of.get(asm.id, []), ops[a].end_s)
                    if carried is None or (a, b, carried.transporter) not in m.v:
                        return False
                    m.v[a, b, carried.transporter].set_value(1)
                    m.ts[a, b].set_value(carried.start_s)
                    m.te[a, b].set_value(carried.end_s)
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

    def _used_slot_cell(self, slot_id: str) -> Cell:
        cell = self._slot_cell(slot_id)
        assert cell is not None, f"{slot_id} holds operations, so it has a cell"
        return cell

    # extraction --------------------------------------------------------------

    def extract(self) -> Schedule:
        """The solution's decisions, re-timed to their earliest times."""
        m = self.m
        on: dict[str, str] = {}  # op -> slot
        for (o, s), var in m.a.items():
            if (var.value or 0) > 0.5:
                on[o] = s
        stations = sorted({s for s in on.values()}, key=lambda s: (m.ss[s].value, s))
        cell = {s: self._used_slot_cell(s) for s in stations}
        units = {
            s: [u.id for u in self.units if (s, u.id) in m.u and (m.u[s, u.id].value or 0) > 0.5]
            for s in stations
        }
        start = {o: m.st[o].value for o in on}
        carrier: dict[tuple[str, str], str] = {}
        for (a, b, t), var in m.v.items():
            if (var.value or 0) > 0.5:
                carrier[a, b] = t
        plan = MilpDecisions(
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
