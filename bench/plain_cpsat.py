"""A plain CP-SAT interval model of a case: the baseline `bench/planning_scale.py` sets the
planner beside.

The simplest honest formulation, built from the case's `PlanningProblem` alone (from
scratch, makespan), in 0.1 s ticks:

- **every operation forms a station of its own.** Per operation o and capable station
  type k (whose equipment exists) a literal x[o,k], exactly one per operation; the
  operation starts at S_o and ends at E_o = S_o + p[o,k] on the chosen type;
- **travel and setup are fixed allowances added to the durations**: for each equipment
  type e that k needs, an optional interval [S_o - setup_k - delta_e, E_o) on x[o,k]:
  its units travel (at most delta_e, the longest trip of a unit of e to a station cell,
  `Instance.unit_delta`), set up, and stay until the operation ends;
- **units**: per equipment type e a `Cumulative` of those intervals, demand the count k
  needs, capacity the units of e (a `NoOverlap` when e has one unit). Units of one type
  are interchangeable, so this is "no overlap per unit" without choosing the unit: an
  interval colouring (the planner's `realise`) names the units afterwards;
- **cells**: the station lifetimes [S_o - setup_k, E_o) fit the cells of the planner's
  cluster (`Instance.cluster`, the cells nearest the resource area): a `Cumulative` of
  capacity the cluster's size, left out when a type every station needs already allows
  no more stations at once (rt1: L, the cluster L + 2); the cells are coloured
  afterwards, nearest first;
- **assemblies**: the precedence DAG, `S_b >= E_a + tt`, and a `NoOverlap` of the
  intervals [S_o - tt, E_o) of each assembly, so any topological order may be taken and
  the sub-assembly's transport (at most tt, the longest trip between two cluster cells at
  the slowest transporter's speed) fits right before each operation;
- **transporters**: a `Cumulative` (capacity the transporters) of [S_o - tt - delta_T,
  S_o) for every operation (also each assembly's first, which needs no transport: a
  little conservative), delta_T the longest empty trip (`Instance.transporter_delta`);
- minimise the makespan; no hint, no restarts, no bounds: CP-SAT alone with the same
  time limit (model building included) and threads as the planner, its default
  parameters but one: no probing in presolve (`_solve` says why).

Tried and not taken: a compact form, one interval per operation and equipment type
with a variable demand (the units the chosen type needs), propagates no faster and found
its first plan later (h9 at 10 s: after 9.6 s against 5.3 s); a search strategy
(earliest start first) did not help either.

The model's makespan is an allowance model's: every trip is charged its longest length
and every operation its own station and setup. Its solution is still a valid plan: the
allowances make the planner's `realise` step (units and transporters by interval
colouring, exact trip times) succeed, so it is converted to our `Schedule` and checked
by `check_schedule` like the planner's; the realised makespan can only be shorter than
the model's (exact durations are at most the rounded-up ticks).

    .venv/bin/python bench/plain_cpsat.py CASE_DIR --time-limit 60 --threads 2 -o OUT.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from ortools.sat.python import cp_model

from lmas_kg.knowledge.case import Case, Cell, read_json_files
from lmas_kg.planning.cp_solve import CpRun
from lmas_kg.planning.instance import Instance, Solution, Station
from lmas_kg.planning.problem import PlanningProblem, seconds
from lmas_kg.planning.progress import ProgressTracker
from lmas_kg.planning.realise import Unrealisable, realise
from lmas_kg.planning.schedule import Schedule

SOLVER = "plain-cpsat"


class PlainModel:
    """The CP-SAT model of the module docstring over an `Instance` (from scratch only)."""

    def __init__(self, inst: Instance) -> None:
        prob = inst.problem
        if not prob.state.is_empty:
            raise ValueError("the plain model plans from scratch only")
        self.inst = inst
        self.m = cp_model.CpModel()
        cl = inst.cluster
        far = max((prob.cells_apart(a, b) for a in cl for b in cl), default=0)
        self.tt = inst.transport_ticks[min(far, len(inst.transport_ticks) - 1)]
        self.horizon = self._horizon()
        self.start: dict[str, cp_model.IntVar] = {}
        self.end: dict[str, cp_model.IntVar] = {}
        self.choice: dict[str, dict[str, cp_model.IntVar]] = {}
        self.duration: dict[str, cp_model.IntVar] = {}
        self._add_operations()
        self._add_equipment_and_cells()
        self._add_assemblies()
        self._add_transporters()
        self.makespan = self.m.new_int_var(0, self.horizon, "makespan")
        self.m.add_max_equality(self.makespan, list(self.end.values()))
        self.m.minimize(self.makespan)

    def _horizon(self) -> int:
        """A serial plan, one station after the other, always fits."""
        inst = self.inst
        kinds = inst.problem.kind_by_id
        delta = max(inst.unit_delta.values(), default=0)
        per_op = [
            max(p + inst.setup[k] for k, p in inst.p[o.id].items()) for o in inst.problem.operations
        ]
        serial = sum(per_op) + len(per_op) * (delta + self.tt + inst.transporter_delta)
        return int(
            max(inst.release.values(), default=0)
            + serial
            + max((inst.setup[k] for k in kinds), default=0)
        )

    def _add_operations(self) -> None:
        m, inst = self.m, self.inst
        for o in inst.problem.operations:
            s = m.new_int_var(inst.release[o.id], self.horizon, f"S[{o.id}]")
            e = m.new_int_var(0, self.horizon, f"E[{o.id}]")
            x = {k: m.new_bool_var(f"x[{o.id},{k}]") for k in inst.p[o.id]}
            m.add_exactly_one(x.values())
            d = m.new_int_var(0, self.horizon, f"p[{o.id}]")
            m.add(d == sum(p * x[k] for k, p in inst.p[o.id].items()))
            m.add(e == s + d)
            self.duration[o.id] = d
            for k, lit in x.items():  # the units leave no earlier than time 0
                m.add(s >= inst.setup[k] + self._delta(k)).only_enforce_if(lit)
            self.start[o.id], self.end[o.id], self.choice[o.id] = s, e, x

    def _delta(self, kind: str) -> int:
        needs = self.inst.problem.kind_by_id[kind].needs
        return max((self.inst.unit_delta.get(e, 0) for e, _ in needs), default=0)

    def _add_equipment_and_cells(self) -> None:
        m, inst = self.m, self.inst
        by_type: dict[str, list[tuple[cp_model.IntervalVar, int]]] = {}
        for o in inst.problem.operations:
            s, x = self.start[o.id], self.choice[o.id]
            for k, p in inst.p[o.id].items():
                setup = inst.setup[k]
                shared: dict[int, cp_model.IntervalVar] = {}  # one per allowance
                for e, n in inst.problem.kind_by_id[k].needs:
                    d = inst.unit_delta.get(e, 0)
                    if d not in shared:
                        shared[d] = m.new_optional_fixed_size_interval_var(
                            s - setup - d, d + setup + p, x[k], f"u[{o.id},{k},{d}]"
                        )
                    by_type.setdefault(e, []).append((shared[d], n))
        for e, items in by_type.items():
            cap = inst.capacity.get(e, 0)
            if cap == 1 and all(n == 1 for _, n in items):
                m.add_no_overlap([iv for iv, _ in items])
            else:
                m.add_cumulative([iv for iv, _ in items], [n for _, n in items], cap)
        if not self._cells_implied():
            self._add_cells()

    def _cells_implied(self) -> bool:
        """Does a type every station needs already keep the stations alive at once within
        the cluster's cells (its units / its least need <= the cells)?"""
        inst = self.inst
        kinds = inst.problem.buildable_kinds
        common = set.intersection(*({e for e, _ in k.needs} for k in kinds)) if kinds else set()
        return any(
            inst.capacity.get(e, 0) // min(n for k in kinds for t, n in k.needs if t == e)
            <= len(inst.cluster)
            for e in common
        )

    def _add_cells(self) -> None:
        """The station lifetimes [S_o - setup, E_o) fit the cluster's cells."""
        m, inst = self.m, self.inst
        lifetimes = []
        for o in inst.problem.operations:
            s, x = self.start[o.id], self.choice[o.id]
            born = m.new_int_var(-self.horizon, self.horizon, f"born[{o.id}]")
            m.add(born == s - sum(inst.setup[k] * lit for k, lit in x.items()))
            life = m.new_int_var(0, 2 * self.horizon, f"life[{o.id}]")
            m.add(life == self.end[o.id] - born)
            lifetimes.append(m.new_interval_var(born, life, self.end[o.id], f"life[{o.id}]"))
        m.add_cumulative(lifetimes, [1] * len(lifetimes), len(inst.cluster))

    def _add_assemblies(self) -> None:
        m = self.m
        for a in self.inst.problem.assemblies:
            for x, y in a.precedence:
                m.add(self.start[y] >= self.end[x] + self.tt)
            m.add_no_overlap(
                [
                    m.new_interval_var(
                        self.start[o] - self.tt,
                        self.duration[o] + self.tt,
                        self.end[o],
                        f"asm[{o}]",
                    )
                    for o in a.operations
                ]
            )

    def _add_transporters(self) -> None:
        m, inst = self.m, self.inst
        n = len(inst.problem.transporters)
        size = self.tt + inst.transporter_delta
        if n == 0 or size == 0:
            return
        trips = [
            m.new_fixed_size_interval_var(self.start[o.id] - size, size, f"trip[{o.id}]")
            for o in inst.problem.operations
        ]
        m.add_cumulative(trips, [1] * len(trips), n)

    def solution(self, solver: cp_model.CpSolver) -> Solution:
        """The plan in ticks, one station per operation, cells coloured over the cluster."""
        inst, prob = self.inst, self.inst.problem
        chosen = {
            o.id: next(k for k, lit in self.choice[o.id].items() if solver.value(lit))
            for o in prob.operations
        }
        start = {o: int(solver.value(v)) for o, v in self.start.items()}
        order = sorted(
            prob.operations, key=lambda o: (start[o.id] - inst.setup[chosen[o.id]], o.id)
        )
        free_at: dict[Cell, int] = dict.fromkeys(inst.cluster, 0)
        stations: list[Station] = []
        op_station: dict[str, int] = {}
        for o in order:
            k = chosen[o.id]
            setup_tick = start[o.id] - inst.setup[k]
            cell = next((c for c in inst.cluster if free_at[c] <= setup_tick), None)
            if cell is None:  # only a zero-length lifetime can miss the cells' cumulative
                raise Unrealisable(f"no free cluster cell for {o.id} at tick {setup_tick}")
            dissolve = start[o.id] + inst.p[o.id][k]
            free_at[cell] = dissolve
            op_station[o.id] = len(stations)
            stations.append(Station(k, cell, setup_tick, dissolve))
        sequence = {
            a.id: sorted(a.operations, key=lambda o: (start[o], o)) for a in prob.assemblies
        }
        sol = Solution(
            stations=stations,
            op_station=op_station,
            op_start=start,
            sequence=sequence,
            transport_start={o: s - self.tt for o, s in start.items()},
        )
        sol.finish(inst)
        return sol


def solve_plain(case: Case, time_limit_s: float, threads: int) -> tuple[Schedule, dict[str, Any]]:
    """Build and solve the plain model within `time_limit_s` (building included); the
    realised schedule (status `timeout` without one) and the run's figures."""
    tracker = ProgressTracker()
    problem = PlanningProblem.from_case(case, objective="makespan")
    inst = Instance.build(problem)
    model = PlainModel(inst)
    build_s = tracker.elapsed()
    run = _solve(model.m, max(0.1, time_limit_s - build_s), threads, tracker)
    figures: dict[str, Any] = {
        "build_s": round(build_s, 3),
        "cp_status": run.status,
        "first_solution_s": _r(tracker.first_solution_s),
        "best_solution_s": _r(tracker.best_solution_s),
        "model_makespan_s": None,
        "model_bound_s": None,
        "transport_allowance_s": seconds(model.tt),
        "unit_allowances_s": {e: seconds(d) for e, d in sorted(inst.unit_delta.items())},
        "variables": len(model.m.proto.variables),
        "constraints": len(model.m.proto.constraints),
    }
    empty = Schedule(
        case=case.name, status="timeout", makespan_s=None, lower_bound_s=None, gap=None,
        solve_time_s=round(tracker.elapsed(), 3), solver={"name": SOLVER},
    )  # fmt: skip
    if not run.has_solution:
        return empty, figures
    figures["model_makespan_s"] = seconds(int(run.solver.objective_value))
    figures["model_bound_s"] = seconds(int(run.solver.best_objective_bound))
    try:
        schedule = realise(inst, model.solution(run.solver)).schedule
    except Unrealisable as exc:  # would be a bug in the allowances above
        figures["unrealisable"] = str(exc)
        return empty, figures
    schedule.solve_time_s = round(tracker.elapsed(), 3)
    schedule.solver = {"name": SOLVER}
    schedule.extra = {"plain": figures}
    return schedule, figures


class _Progress(cp_model.CpSolverSolutionCallback):
    def __init__(self, tracker: ProgressTracker) -> None:
        super().__init__()
        self.tracker = tracker

    def on_solution_callback(self) -> None:
        self.tracker.solution(seconds(int(self.objective_value)))


def _solve(
    model: cp_model.CpModel, time_limit_s: float, threads: int, tracker: ProgressTracker
) -> CpRun:
    """CP-SAT's defaults but one: no probing in presolve (on h9 alone it took 11 s of
    presolve and the search found nothing within 15 s; without it a plan came in 5 s)."""
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = time_limit_s
    solver.parameters.num_workers = threads
    solver.parameters.random_seed = 0
    solver.parameters.cp_model_probing_level = 0
    t0 = time.monotonic()
    status = solver.solve(model, _Progress(tracker))
    return CpRun(solver, solver.status_name(status), time.monotonic() - t0)


def _r(x: float | None) -> float | None:
    return None if x is None else round(x, 3)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case_dir", type=Path)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("-o", "--output", type=Path, required=True)
    args = ap.parse_args(argv)
    case = Case.from_json_files(read_json_files(args.case_dir), name=args.case_dir.name)
    schedule, figures = solve_plain(case, args.time_limit, args.threads)
    schedule.extra = {"plain": figures}
    schedule.write(args.output)
    print(json.dumps({"status": schedule.status, "makespan_s": schedule.makespan_s} | figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
