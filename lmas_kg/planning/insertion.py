"""Insertion: new assemblies placed into a running plan without changing any of it.

The live mode `insert` (docs/planning.md, "Planning while the plan runs"): everything of the
plan in force keeps its station, units, cells and times, executed or not. Each new
operation, assembly by assembly in precedence order, takes the earliest end among

- a gap of a standing station of a capable type (between its operations, within its life:
  the station's units are not held a second longer), or
- a new station on an allowed cell that is free for its whole life, formed from *free*
  units: units with nothing left to do in the plan (after their last station dissolves, or
  never used), which travel there from where they are,

and its sub-assembly is carried by a transporter in a gap of its trips (it reaches the
pick-up empty after its previous drop-off and the next trip's pick-up after this drop-off).
Nothing new starts before `not_before_s` (the commit time). A new station may grow when a
later new operation goes there, while its units and cell allow. This is a list heuristic
(milliseconds): it cannot move old work out of the way, which is what `replan` is for.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.objective import order_outcomes
from lmas_kg.planning.problem import (
    Assembly,
    Operation,
    PlanningProblem,
    PlanningState,
    StationKind,
)
from lmas_kg.planning.schedule import (
    Cell,
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)

EPS = 1e-6
_Trip = tuple[str, float, float]  # transporter, start, end
_Arrival = Callable[[Cell], tuple[float, _Trip | None] | None]  # when the sub-assembly is there
NEAREST_CELLS = 16  # cells tried for a new station, nearest the sub-assembly first


class NoInsertion(RuntimeError):
    """A new operation fits nowhere: no capable station has a gap and no free units can
    form one (every unit of a needed type stays busy in the plan to its end)."""


@dataclass
class _Station:
    plan: PlannedStation
    busy: list[tuple[float, float]]  # operations on it, sorted
    first_arrival_s: float
    new: bool = False


@dataclass
class _Free:
    """A unit with nothing left to do: where and from when."""

    cell: Cell
    at_s: float
    speed_m_s: float
    holder: str | None = None  # the new station it is in, if its last place is one


@dataclass
class _Trips:
    home: Cell
    release_s: float
    speed_m_s: float
    trips: list[PlannedTransport] = field(default_factory=list)


@dataclass
class _Option:
    end_s: float
    start_s: float
    station: _Station | None  # None: a new station (kind, cell, units below)
    trip: tuple[str, float, float] | None  # transporter, start, end
    kind: StationKind | None = None
    cell: Cell | None = None
    units: list[tuple[str, float, float]] = field(default_factory=list)  # unit, leave, arrive


def insert(
    case: Case,
    plan: Schedule,
    *,
    not_before_s: float,
    failed_units: frozenset[str] = frozenset(),
    station_ids: frozenset[str] = frozenset(),
) -> Schedule:
    """`plan` with the case's assemblies it does not hold inserted (see module doc);
    `NoInsertion` when one cannot be placed."""
    state = PlanningState(now_s=not_before_s, failed_units=failed_units)
    problem = PlanningProblem.from_case(case, state)
    planned = {o.id for o in plan.operations}
    todo = [a for a in problem.assemblies if not set(a.operations) <= planned]
    out = copy.deepcopy(plan)
    floor = _Floor(problem, out, not_before_s, failed_units, station_ids)
    for a in sorted(todo, key=lambda a: (a.release_s, a.id)):
        floor.place_assembly(a)
    ends = [o.end_s for o in out.operations]
    out.makespan_s = round(max(ends), 6) if ends else None
    out.status = "feasible"
    out.lower_bound_s, out.gap = None, None
    out.objective = problem.objective
    out.orders = order_outcomes(problem, out)
    out.stations.sort(key=lambda s: (s.setup_start_s, s.id))
    out.transports.sort(key=lambda t: (t.start_s, t.assembly))
    out.equipment_moves.sort(key=lambda m: (m.start_s, m.equipment))
    return out


class _Floor:
    """The plan's stations, free units, transporters and cells, and the insertion."""

    def __init__(
        self,
        problem: PlanningProblem,
        out: Schedule,
        not_before_s: float,
        failed: frozenset[str],
        station_ids: frozenset[str],
    ) -> None:
        self.problem, self.out, self.t0 = problem, out, not_before_s
        arrivals: dict[str, float] = {}
        for m in out.equipment_moves:
            arrivals[m.station] = min(arrivals.get(m.station, m.end_s), m.end_s)
        by_station: dict[str, list[tuple[float, float]]] = {s.id: [] for s in out.stations}
        for o in out.operations:
            by_station.setdefault(o.station, []).append((o.start_s, o.end_s))
        self.stations = [
            _Station(
                s,
                sorted(by_station[s.id]),
                min(arrivals.get(s.id, s.setup_start_s), s.setup_start_s),
            )
            for s in out.stations
        ]
        self.usable = [
            st
            for st in self.stations
            if "abandoned" not in st.plan.extra and not failed & set(st.plan.equipment)
        ]
        self.free = self._free_units(failed)
        self.of_type: dict[str, list[str]] = {}  # equipment type -> its usable units
        for u in self.free:
            self.of_type.setdefault(problem.unit_by_id[u].equipment_type, []).append(u)
        self.trips = {t.id: _Trips(t.cell, t.release_s, t.speed_m_s) for t in problem.transporters}
        for tr in sorted(out.transports, key=lambda t: t.start_s):
            if tr.transporter in self.trips:
                self.trips[tr.transporter].trips.append(tr)
        self.taken_ids = set(station_ids) | {s.id for s in out.stations}

    def _free_units(self, failed: frozenset[str]) -> dict[str, _Free]:
        """Each usable unit's last place and time in the plan (its case cell when unused)."""
        last: dict[str, tuple[float, Cell]] = {}
        for s in self.out.stations:
            for unit_id in s.equipment:
                if unit_id not in last or s.dissolve_s > last[unit_id][0]:
                    last[unit_id] = (s.dissolve_s, as_cell(s.cell))
        for m in self.out.equipment_moves:
            if m.equipment in last and m.end_s > last[m.equipment][0]:
                last[m.equipment] = (m.end_s, as_cell(m.to_cell))  # an abandoned formation
        free = {}
        for u in self.problem.units:
            if u.id not in failed:
                at, cell = last.get(u.id, (u.release_s, u.cell))
                free[u.id] = _Free(cell, max(at, u.release_s), u.speed_m_s)
        return free

    # ............................................................ one assembly
    def place_assembly(self, a: Assembly) -> None:
        where: Cell | None = None
        ready_s = max(a.release_s, self.t0)
        for op_id in a.topological_order():
            op = self.problem.operation_by_id[op_id]
            best = self._best_option(op, where, ready_s)
            if best is None:
                raise NoInsertion(f"{op.id} fits nowhere in the plan")
            station = self._commit(op, best, where)
            where, ready_s = as_cell(station.plan.cell), best.end_s

    def _best_option(self, op: Operation, where: Cell | None, ready_s: float) -> _Option | None:
        arrivals: dict[Cell, tuple[float, tuple[str, float, float] | None] | None] = {}

        def arrive(cell: Cell) -> tuple[float, tuple[str, float, float] | None] | None:
            if cell not in arrivals:
                arrivals[cell] = self._carried(where, cell, ready_s)
            return arrivals[cell]

        best: _Option | None = None
        for kind_id, p in op.options:
            for st in self.usable:
                if st.plan.station_type != kind_id:
                    continue
                option = self._in_gap(st, p, arrive)
                if option is not None and (best is None or option.end_s < best.end_s - EPS):
                    best = option
            kind = self.problem.kind_by_id[kind_id]
            origin = where or self.problem.resource_area
            for cell in self.problem.cells_by_nearness(origin)[:NEAREST_CELLS]:
                if best is not None and max(ready_s, self.t0 + kind.setup_s) + p >= best.end_s:
                    continue  # a new station cannot end sooner than that
                option = self._new_station(kind, cell, p, arrive)
                if option is not None and (best is None or option.end_s < best.end_s - EPS):
                    best = option
        return best

    def _carried(
        self, where: Cell | None, to: Cell, ready_s: float
    ) -> tuple[float, tuple[str, float, float] | None] | None:
        """When the sub-assembly can be at `to` (and the trip that brings it)."""
        if where is None or where == to:
            return ready_s, None
        best: tuple[float, tuple[str, float, float]] | None = None
        for tid, tr in self.trips.items():
            trip = self._trip_gap(tr, where, to, ready_s)
            if trip is not None and (best is None or trip[1] < best[0] - EPS):
                best = (trip[1], (tid, trip[0], trip[1]))
        return best

    def _trip_gap(self, tr: _Trips, a: Cell, b: Cell, after_s: float) -> tuple[float, float] | None:
        """The earliest a -> b trip of `tr` after `after_s` between two of its trips."""
        travel = self.problem.travel_s
        cell, free_s = tr.home, tr.release_s
        for nxt in [*tr.trips, None]:
            start = max(after_s, free_s + travel(cell, a, tr.speed_m_s))
            end = start + travel(a, b, tr.speed_m_s)
            if nxt is None:
                return start, end
            if end + travel(b, as_cell(nxt.from_cell), tr.speed_m_s) <= nxt.start_s + EPS:
                return start, end
            cell, free_s = as_cell(nxt.to_cell), max(free_s, nxt.end_s)
        return None

    def _in_gap(self, st: _Station, p: float, arrive: _Arrival) -> _Option | None:
        got = arrive(as_cell(st.plan.cell))
        if got is None:
            return None
        at, trip = got
        lo = max(at, st.plan.ready_s, self.t0)
        hi = self._grows_until(st) if st.new else st.plan.dissolve_s
        start = _earliest_gap(st.busy, lo, p)
        if start + p > hi + EPS:
            return None
        return _Option(start + p, start, st, trip)

    def _grows_until(self, st: _Station) -> float:
        """How long a new station may stay: while all its units are still its own, until
        the next station on its cell."""
        if any(self.free[u].holder != st.plan.id for u in st.plan.equipment):
            return st.plan.dissolve_s
        return self._cell_free_until(st.plan.cell, st.first_arrival_s, st)

    def _cell_free_until(self, cell: Cell, from_s: float, own: _Station | None = None) -> float:
        """Until when `cell` is free from `from_s` on (-inf when a station holds it then)."""
        until = float("inf")
        for st in self.stations:
            if st is own or as_cell(st.plan.cell) != cell:
                continue
            if st.first_arrival_s <= from_s + EPS and st.plan.dissolve_s > from_s + EPS:
                return float("-inf")
            if st.first_arrival_s > from_s:
                until = min(until, st.first_arrival_s)
        return until

    def _new_station(
        self, kind: StationKind, cell: Cell, p: float, arrive: _Arrival
    ) -> _Option | None:
        got = arrive(cell)
        if got is None:
            return None
        at, trip = got
        chosen: list[tuple[str, float, float]] = []
        for etype, count in kind.needs:
            units = self.of_type.get(etype, [])
            if len(units) < count:
                return None
            ready = sorted((self._arrival(u, cell), u) for u in units)
            chosen += [(u, arr - self._trip_s(u, cell), arr) for arr, u in ready[:count]]
        setup_start = max((arr for _, _, arr in chosen), default=self.t0)
        first = min((arr for _, _, arr in chosen), default=setup_start)
        start = max(at, setup_start + kind.setup_s, self.t0)
        if start + p > self._cell_free_until(cell, first) + EPS:
            return None
        return _Option(start + p, start, None, trip, kind, cell, chosen)

    def _trip_s(self, unit: str, cell: Cell) -> float:
        f = self.free[unit]
        return self.problem.travel_s(f.cell, cell, f.speed_m_s)

    def _arrival(self, unit: str, cell: Cell) -> float:
        return max(self.free[unit].at_s, self.t0) + self._trip_s(unit, cell)

    # ............................................................ commit
    def _commit(self, op: Operation, o: _Option, where: Cell | None) -> _Station:
        st = o.station if o.station is not None else self._form(o)
        if o.end_s > st.plan.dissolve_s:  # a new station grows
            st.plan.dissolve_s = o.end_s
            for u in st.plan.equipment:
                self.free[u].at_s = o.end_s
        st.busy = sorted([*st.busy, (o.start_s, o.end_s)])
        planned = PlannedOperation(
            op.id, op.assembly, op.order, op.operation_type, st.plan.id, o.start_s, o.end_s
        )
        self.out.operations.append(planned)
        if o.trip is not None and where is not None:
            tid, start, end = o.trip
            tr = PlannedTransport(op.assembly, tid, where, st.plan.cell, start, end)
            self.out.transports.append(tr)
            trips = self.trips[tid].trips
            trips.append(tr)
            trips.sort(key=lambda t: t.start_s)
        return st

    def _form(self, o: _Option) -> _Station:
        assert o.kind is not None and o.cell is not None
        sid = self._new_id()
        setup_start = max((arr for _, _, arr in o.units), default=self.t0)
        plan = PlannedStation(sid, o.kind.id, o.cell, [u for u, _, _ in o.units], setup_start,
                              setup_start + o.kind.setup_s, o.end_s)  # fmt: skip
        for u, leave, arrive in o.units:
            f = self.free[u]
            self.out.equipment_moves.append(PlannedMove(u, sid, f.cell, o.cell, leave, arrive))
            self.free[u] = _Free(o.cell, o.end_s, f.speed_m_s, sid)
        first = min((arr for _, _, arr in o.units), default=setup_start)
        st = _Station(plan, [], first, new=True)
        self.out.stations.append(plan)
        self.stations.append(st)
        self.usable.append(st)
        return st

    def _new_id(self) -> str:
        n = 1
        while f"SH_{n}" in self.taken_ids:
            n += 1
        self.taken_ids.add(f"SH_{n}")
        return f"SH_{n}"


def _earliest_gap(busy: list[tuple[float, float]], lo: float, p: float) -> float:
    """The earliest start >= `lo` of `p` seconds between the `busy` intervals."""
    t = lo
    for s, e in busy:
        if t + p <= s + EPS:
            break
        t = max(t, e)
    return t
