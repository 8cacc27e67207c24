"""The interval model: CP-SAT over operations on standing machines, for job-shop-like cases.

When every equipment type serves one station type only (the generator's `dedicated`
equipment: a classic or flexible job shop), a station never has to dissolve to free its
units for another type. A plan then loses nothing by forming every station it may ever
use at once, at the start, and keeping it: a *machine*. Station type k gets
`r_k = min over its needs (units of e // count)` machines (at most one per operation it
can do), each on a cell of its own, the nearest cells to the resource area first. What
is left is a (flexible) job shop, the shape CP-SAT's interval propagation is made for:

- per operation and machine that can do it an optional interval (its processing time on
  the machine's type), exactly one present, a `NoOverlap` per machine; a machine is ready
  when its farthest unit has arrived (from its start cell, after its release) and its
  setup is done (one setup per machine, not per operation);
- assemblies: the precedence DAG `S_b >= E_a + tt` and a `NoOverlap` of `[S_o - tt, E_o)`
  per assembly, so any topological order may be taken and its transport (at most `tt`,
  the longest trip between two machine cells at the slowest transporter's speed) fits
  right before each operation;
- transporters: a `Cumulative` (capacity: the transporters) of `[S_o - tt - delta_T, S_o)`,
  `delta_T` the longest empty trip (`Instance.transporter_delta`), so the colouring of
  `realise` always finds a free transporter;
- minimise the makespan, hinted with the incumbent (machines assigned to its stations of
  the same type by time).

The model's plan is a `Solution` (one station per machine used); `realise` gives it exact
times (docs/planning.md, "The interval model"). `fits` says when the model applies.
"""

from __future__ import annotations

from dataclasses import dataclass

from ortools.sat.python import cp_model

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.cp_solve import run_cp_sat
from lmas_kg.planning.instance import Instance, Solution, Station
from lmas_kg.planning.problem import PlanningProblem, ticks
from lmas_kg.planning.progress import ProgressTracker

MAX_PAIRS = 20_000  # operation-machine pairs above which the model is not built


@dataclass(frozen=True)
class Machine:
    """A station formed at the start and kept: its type, cell and setup start (ticks)."""

    kind: str
    cell: Cell
    setup: int


def machines_per_kind(problem: PlanningProblem) -> dict[str, int] | None:
    """`r_k` for every station type some operation can use, or None when an equipment
    type is needed by two of them (the units would have to move between types)."""
    used = {k for o in problem.operations for k, _ in problem.options(o)}
    kinds = [problem.kind_by_id[k] for k in sorted(used)]
    owner: dict[str, str] = {}
    for k in kinds:
        for e, _ in k.needs:
            if owner.setdefault(e, k.id) != k.id:
                return None
    count = problem.unit_count
    doable = {
        k: sum(1 for o in problem.operations if problem.kind_by_id[k].can_do(o.operation_type))
        for k in used
    }
    return {
        k.id: min([doable[k.id], *(count.get(e, 0) // max(n, 1) for e, n in k.needs)])
        for k in kinds
    }


def fits(problem: PlanningProblem) -> bool:
    """Does the interval model apply: planning from scratch for the makespan, every
    equipment type serving one station type, a cell for every machine, transporters for
    the sub-assemblies, and a model of at most `MAX_PAIRS` operation-machine pairs?"""
    if not problem.state.is_empty or not problem.minimises_makespan:
        return False
    if not problem.transporters or not problem.operations:
        return False
    r = machines_per_kind(problem)
    if r is None or sum(r.values()) > len(problem.allowed_cells):
        return False
    pairs = sum(r[k] for o in problem.operations for k, _ in problem.options(o))
    return 0 < pairs <= MAX_PAIRS and all(problem.options(o) for o in problem.operations)


class IntervalModel:
    """The CP-SAT model of the module docstring over an `Instance` (`fits` must hold)."""

    def __init__(self, inst: Instance, horizon: int) -> None:
        self.inst = inst
        self.horizon = horizon
        self.m = cp_model.CpModel()
        self.machines = self._machines()
        self.tt = self._inbound()
        self.start: dict[str, cp_model.IntVar] = {}
        self.end: dict[str, cp_model.IntVar] = {}
        self.duration: dict[str, cp_model.IntVar | int] = {}
        self.on: dict[str, dict[int, cp_model.IntVar]] = {}  # op -> machine -> literal
        self._add_operations()
        self._add_assemblies()
        self._add_transporters()
        self.makespan = self.m.new_int_var(0, horizon, "makespan")
        self.m.add_max_equality(self.makespan, list(self.end.values()))
        self.m.minimize(self.makespan)

    def _machines(self) -> list[Machine]:
        """The machines, each on its own cell (nearest the resource area first), set up
        as soon as its farthest unit can be there."""
        prob = self.inst.problem
        r = machines_per_kind(prob)
        assert r is not None, "the interval model needs dedicated equipment (fits)"
        cells = prob.cells_by_nearness()
        out: list[Machine] = []
        for k in sorted(r):
            for _ in range(r[k]):
                cell = cells[len(out)]
                arrive = max(
                    (
                        ticks(u.release_s) + prob.travel_ticks(u.cell, cell, u.speed_m_s)
                        for e, _ in prob.kind_by_id[k].needs
                        for u in prob.units_of_type(e)
                    ),
                    default=0,
                )
                out.append(Machine(k, cell, max(self.inst.now, arrive)))
        return out

    def _inbound(self) -> dict[str, int]:
        """Per operation the longest transport that can bring its sub-assembly: from any
        machine of an operation that may directly precede it to any machine of its own
        (0 for an assembly's operation that is always first)."""
        inst = self.inst
        cells: dict[str, set[Cell]] = {}
        for o in inst.problem.operations:
            cells[o.id] = {mc.cell for mc in self.machines if mc.kind in inst.p[o.id]}
        out: dict[str, int] = {}
        for a in inst.problem.assemblies:
            for y in a.operations:
                out[y] = max(
                    (
                        inst.tt(cx, cy)
                        for x in a.operations
                        if a.may_follow_directly(x, y)
                        for cx in cells[x]
                        for cy in cells[y]
                    ),
                    default=0,
                )
        return out

    def ready(self, i: int) -> int:
        mc = self.machines[i]
        return mc.setup + self.inst.setup[mc.kind]

    def _add_operations(self) -> None:
        m, inst = self.m, self.inst
        by_machine: dict[int, list[cp_model.IntervalVar]] = {}
        machines_of: dict[str, list[int]] = {}
        for i, mc in enumerate(self.machines):
            machines_of.setdefault(mc.kind, []).append(i)
        for o in inst.problem.operations:
            pairs = [(i, p) for k, p in inst.p[o.id].items() for i in machines_of.get(k, [])]
            lo = max(inst.release[o.id], min(self.ready(i) for i, _ in pairs))
            s = m.new_int_var(lo, self.horizon, f"S[{o.id}]")
            lits = {i: m.new_bool_var(f"on[{o.id},{i}]") for i, _ in pairs}
            m.add_exactly_one(lits.values())
            for i, p in pairs:
                by_machine.setdefault(i, []).append(
                    m.new_optional_fixed_size_interval_var(s, p, lits[i], f"op[{o.id},{i}]")
                )
                if self.ready(i) > lo:
                    m.add(s >= self.ready(i)).only_enforce_if(lits[i])
            durations = sorted({p for _, p in pairs})
            d: cp_model.IntVar | int = durations[0]
            if len(durations) > 1:  # an interval's size must be a variable, not a sum
                d = m.new_int_var(durations[0], durations[-1], f"p[{o.id}]")
                m.add(d == sum(p * lits[i] for i, p in pairs))
            e = m.new_int_var(0, self.horizon, f"E[{o.id}]")
            m.add(e == s + d)
            self.start[o.id], self.end[o.id], self.duration[o.id] = s, e, d
            self.on[o.id] = lits
        for ivs in by_machine.values():
            if len(ivs) > 1:
                m.add_no_overlap(ivs)

    def _add_assemblies(self) -> None:
        m, tt = self.m, self.tt
        for a in self.inst.problem.assemblies:
            for x, y in a.precedence:
                m.add(self.start[y] >= self.end[x] + tt[y])
            if len(a.operations) < 2:
                continue
            m.add_no_overlap(
                [
                    m.new_interval_var(
                        self.start[o] - tt[o], self.duration[o] + tt[o], self.end[o], f"asm[{o}]"
                    )
                    for o in a.operations
                ]
            )

    def _add_transporters(self) -> None:
        inst = self.inst
        sizes = {o: t + inst.transporter_delta for o, t in self.tt.items() if t > 0}
        trips = [
            self.m.new_fixed_size_interval_var(self.start[o] - n, n, f"trip[{o}]")
            for o, n in sizes.items()
        ]
        if trips:
            self.m.add_cumulative(trips, [1] * len(trips), len(inst.problem.transporters))

    def add_hint(self, sol: Solution) -> None:
        """Hint the starts, machines and makespan of `sol`: its stations of a type onto
        that type's machines in order of setup, each on the machine free the longest."""
        machine_of = self._machines_for(sol)
        for o, lits in self.on.items():
            mine = machine_of.get(sol.op_station[o])
            for i, lit in lits.items():
                self.m.add_hint(lit, 1 if i == mine else 0)
            self.m.add_hint(self.start[o], sol.op_start[o])
        self.m.add_hint(self.makespan, sol.makespan)

    def _machines_for(self, sol: Solution) -> dict[int, int]:
        free: dict[int, int] = {}
        out: dict[int, int] = {}
        for j in sorted(range(len(sol.stations)), key=lambda j: sol.stations[j].setup):
            st = sol.stations[j]
            mine = [i for i, mc in enumerate(self.machines) if mc.kind == st.kind]
            if not mine:
                continue
            i = min(mine, key=lambda i: (free.get(i, -1), i))
            out[j], free[i] = i, st.dissolve
        return out

    def extract(self, solver: cp_model.CpSolver) -> Solution:
        """The plan in ticks: one station per machine with work, kept to its last end."""
        inst = self.inst
        start = {o: int(solver.value(v)) for o, v in self.start.items()}
        chosen = {
            o: next(i for i, lit in lits.items() if solver.value(lit))
            for o, lits in self.on.items()
        }
        index: dict[int, int] = {}
        for i in sorted(set(chosen.values())):
            index[i] = len(index)
        ends: dict[int, int] = {}
        for o, i in chosen.items():
            ends[i] = max(ends.get(i, 0), int(solver.value(self.end[o])))
        stations = [
            Station(self.machines[i].kind, self.machines[i].cell, self.machines[i].setup, ends[i])
            for i in index
        ]
        sol = Solution(
            stations=stations,
            op_station={o: index[i] for o, i in chosen.items()},
            op_start=start,
            sequence={
                a.id: sorted(a.operations, key=lambda o: (start[o], o))
                for a in inst.problem.assemblies
            },
            transport_start={o: s - self.tt[o] for o, s in start.items()},
        )
        sol.finish(inst)
        return sol


def solve_interval(
    inst: Instance,
    hint: Solution,
    time_limit_s: float,
    threads: int,
    tracker: ProgressTracker | None = None,
    *,
    seed: int = 0,
    stall_s: float | None = None,
) -> tuple[Solution | None, str]:
    """The interval model hinted with `hint` (its horizon twice the hint's makespan: the
    hint's own plan may not fit the model's allowances); its plan (None without one) and
    CP-SAT's status."""
    model = IntervalModel(inst, horizon=2 * hint.makespan + max(inst.release.values(), default=0))
    model.add_hint(hint)
    run = run_cp_sat(model.m, time_limit_s, threads, tracker, seed=seed, stall_s=stall_s)
    if not run.has_solution:
        return None, run.status
    return model.extract(run.solver), run.status
