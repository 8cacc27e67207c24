"""The planning problem in the domain's terms: what every engine (CP-SAT, bounds, MILP) reads.

Built from a `Case` (the knowledge graph is read back into a Case by
`lmas_kg.knowledge.loading.read_case`), optionally with a `PlanningState` for planning
from the middle of an execution (REORGANIZATION). Everything here is plain data plus
small helpers; no solver is imported.

Conventions
- Times are seconds (floats) in this module; engines scale them to integer ticks with
  `ticks()` (ceil for travel, so a schedule converted back stays valid).
- A cell is `(row, col)`; distances are Manhattan over cells times `cell_size_m`.
- Spare equipment types (`spare_for`) never build stations here (SA03): they are only
  used by LOCAL_FIX in the execution layer.
- Transporters (kind `transporter`) carry sub-assemblies and never build stations (SA02).

One piece (over 500 lines): it is the one vocabulary every engine reads, and the state
(`PlanningState.from_schedule` and its helpers) is built from the same frozen records
that `PlanningProblem` turns into release times and kept stations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from lmas_kg.knowledge.case import Case, Cell
from lmas_kg.planning.geometry import as_cell, cells_apart, travel_s
from lmas_kg.planning.schedule import PlannedOperation, PlannedStation, Schedule

TICKS_PER_S = 10  # engines work in 0.1 s ticks


def ticks(seconds: float, *, up: bool = True) -> int:
    """Seconds as integer ticks (rounded up by default, so allowances stay safe)."""
    x = seconds * TICKS_PER_S
    r = round(x)
    if abs(x - r) < 1e-6:
        return int(r)
    return math.ceil(x) if up else math.floor(x)


def seconds(t: int) -> float:
    return round(t / TICKS_PER_S, 6)


@dataclass(frozen=True)
class Operation:
    """One operation of one assembly instance (`AH-<n>-OP-<type>`)."""

    id: str
    assembly: str
    order: str
    operation_type: str
    options: tuple[tuple[str, float], ...]  # (station type, processing time s), sorted by time
    release_s: float  # the order's earliest start (or `now` when planning from a state)

    @property
    def min_time_s(self) -> float:
        return min(p for _, p in self.options) if self.options else math.inf

    def time_on(self, station_type: str) -> float | None:
        for t, p in self.options:
            if t == station_type:
                return p
        return None


@dataclass(frozen=True)
class Assembly:
    """One assembly instance with the precedence DAG over its operations (operation ids)."""

    id: str
    assembly_type: str
    order: str
    operations: tuple[str, ...]
    precedence: tuple[tuple[str, str], ...]
    release_s: float

    @cached_property
    def predecessors(self) -> dict[str, frozenset[str]]:
        pred: dict[str, set[str]] = {o: set() for o in self.operations}
        for a, b in self.precedence:
            pred[b].add(a)
        return {k: frozenset(v) for k, v in pred.items()}

    @cached_property
    def successors(self) -> dict[str, frozenset[str]]:
        succ: dict[str, set[str]] = {o: set() for o in self.operations}
        for a, b in self.precedence:
            succ[a].add(b)
        return {k: frozenset(v) for k, v in succ.items()}

    @cached_property
    def ancestors(self) -> dict[str, frozenset[str]]:
        """All transitive predecessors of each operation."""
        out: dict[str, frozenset[str]] = {}
        for o in self.topological_order():
            acc: set[str] = set()
            for p in self.predecessors[o]:
                acc.add(p)
                acc |= out[p]
            out[o] = frozenset(acc)
        return out

    @cached_property
    def descendants(self) -> dict[str, frozenset[str]]:
        out: dict[str, set[str]] = {o: set() for o in self.operations}
        for o, anc in self.ancestors.items():
            for a in anc:
                out[a].add(o)
        return {k: frozenset(v) for k, v in out.items()}

    def topological_order(self, key: Callable[[str], Any] | None = None) -> list[str]:
        """A topological order (Kahn), ties broken by `key` (default: file order)."""
        index = {o: i for i, o in enumerate(self.operations)}
        key = key or index.__getitem__
        indeg = {o: len(self.predecessors[o]) for o in self.operations}
        ready = sorted((o for o, d in indeg.items() if d == 0), key=key)
        out: list[str] = []
        while ready:
            o = ready.pop(0)
            out.append(o)
            for s in self.successors[o]:
                indeg[s] -= 1
                if indeg[s] == 0:
                    ready.append(s)
            ready.sort(key=key)
        if len(out) != len(self.operations):
            raise ValueError(f"precedence of {self.id} has a cycle")
        return out

    def may_follow_directly(self, a: str, b: str) -> bool:
        """Can `b` be the very next operation after `a` in some topological order?"""
        if a == b or b in self.ancestors[a]:
            return False
        # no operation may be forced strictly between them
        return not (self.descendants[a] & self.ancestors[b])

    def may_be_first(self, o: str) -> bool:
        return not self.predecessors[o]

    def may_be_last(self, o: str) -> bool:
        return not self.successors[o]


@dataclass(frozen=True)
class StationKind:
    """A station type: setup time, equipment needed (spares excluded), processing times."""

    id: str
    setup_s: float
    needs: tuple[tuple[str, int], ...]  # (equipment type, count)
    processing_s: dict[str, float]  # operation type -> seconds

    def can_do(self, operation_type: str) -> bool:
        return operation_type in self.processing_s


@dataclass(frozen=True)
class Unit:
    """A mobile equipment unit (or transporter): where it is and when it is free."""

    id: str
    equipment_type: str
    cell: Cell
    speed_m_s: float
    release_s: float = 0.0


@dataclass(frozen=True)
class FrozenStation:
    """A station that exists (or existed) in the state: its formation is history."""

    id: str
    station_type: str
    cell: Cell
    equipment: tuple[str, ...]
    setup_start_s: float
    ready_s: float
    dissolve_s: float | None  # None: still standing; dissolves when the plan says
    accepts_new_work: bool = True  # False when one of its units failed
    # a formation a failure abandoned before any work, (when, the failed units): the units
    # that set out for it (`equipment`) are released at its cell when they are there
    abandoned: tuple[float, tuple[str, ...]] | None = None


@dataclass(frozen=True)
class FrozenOperation:
    id: str
    station: str
    start_s: float
    end_s: float


@dataclass
class PlanningState:
    """The factory at `now_s`; the empty state (now 0, nothing frozen) is planning from scratch.

    - `operations`: executed and running operations, kept as they are.
    - `stations`: stations whose formation has begun (kept; their units stay until they
      dissolve); `dissolve_s` set for those already dissolved.
    - `unit_positions`: for units not bound to a standing station, their cell and the time
      they are free (e.g. the dissolve time of their last station).
    - `failed_units`: never used again.
    - `history`: transports and equipment moves already begun, copied into the answer.
    - `stranded`: assemblies carried to a station that then failed, with the cell where
      they wait, since when, and the transporter that brought them (the disruption layer
      sends them on from there).
    - `station_ids`: the ids of every station of the plan the state comes from; a new
      station never takes one (their holons have a history, even when not kept).
    - `reference` and `stability_weight_s`: the plan in force's not yet started operations
      (planned start, cell); each one the new plan moves (another cell, or a start more
      than `objective.CHANGE_SHIFT_S` away) costs `stability_weight_s` seconds of makespan
      (0: changes are free). A live re-plan's way to trade makespan for a calmer plan.
    """

    now_s: float = 0.0
    operations: dict[str, FrozenOperation] = field(default_factory=dict)
    stations: dict[str, FrozenStation] = field(default_factory=dict)
    unit_positions: dict[str, tuple[Cell, float]] = field(default_factory=dict)
    failed_units: frozenset[str] = frozenset()
    history: Schedule | None = None
    stranded: dict[str, tuple[Cell, float, str]] = field(default_factory=dict)
    station_ids: frozenset[str] = frozenset()
    reference: dict[str, tuple[float, Cell]] = field(default_factory=dict)
    stability_weight_s: float = 0.0

    @property
    def is_empty(self) -> bool:
        return self.now_s == 0 and not self.operations and not self.stations

    @classmethod
    def from_schedule(
        cls, case: Case, schedule: Schedule, now_s: float, failed_units: Iterable[str] = ()
    ) -> PlanningState:
        """The state at `now_s` of a factory executing `schedule` exactly.

        Frozen: operations started before now, and the operation an assembly's last begun
        transport carries it to (it is on its way there or waits there), unless that
        operation's station holds a failed unit: then the assembly is `stranded` at that
        cell. Kept: stations with a frozen operation or with a unit already on its way; a
        kept station holding a failed unit takes no new work and dissolves when its running
        operation ends (SA21). A station still forming when one of its units failed (no
        operation there yet) is abandoned: it is kept only for the units that already set
        out for it, which are released at its cell once there (`abandoned`); the others
        never leave. The history holds the begun transports and every move of a kept
        station's units, also of a unit that has not left yet (the planner emits no moves
        for kept stations, so it would never arrive otherwise).
        """
        failed = frozenset(failed_units)
        frozen, stranded = _frozen_operations(schedule, now_s, failed)
        stations = _kept_stations(schedule, now_s, failed, frozen)
        positions = _free_positions(case, schedule, now_s, stations)
        history = Schedule(
            case=schedule.case,
            status="history",
            makespan_s=None,
            lower_bound_s=None,
            gap=None,
            solve_time_s=0.0,
            solver={},
            transports=[t for t in schedule.transports if t.start_s < now_s],
            equipment_moves=[
                m
                for m in schedule.equipment_moves
                if m.station in stations
                and (
                    stations[m.station].abandoned is None
                    or m.equipment in stations[m.station].equipment
                )
            ],
        )
        ids = frozenset(s.id for s in schedule.stations)
        return cls(now_s, frozen, stations, positions, failed, history, stranded, ids)


def _frozen_operations(
    schedule: Schedule, now_s: float, failed: frozenset[str]
) -> tuple[dict[str, FrozenOperation], dict[str, tuple[Cell, float, str]]]:
    """The operations `from_schedule` freezes, and the stranded assemblies."""
    by_id = {s.id: s for s in schedule.stations}
    ops_by_asm: dict[str, list[PlannedOperation]] = {}
    for o in schedule.operations:
        ops_by_asm.setdefault(o.assembly, []).append(o)
    frozen: dict[str, FrozenOperation] = {}
    stranded: dict[str, tuple[Cell, float, str]] = {}
    for asm, ops in ops_by_asm.items():
        ops.sort(key=lambda o: (o.start_s, o.id))
        for o in ops:
            if o.start_s < now_s:
                frozen[o.id] = FrozenOperation(o.id, o.station, o.start_s, o.end_s)
        begun = [t for t in schedule.transports if t.assembly == asm and t.start_s < now_s]
        if not begun:
            continue
        last = max(begun, key=lambda t: t.start_s)
        nxt = next((o for o in ops if o.start_s >= last.start_s - 1e-9), None)
        if nxt is None or nxt.id in frozen:
            continue
        if failed & set(by_id[nxt.station].equipment):
            stranded[asm] = (as_cell(last.to_cell), last.end_s, last.transporter)
        else:
            frozen[nxt.id] = FrozenOperation(nxt.id, nxt.station, nxt.start_s, nxt.end_s)
    return frozen, stranded


def _kept_stations(
    schedule: Schedule, now_s: float, failed: frozenset[str], frozen: dict[str, FrozenOperation]
) -> dict[str, FrozenStation]:
    moving = {m.station for m in schedule.equipment_moves if m.start_s < now_s}
    used = {f.station for f in frozen.values()}
    stations: dict[str, FrozenStation] = {}
    for s in schedule.stations:
        if s.id not in used and s.id not in moving:
            continue
        if "abandoned" in s.extra:  # by an earlier re-plan: as it was
            stations[s.id] = _abandoned_before(s)
            continue
        has_failed = bool(failed & set(s.equipment))
        if has_failed and s.id not in used and s.ready_s > now_s:  # still forming
            abandoned = _abandoned(schedule, s, now_s, failed)
            if abandoned is not None:
                stations[s.id] = abandoned
            continue
        last_end = max((f.end_s for f in frozen.values() if f.station == s.id), default=s.ready_s)
        dissolve: float | None = None
        if s.dissolve_s < now_s:
            dissolve = s.dissolve_s
        elif has_failed:
            dissolve = max(now_s, last_end, s.ready_s)
        stations[s.id] = FrozenStation(
            s.id,
            s.station_type,
            as_cell(s.cell),
            tuple(s.equipment),
            s.setup_start_s,
            s.ready_s,
            dissolve,
            accepts_new_work=not has_failed,
        )
    return stations


def _abandoned(
    schedule: Schedule, s: PlannedStation, now_s: float, failed: frozenset[str]
) -> FrozenStation | None:
    """The station `s`, still forming when a unit of it failed, as abandoned (see
    `PlanningState.from_schedule`); None when no sound unit had set out for it."""
    begun = [
        m
        for m in schedule.equipment_moves
        if m.station == s.id and m.start_s < now_s and m.equipment not in failed
    ]
    if not begun:
        return None
    there = max(now_s, *(m.end_s for m in begun))
    units = tuple(dict.fromkeys(m.equipment for m in begun))
    return FrozenStation(
        s.id, s.station_type, as_cell(s.cell), units, there, there, there,
        accepts_new_work=False, abandoned=(now_s, tuple(sorted(failed & set(s.equipment)))),
    )  # fmt: skip


def _abandoned_before(s: PlannedStation) -> FrozenStation:
    note = s.extra["abandoned"]
    return FrozenStation(
        s.id, s.station_type, as_cell(s.cell), tuple(s.equipment), s.setup_start_s, s.ready_s,
        s.dissolve_s, accepts_new_work=False,
        abandoned=(float(note["at_s"]), tuple(note["failed_units"])),
    )  # fmt: skip


def _free_positions(
    case: Case, schedule: Schedule, now_s: float, stations: dict[str, FrozenStation]
) -> dict[str, tuple[Cell, float]]:
    """Units: their last dissolved kept station; transporters: their last begun drop-off."""
    positions: dict[str, tuple[Cell, float]] = {}
    for u in case.equipment:
        last: tuple[Cell, float] | None = None
        for s in stations.values():
            if s.dissolve_s is None or u.id not in s.equipment:
                continue
            if last is None or s.dissolve_s > last[1]:
                last = (s.cell, s.dissolve_s)
        if last is not None:
            positions[u.id] = last
    for t in schedule.transports:
        if t.start_s < now_s:
            prev = positions.get(t.transporter)
            if prev is None or t.end_s > prev[1]:
                positions[t.transporter] = (as_cell(t.to_cell), t.end_s)
    return positions


@dataclass
class PlanningProblem:
    """Operations, assemblies with DAGs, station kinds, units, transporters, cells."""

    name: str
    rows: int
    cols: int
    cell_size_m: float
    resource_area: Cell
    allowed_cells: tuple[Cell, ...]
    operations: tuple[Operation, ...]
    assemblies: tuple[Assembly, ...]
    station_kinds: tuple[StationKind, ...]
    units: tuple[Unit, ...]  # station-building units (no transporters, no spares, no failed)
    transporters: tuple[Unit, ...]
    order_windows: dict[str, tuple[float, float | None]]  # order -> (earliest, latest)
    state: PlanningState = field(default_factory=PlanningState)
    unit_types_all: dict[str, str] = field(default_factory=dict)  # every unit id -> type
    order_priority: dict[str, int] = field(default_factory=dict)  # order -> priority, if given
    objective: str = "makespan"  # makespan | weighted_tardiness (planning/objective.py)

    @property
    def weighs_changes(self) -> bool:
        """Does a change of the plan in force cost (`PlanningState.stability_weight_s`)?"""
        return self.state.stability_weight_s > 0 and bool(self.state.reference)

    @property
    def minimises_makespan(self) -> bool:
        """Is the makespan alone what the engines minimise (so their bounds bound it)?"""
        return self.objective == "makespan" and not self.weighs_changes

    # ------------------------------------------------------------------ building
    @classmethod
    def from_case(
        cls, case: Case, state: PlanningState | None = None, *, objective: str | None = None
    ) -> PlanningProblem:
        """The problem of `case` (from `state`); `objective` overrides the case's."""
        state = state or PlanningState()
        now = state.now_s
        eq_types = {e.id: e for e in case.equipment_types}
        spare = {e.id for e in case.equipment_types if e.spare_for is not None}
        transporter_types = {e.id for e in case.equipment_types if e.is_transporter}
        kinds = tuple(
            StationKind(
                id=s.id,
                setup_s=s.setup_time_s,
                needs=tuple(
                    (r.equipment_type, r.count)
                    for r in s.equipment
                    if r.equipment_type not in spare and r.count > 0
                ),
                processing_s={c.operation_type: c.processing_time_s for c in s.capabilities},
            )
            for s in case.station_types
        )
        windows = {o.id: (o.earliest_start_s, o.latest_finish_s) for o in case.orders.orders}
        ops: list[Operation] = []
        asms: list[Assembly] = []
        for inst in case.assemblies():
            atype = case.assembly_type(inst.assembly_type)
            release = max(windows[inst.order][0], 0.0)
            ids = tuple(inst.operation_id(o.operation_type) for o in atype.operations)
            for spec in atype.operations:
                options = sorted(
                    (
                        (k.id, k.processing_s[spec.operation_type])
                        for k in kinds
                        if k.can_do(spec.operation_type)
                    ),
                    key=lambda x: (x[1], x[0]),
                )
                oid = inst.operation_id(spec.operation_type)
                op_release = release if oid in state.operations else max(release, now)
                ops.append(
                    Operation(
                        oid, inst.id, inst.order, spec.operation_type, tuple(options), op_release
                    )
                )
            prec = tuple((inst.operation_id(a), inst.operation_id(b)) for a, b in atype.precedence)
            asms.append(Assembly(inst.id, inst.assembly_type, inst.order, ids, prec, release))
        units: list[Unit] = []
        transporters: list[Unit] = []
        bound = {u for s in state.stations.values() if s.dissolve_s is None for u in s.equipment}
        for u in case.equipment:
            if u.id in state.failed_units or u.equipment_type in spare:
                continue
            cell, rel = state.unit_positions.get(u.id, (u.location, 0.0))
            if u.id not in bound:
                rel = max(rel, now)
            unit = Unit(u.id, u.equipment_type, cell, eq_types[u.equipment_type].speed_m_s, rel)
            if u.equipment_type in transporter_types:
                transporters.append(unit)
            else:
                units.append(unit)
        return cls(
            name=case.name,
            rows=case.shop_floor.rows,
            cols=case.shop_floor.cols,
            cell_size_m=case.shop_floor.cell_size_m,
            resource_area=case.shop_floor.resource_area,
            allowed_cells=tuple(case.shop_floor.allowed_station_cells()),
            operations=tuple(ops),
            assemblies=tuple(asms),
            station_kinds=kinds,
            units=tuple(units),
            transporters=tuple(transporters),
            order_windows=windows,
            state=state,
            unit_types_all={u.id: u.equipment_type for u in case.equipment},
            order_priority={o.id: o.priority for o in case.orders.orders if o.priority is not None},
            objective=objective or case.orders.optimization.objective,
        )

    # ------------------------------------------------------------------ lookups
    @cached_property
    def operation_by_id(self) -> dict[str, Operation]:
        return {o.id: o for o in self.operations}

    @cached_property
    def assembly_by_id(self) -> dict[str, Assembly]:
        return {a.id: a for a in self.assemblies}

    @cached_property
    def kind_by_id(self) -> dict[str, StationKind]:
        return {k.id: k for k in self.station_kinds}

    @cached_property
    def unit_by_id(self) -> dict[str, Unit]:
        return {u.id: u for u in (*self.units, *self.transporters)}

    def units_of_type(self, equipment_type: str) -> list[Unit]:
        return [u for u in self.units if u.equipment_type == equipment_type]

    @cached_property
    def unit_count(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for u in self.units:
            out[u.equipment_type] = out.get(u.equipment_type, 0) + 1
        return out

    def buildable(self, kind: StationKind) -> bool:
        """Does enough (non-failed, non-spare) equipment exist to form this station type?"""
        return all(self.unit_count.get(e, 0) >= n for e, n in kind.needs)

    @cached_property
    def buildable_kinds(self) -> tuple[StationKind, ...]:
        return tuple(k for k in self.station_kinds if self.buildable(k))

    def options(self, op: Operation) -> list[tuple[str, float]]:
        """The station types that can do `op` and can be formed, with processing times."""
        ok = {k.id for k in self.buildable_kinds}
        return [(t, p) for t, p in op.options if t in ok]

    @property
    def frozen(self) -> dict[str, FrozenOperation]:
        return self.state.operations

    @property
    def open_operations(self) -> list[Operation]:
        return [o for o in self.operations if o.id not in self.state.operations]

    # ------------------------------------------------------------------ geometry
    def cells_apart(self, a: Cell, b: Cell) -> int:
        return cells_apart(a, b)

    def distance_m(self, a: Cell, b: Cell) -> float:
        return cells_apart(a, b) * self.cell_size_m

    def travel_s(self, a: Cell, b: Cell, speed_m_s: float) -> float:
        """Seconds from `a` to `b` at `speed_m_s` (`geometry.travel_s` on this floor)."""
        return travel_s(a, b, speed_m_s, self.cell_size_m)

    def travel_ticks(self, a: Cell, b: Cell, speed_m_s: float) -> int:
        return ticks(self.travel_s(a, b, speed_m_s))

    def cells_by_nearness(self, origin: Cell | None = None) -> list[Cell]:
        """Allowed station cells, nearest to `origin` (default the resource area) first."""
        o = origin or self.resource_area
        return sorted(self.allowed_cells, key=lambda c: (self.cells_apart(o, c), c))

    # ------------------------------------------------------------------ diagnosis
    def infeasibility_reasons(self) -> list[str]:
        """Why no schedule can exist, in domain terms (empty when none is known)."""
        reasons: list[str] = []
        kinds = {k.id: k for k in self.station_kinds}
        for op in self.open_operations:
            if not op.options:
                reasons.append(
                    f"operation type {op.operation_type} (of {op.assembly}) is offered by no "
                    "station type"
                )
            elif not self.options(op):
                missing = sorted(
                    {
                        f"{n} x {e} (have {self.unit_count.get(e, 0)})"
                        for t, _ in op.options
                        for e, n in kinds[t].needs
                        if self.unit_count.get(e, 0) < n
                    }
                )
                reasons.append(
                    f"operation type {op.operation_type} (of {op.assembly}) has no station "
                    f"type whose equipment exists: missing {', '.join(missing)}"
                )
        if not self.allowed_cells:
            reasons.append("the shop floor has no cell where a station may be formed")
        # deduplicate (many instances of one type)
        seen: set[str] = set()
        out = []
        for r in reasons:
            key = r.split(" (of ")[0] + r.split(")", 1)[-1]
            if key not in seen:
                seen.add(key)
                out.append(r)
        return out
