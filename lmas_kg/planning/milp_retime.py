"""The exact MILP's decisions re-timed to their earliest times.

From the MILP's solution only the decisions are kept (assignment, cells, units, and the
orders of stations, operations and transports); every time is then the earliest those
decisions allow, found by a fixpoint, so the schedule passes `check_schedule` whatever
the solver's tolerances were.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import highspy

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.problem import PlanningProblem, StationKind
from lmas_kg.planning.schedule import (
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)


def _rounded(x: float) -> float:
    """A time as the schedule writes it."""
    return round(x, 6)


def solver_info() -> dict[str, str]:
    """The `solver` field of the MILP's schedules."""
    v = (highspy.HIGHS_VERSION_MAJOR, highspy.HIGHS_VERSION_MINOR, highspy.HIGHS_VERSION_PATCH)
    return {"name": "highs", "version": ".".join(map(str, v)), "engine": "milp"}


@dataclass
class MilpDecisions:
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
        proc: dict[str, float] = {}
        for o, s in self.on.items():
            time_s = p.operation_by_id[o].time_on(self.slot_kind[s].id)
            assert time_s is not None, f"{o} is on a station type that cannot do it"
            proc[o] = time_s
        unit_by_id = p.unit_by_id
        # sequences
        unit_seq: dict[str, list[str]] = {}
        for s in by_hint:
            for u_id in self.units[s]:
                unit_seq.setdefault(u_id, []).append(s)
        cell_seq: dict[Cell, list[str]] = {}
        for s in by_hint:
            cell_seq.setdefault(self.cell[s], []).append(s)
        station_ops: dict[str, list[str]] = {s: [] for s in stations}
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
            return ts[leg] + p.travel_s(self.cell[self.on[a]], self.cell[self.on[b]], t.speed_m_s)

        for _ in range(10 * (len(stations) + len(st) + len(legs)) + 10):
            changed = False
            for s in by_hint:
                new = 0.0
                for u_id in self.units[s]:
                    u = unit_by_id[u_id]
                    seq = unit_seq[u_id]
                    i = seq.index(s)
                    if i == 0:
                        new = max(new, u.release_s + p.travel_s(u.cell, self.cell[s], u.speed_m_s))
                    else:
                        prev = seq[i - 1]
                        trip = p.travel_s(self.cell[prev], self.cell[s], u.speed_m_s)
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
            for t_id, trips in t_seq.items():
                t = unit_by_id[t_id]
                place, free = t.cell, t.release_s
                for leg in trips:
                    pick = self.cell[self.on[leg[0]]]
                    new = max(end(leg[0]), free + p.travel_s(place, pick, t.speed_m_s))
                    if new > ts[leg] + 1e-9:
                        ts[leg], changed = new, True
                    place, free = self.cell[self.on[leg[1]]], te(leg)
            if not changed:
                break
        else:
            raise RuntimeError("the MILP's orders are cyclic; cannot re-time the solution")
        return self._schedule(names, ss, st, ts, carrier, unit_seq, station_ops, proc, legs)

    def _schedule(
        self,
        names: dict[str, str],
        ss: dict[str, float],
        st: dict[str, float],
        ts: dict[tuple[str, str], float],
        carrier: dict[tuple[str, str], str],
        unit_seq: dict[str, list[str]],
        station_ops: dict[str, list[str]],
        proc: dict[str, float],
        legs: list[tuple[str, str]],
    ) -> Schedule:
        """The schedule of the re-timed decisions (times rounded to 1e-6 s)."""
        p = self.problem
        ops = p.operation_by_id
        stations, moves = [], []
        for s, name in sorted(names.items(), key=lambda x: x[1]):
            kind = self.slot_kind[s]
            ready = ss[s] + kind.setup_s
            last = max([ready, *(st[o] + proc[o] for o in station_ops[s])])
            stations.append(
                PlannedStation(name, kind.id, self.cell[s], list(self.units[s]), _rounded(ss[s]),
                               _rounded(ready), _rounded(last))
            )  # fmt: skip
        for u_id, seq in unit_seq.items():
            u = p.unit_by_id[u_id]
            place = u.cell
            for s in seq:
                trip = p.travel_s(place, self.cell[s], u.speed_m_s)
                leave, arrive = _rounded(ss[s] - trip), _rounded(ss[s])
                moves.append(PlannedMove(u_id, names[s], place, self.cell[s], leave, arrive))
                place = self.cell[s]
        operations = [
            PlannedOperation(o, ops[o].assembly, ops[o].order, ops[o].operation_type,
                             names[self.on[o]], _rounded(st[o]), _rounded(st[o] + proc[o]))
            for o in sorted(st, key=lambda o: (st[o], o))
        ]  # fmt: skip
        transports = []
        for leg in sorted(legs, key=lambda x: ts[x]):
            a, b = leg
            t = p.unit_by_id[carrier[leg]]
            fc, tc = self.cell[self.on[a]], self.cell[self.on[b]]
            transports.append(
                PlannedTransport(ops[a].assembly, t.id, fc, tc, _rounded(ts[leg]),
                                 _rounded(ts[leg] + p.travel_s(fc, tc, t.speed_m_s)))
            )  # fmt: skip
        makespan = max(o.end_s for o in operations)
        return Schedule(
            case=p.name, status="feasible", makespan_s=makespan, lower_bound_s=None, gap=None,
            solve_time_s=0.0, solver=solver_info(), stations=stations, operations=operations,
            transports=transports, equipment_moves=moves,
        )  # fmt: skip
