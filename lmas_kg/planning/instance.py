"""The planning problem in integer ticks, and the plans the engines exchange.

`Instance`: the problem in ticks (`problem.TICKS_PER_S`), the cluster of candidate cells
near the resource area, and the travel allowances (the longest trip a unit / an empty
transporter can need between two places the plan can use). `Solution`: a plan in ticks
(stations, operation assignment and starts, each assembly's order, transports);
`realise` turns it into a Schedule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.problem import PlanningProblem, ticks


@dataclass
class Instance:
    """The problem in integer ticks plus the geometry the engines share."""

    problem: PlanningProblem
    cluster: list[Cell]
    unit_delta: dict[str, int]  # equipment type -> allowance (ticks)
    transporter_delta: int
    transport_ticks: list[int]  # by Manhattan cell distance
    p: dict[str, dict[str, int]]  # op -> kind -> processing ticks
    release: dict[str, int]
    setup: dict[str, int]
    now: int
    capacity: dict[str, int]  # equipment type -> units available to new stations
    concurrency: int  # upper bound on stations alive at once

    @classmethod
    def build(cls, problem: PlanningProblem, cluster_extra: int = 2) -> Instance:
        kinds = problem.buildable_kinds
        cap = dict(problem.unit_count)
        conc = len(problem.allowed_cells)
        common = set.intersection(*[{e for e, _ in k.needs} for k in kinds]) if kinds else set()
        for e in common:
            need = min(n for k in kinds for ee, n in k.needs if ee == e)
            conc = min(conc, cap.get(e, 0) // max(need, 1))
        if not common:
            conc = min(conc, max(1, len(kinds)) * 2)
        conc = max(conc, 1)
        n_cells = min(len(problem.allowed_cells), conc + cluster_extra)
        cluster = problem.cells_by_nearness()[:n_cells]
        state = problem.state
        frozen_cells = [s.cell for s in state.stations.values()]
        # unit allowances: from any place a unit can be to any cluster cell
        unit_delta: dict[str, int] = {}
        speeds: dict[str, float] = {}
        sources: dict[str, set[Cell]] = {}
        for u in problem.units:
            speeds[u.equipment_type] = min(speeds.get(u.equipment_type, math.inf), u.speed_m_s)
            sources.setdefault(u.equipment_type, set()).add(u.cell)
        for e, v in speeds.items():
            src = set(cluster) | set(frozen_cells) | sources[e] | {problem.resource_area}
            unit_delta[e] = max(problem.travel_ticks(a, b, v) for a in src for b in cluster)
        places = set(cluster) | set(frozen_cells) | {t.cell for t in problem.transporters}
        if problem.transporters:
            vt = min(t.speed_m_s for t in problem.transporters)
            tdelta = max(problem.travel_ticks(a, b, vt) for a in places for b in places)
            dmax = problem.rows + problem.cols
            tt = [ticks(d * problem.cell_size_m / vt) for d in range(dmax + 1)]
        else:
            tdelta = 0
            tt = [0]
        p = {o.id: {k: ticks(t) for k, t in problem.options(o)} for o in problem.operations}
        return cls(
            problem=problem,
            cluster=cluster,
            unit_delta=unit_delta,
            transporter_delta=tdelta,
            transport_ticks=tt,
            p=p,
            release={o.id: ticks(o.release_s) for o in problem.operations},
            setup={k.id: ticks(k.setup_s) for k in problem.station_kinds},
            now=ticks(state.now_s),
            capacity=cap,
            concurrency=conc,
        )

    def tt(self, a: Cell | None, b: Cell) -> int:
        if a is None or a == b:
            return 0
        return self.transport_ticks[self.problem.cells_apart(a, b)]


@dataclass
class Station:
    """A station in a solution (ticks)."""

    kind: str
    cell: Cell
    setup: int
    dissolve: int
    frozen_id: str | None = None


@dataclass
class Solution:
    """A plan in ticks: what the engines exchange; `realise` turns it into a Schedule."""

    stations: list[Station]
    op_station: dict[str, int]
    op_start: dict[str, int]
    sequence: dict[str, list[str]]  # assembly -> its operations in execution order
    transport_start: dict[str, int]  # destination op -> transport start tick
    makespan: int = 0
    # set by the exact model: each unit's stations in order, each transport's transporter
    unit_seq: dict[str, list[int]] | None = None
    transporter_of: dict[str, str] | None = None

    def finish(self, inst: Instance) -> None:
        self.makespan = max(
            (self.op_start[o] + self.op_p(inst, o) for o in self.op_start), default=0
        )

    def op_p(self, inst: Instance, op: str) -> int:
        if op in inst.problem.frozen:
            f = inst.problem.frozen[op]
            return ticks(f.end_s) - ticks(f.start_s, up=False)
        return inst.p[op][self.stations[self.op_station[op]].kind]
