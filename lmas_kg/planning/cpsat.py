"""The search: from a planning problem to the best plan found in the time limit.

The pipeline of `search` (docs/planning.md, "The search"), all in integer ticks
(`problem.TICKS_PER_S`):
1. `instance.Instance`: the problem in ticks, the cluster of candidate cells, the allowances;
2. `greedy.greedy`: the first plan (well under a second), then `greedy.grasp` restarts;
3. `slot_model.PlanningModel`: CP-SAT over a pool of optional station slots, hinted with
   the best restart (small cases: the exact model, which can prove the optimum);
4. `realise.realise`: concrete units and transporters, moves and transports;
5. `tighten`: with the unit sequences fixed, the allowances replaced by exact travel.
`lns` (experimental, off) re-solves neighbourhoods of the slot model instead of step 3.
"""

from __future__ import annotations

import itertools
import math
import random
import time
from dataclasses import dataclass, field

from ortools.sat.python import cp_model

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.greedy import best_greedy, grasp, greedy
from lmas_kg.planning.instance import Instance, Solution
from lmas_kg.planning.problem import PlanningProblem, seconds, ticks
from lmas_kg.planning.progress import ProgressTracker
from lmas_kg.planning.realise import Realised, realise, realise_fixed
from lmas_kg.planning.schedule import Schedule
from lmas_kg.planning.slot_model import (
    PlanningModel,
    Slot,
    candidate_kinds,
    exact_in_ticks,
    exact_slot_pool,
    map_hint,
    slot_pool,
)

STALL_SHARE = 0.12  # the CP phase stops after this share of the limit without progress
CANDIDATES = 3  # station types per operation in the CP model of flexible cases...
CANDIDATES_ABOVE = 8.0  # ...when operations have more options than this on average
EXACT_MAX_OPS = 10  # the exact model (all cells, explicit routing) up to this size...
EXACT_MAX_SLOTS = 32  # ...and this many slots (one per operation and capable type)
LNS_PARAMS = {"cp_model_probing_level": 0, "symmetry_level": 0}


@dataclass
class SearchResult:
    solution: Solution | None
    schedule: Schedule | None
    bound_ticks: int
    status: str  # optimal | feasible | timeout | infeasible
    first_solution_s: float | None
    best_solution_s: float | None
    log: list[str] = field(default_factory=list)


def search(
    problem: PlanningProblem,
    *,
    time_limit_s: float,
    threads: int = 2,
    tracker: ProgressTracker | None = None,
    seed: int = 0,
    log: bool = False,
    tighten_share: float = 0.35,
    grasp_share: float = 0.25,
    mode: str = "mono",
    after_first=None,
    candidates: int | None = None,
) -> SearchResult:
    """Greedy (first plan), randomised greedy restarts, CP-SAT over the slot pool (LNS or
    monolithic), exact-travel tightening of the best plan."""
    tracker = tracker or ProgressTracker()
    t0 = time.monotonic()
    notes: list[str] = []
    inst = Instance.build(problem)
    tracker.set_phase("greedy")
    hint = greedy(inst)
    if hint is None:
        hint = best_greedy(inst, seed=seed, budget_s=min(2.0, 0.04 * time_limit_s + 0.2))
    if hint is None:
        return SearchResult(None, None, 0, "infeasible", None, None, ["greedy found no plan"])
    real0 = realise(inst, hint)
    best, best_sched = hint, real0.schedule
    tracker.solution(best_sched.makespan_s, "greedy")
    notes.append(f"greedy makespan {best_sched.makespan_s:.1f} s")
    if after_first is not None:
        after_first()  # e.g. the lower bounds, once a first schedule is in hand
    if is_small(problem):
        return exact_search(
            inst, hint, real0, t0 + time_limit_s, threads, tracker, seed, notes, log=log
        )
    # randomised restarts of both list schedulers (allowance: the CP hint; exact: plans)
    tracker.set_phase("restarts")
    rng = random.Random(seed)
    # at least a tenth of the time even when the bounds took a while
    grasp_end = min(
        t0 + 0.5 * time_limit_s,
        max(t0 + time_limit_s * grasp_share, time.monotonic() + 0.1 * time_limit_s),
    )
    hint, pool, runs = grasp(inst, hint, rng, grasp_end, tracker)
    for sol in pool:
        sched = realise(inst, sol).schedule
        if sched.makespan_s < best_sched.makespan_s - 1e-9:
            best, best_sched = sol, sched
    notes.append(f"restarts: {runs} runs, best {best_sched.makespan_s:.1f} s")
    open_ops = problem.open_operations
    avg_options = sum(len(inst.p[o.id]) for o in open_ops) / max(1, len(open_ops))
    if candidates is None:
        candidates = CANDIDATES if avg_options > CANDIDATES_ABOVE else 0
    kinds_for = candidate_kinds(inst, hint, candidates) if candidates else None
    if kinds_for is not None:
        notes.append(f"candidate station types per operation: best {candidates}")
    slots = slot_pool(inst, hint, kinds_for=kinds_for)
    mapping = map_hint(inst, slots, hint)
    model = PlanningModel(inst, slots, horizon=hint.makespan, kinds_for=kinds_for)
    tracker.set_phase("search")
    deadline = t0 + time_limit_s * (1.0 - tighten_share)
    optimal = False
    if mode == "lns" and mapping is not None:
        sol, stats = lns(model, hint, mapping, deadline, threads, tracker, seed)
        notes.append(f"lns: {stats}")
    else:
        if mapping is not None:
            model.add_hint(hint, mapping)
        res = model.solve(
            deadline - time.monotonic(),
            threads,
            tracker,
            log=log,
            seed=seed,
            stall_s=max(4.0, STALL_SHARE * time_limit_s),
        )
        notes.append(f"cp-sat {res.status} in {res.wall_s:.1f} s, {len(slots)} slots")
        sol = res.solution
        optimal = res.status == "OPTIMAL"
        if not optimal and time.monotonic() < deadline - 0.5:
            # the CP search stalled: spend the rest of its share on more restarts
            _, more, runs2 = grasp(inst, hint, rng, deadline, tracker)
            ex = [_better(inst, _at(pool, 1), _at(more, 1))]
            pool = [_better(inst, pool[0], more[0]), *[x for x in ex if x is not None]]
            notes.append(f"cp-sat stalled; {runs2} more restarts")
            for cand in pool:
                sched = realise(inst, cand).schedule
                if sched.makespan_s < best_sched.makespan_s - 1e-9:
                    best, best_sched = cand, sched
    if sol is not None:
        r = realise(inst, sol)
        if r.schedule.makespan_s <= best_sched.makespan_s + 1e-9:
            best, best_sched = sol, r.schedule
    # exact travel: fix unit sequences and cells, re-optimise timing and assignment, for
    # the CP plan (the most slack in its allowances) and the best exact-greedy plan
    tracker.set_phase("exact-travel")
    todo = [sol if sol is not None else hint] + [x for x in pool[1:] if x is not None]
    for n, cand in enumerate(todo):
        remaining = time_limit_s - (time.monotonic() - t0)
        share = remaining * (0.6 if n == 0 and len(todo) > 1 else 1.0)
        if share < 0.3:
            break
        better = tighten(inst, cand, share, threads, tracker, seed)
        if better is not None:
            sol2, sched2 = better
            if sched2.makespan_s < best_sched.makespan_s - 1e-9:
                notes.append(
                    f"exact travel: {best_sched.makespan_s:.1f} -> {sched2.makespan_s:.1f} s"
                )
                best, best_sched = sol2, sched2
    tracker.solution(best_sched.makespan_s)
    return SearchResult(
        best,
        best_sched,
        0,
        "feasible",
        tracker.first_solution_s,
        tracker.best_solution_s,
        notes + ([] if not optimal else ["restricted model solved to optimality"]),
    )


def _at(xs: list, i: int):
    return xs[i] if i < len(xs) else None


def _better(inst: Instance, a: Solution | None, b: Solution | None) -> Solution | None:
    if a is None or b is None:
        return a or b
    return a if a.makespan <= b.makespan else b


def is_small(problem: PlanningProblem) -> bool:
    """Small enough for the exact model: few operations, planned from scratch."""
    st = problem.state
    slots = sum(len(problem.options(o)) for o in problem.open_operations)
    return (
        0 < len(problem.open_operations) <= EXACT_MAX_OPS
        and slots <= EXACT_MAX_SLOTS
        and not st.operations
        and not st.stations
        and bool(problem.allowed_cells)
    )


def exact_search(
    inst: Instance,
    hint: Solution,
    real0: Realised,
    deadline: float,
    threads: int,
    tracker: ProgressTracker,
    seed: int,
    notes: list[str],
    log: bool = False,
) -> SearchResult:
    """Small problems: the exact model (every allowed cell, one slot per operation a type
    can do, explicit unit and transporter routing), warm-started from the greedy."""
    best, best_sched = hint, real0.schedule
    slots = exact_slot_pool(inst)
    mapping = map_hint(inst, slots, best)
    model = PlanningModel(inst, slots, horizon=best.makespan, exact=True)
    if mapping is not None:
        model.add_hint(best, mapping, real0.unit_sequences, real0.transporter_of)
    tracker.set_phase("exact")
    res = model.solve(max(0.2, deadline - time.monotonic()), threads, tracker, log=log, seed=seed)
    notes.append(f"exact model {res.status} in {res.wall_s:.1f} s, {len(slots)} slots")
    if res.solution is not None:
        sched = realise(inst, res.solution).schedule
        if sched.makespan_s <= best_sched.makespan_s + 1e-9:
            best, best_sched = res.solution, sched
    bound = 0
    if exact_in_ticks(inst):
        if res.status == "OPTIMAL":
            bound = ticks(best_sched.makespan_s, up=False)
        elif res.status == "FEASIBLE":
            bound = res.bound
        if bound:
            notes.append(f"exact model bound {seconds(bound):.1f} s")
    return SearchResult(
        best,
        best_sched,
        bound,
        "feasible",
        tracker.first_solution_s,
        tracker.best_solution_s,
        notes,
    )


def lns(
    model: PlanningModel,
    hint: Solution,
    mapping: dict[int, int],
    deadline: float,
    threads: int,
    tracker: ProgressTracker | None,
    seed: int = 0,
) -> tuple[Solution | None, str]:
    """Large-neighbourhood search over the full model.

    Each step fixes the station (slot) choice of every operation outside a neighbourhood
    (a time window, one or two assemblies, or the operations of a few stations), keeps all
    times free, and lets CP-SAT re-optimise from a complete hint; improvements are kept
    and the neighbourhood size adapts to how quickly the steps close.
    """
    inst, prob = model.inst, model.inst.problem
    rng = random.Random(seed)
    # step 0: complete the greedy hint by fixing every assignment to it
    fixed_all = {
        k: (1 if mapping[hint.op_station[k[0]]] == k[1] else 0)
        for k in model.assign
        if k[0] not in prob.frozen
    }
    values, sol, status = _lns_step(model, None, fixed_all, {}, 3.0, threads, hint, mapping)
    step_limit = 1.5
    if values is None:
        return None, "hint completion failed"
    cur_obj = sol.makespan
    if tracker is not None:
        tracker.solution(seconds(cur_obj))
    open_ops = [o.id for o in prob.open_operations]
    size = max(4, min(len(open_ops) // 4, 14))
    steps = improved = 0
    kinds_of = {o: set(inst.p[o]) for o in open_ops}
    while time.monotonic() < deadline - 0.2:
        steps += 1
        kind = rng.choice(("window", "window", "window", "assembly", "station"))
        starts = {o: values[model.start[o].Index()] for o in open_ops}
        t1 = -1
        if kind == "window":
            o0 = rng.choice(open_ops)
            order = sorted(open_ops, key=lambda o: abs(starts[o] - starts[o0]))
            relax = set(order[:size])
            t1 = min(starts[o] for o in relax)
        elif kind == "assembly":
            asms = list(prob.assemblies)
            rng.shuffle(asms)
            relax = set()
            for a in asms:
                relax |= {o for o in a.operations if o not in prob.frozen}
                if len(relax) >= size:
                    break
        else:
            used = sorted(
                {si for (o, si), y in model.assign.items() if o in starts and values[y.Index()]}
            )
            rng.shuffle(used)
            relax = set()
            for si in used:
                relax |= {
                    o
                    for (o, sj), y in model.assign.items()
                    if sj == si and o in starts and values[y.Index()]
                }
                if len(relax) >= size:
                    break
        fixed = {
            k: values[y.Index()]
            for k, y in model.assign.items()
            if k[0] not in relax and k[0] not in prob.frozen
        }
        free_kinds = set().union(*(kinds_of[o] for o in relax)) if relax else set()
        fixed_slots = {
            s.index: values[model.present[s.index].Index()]
            for s in model.slots
            if s.frozen_id is None and s.kind not in free_kinds
        }
        # keep the order of the operations that stay: per station and per assembly
        chains: list[tuple[str, str]] = []
        per_slot: dict[int, list[str]] = {}
        for (o, si), y in model.assign.items():
            if o in starts and o not in relax and values[y.Index()]:
                per_slot.setdefault(si, []).append(o)
        for lst in per_slot.values():
            lst.sort(key=lambda o: starts[o])
            chains.extend(itertools.pairwise(lst))
        for o_list in sol.sequence.values():
            keep = [o for o in o_list if o in starts and o not in relax]
            chains.extend(itertools.pairwise(keep))
        fixed_cells = {k: values[z.Index()] for k, z in model.zcell.items() if k[0] in fixed_slots}
        # everything that starts before the window stays exactly where it is
        pinned = {o: starts[o] for o in open_ops if o not in relax and starts[o] < t1}
        limit = min(step_limit, deadline - time.monotonic())
        if limit < 0.1:
            break
        v2, sol2, status = _lns_step(
            model,
            values,
            fixed,
            fixed_slots,
            limit,
            threads,
            chains=chains,
            cells=fixed_cells,
            pinned=pinned,
        )
        if v2 is not None and sol2.makespan <= cur_obj:
            if sol2.makespan < cur_obj:
                improved += 1
                if tracker is not None:
                    tracker.solution(seconds(sol2.makespan))
            values, sol, cur_obj = v2, sol2, sol2.makespan
        size = min(len(open_ops), size + 1) if status == "OPTIMAL" else max(3, size - 1)
    return sol, f"{steps} steps, {improved} improving, final size {size}"


def _lns_step(
    model: PlanningModel,
    values: list[int] | None,
    fixed: dict[tuple[str, int], int],
    fixed_slots: dict[int, int],
    limit: float,
    threads: int,
    hint: Solution | None = None,
    mapping: dict[int, int] | None = None,
    chains: list[tuple[str, str]] = (),
    cells: dict[tuple[int, Cell], int] | None = None,
    pinned: dict[str, int] | None = None,
):
    m2 = model.m.Clone()
    m2.ClearHints()
    for a, b in chains:
        sb = m2.GetIntVarFromProtoIndex(model.start[b].Index())
        ea = m2.GetIntVarFromProtoIndex(model.end[a].Index())
        m2.Add(sb >= ea)
    for o, v in (pinned or {}).items():
        m2.Add(m2.GetIntVarFromProtoIndex(model.start[o].Index()) == v)
    for (si, c), v in (cells or {}).items():
        z = model.zcell[(si, c)]
        if isinstance(z, cp_model.IntVar) and z.Index() >= 0:
            m2.Add(m2.GetIntVarFromProtoIndex(z.Index()) == v)
    for k, v in fixed.items():
        m2.Add(m2.GetIntVarFromProtoIndex(model.assign[k].Index()) == v)
    for si, v in fixed_slots.items():
        m2.Add(m2.GetIntVarFromProtoIndex(model.present[si].Index()) == v)
    if values is not None:
        for i, v in enumerate(values):
            m2.AddHint(m2.GetIntVarFromProtoIndex(i), v)
    elif hint is not None and mapping is not None:
        saved = model.m
        model.m = m2
        try:
            model.add_hint(hint, mapping)
        finally:
            model.m = saved
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.05, limit)
    solver.parameters.num_workers = threads
    for k, v in LNS_PARAMS.items():
        setattr(solver.parameters, k, v)
    st = solver.Solve(m2)
    name = solver.StatusName(st)
    if st not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None, None, name
    vals = list(solver.ResponseProto().solution)
    return vals, model.extract(solver), name


def tighten(
    inst: Instance,
    sol: Solution,
    time_limit_s: float,
    threads: int,
    tracker: ProgressTracker | None,
    seed: int = 0,
) -> tuple[Solution, Schedule] | None:
    """Re-optimise with each station's cell and each unit's station sequence fixed, the
    travel allowances replaced by exact unit travel (op assignment and timing stay free)."""
    r = realise(inst, sol)
    slots = []
    for i, st in enumerate(sol.stations):
        slots.append(Slot(i, st.kind, (st.cell,), st.frozen_id))
    exact = {u: seq for u, seq in r.unit_sequences.items() if seq}
    model = PlanningModel(inst, slots, horizon=sol.makespan, exact_units=exact)
    # presence is fixed: every station of the plan stays
    for s in slots:
        if s.frozen_id is None:
            model.m.Add(model.present[s.index] == 1)
    # without allowances the transporter cumulative is still allowance-based (exact in
    # realise); unit travel is exact
    model.add_hint(sol, {i: i for i in range(len(sol.stations))})
    res = model.solve(time_limit_s, threads, tracker, seed=seed)
    if res.solution is None:
        return None
    # the units must stay on their sequences: realise with the same sequences
    sched = realise_fixed(inst, res.solution, exact)
    if sched is None:
        return None
    return res.solution, sched


def solver_version() -> str:
    import ortools

    return ortools.__version__


def chain_bound_s(problem: PlanningProblem) -> float:
    """A simple lower bound (seconds) in case `lmas_kg.planning.bounds` is not available.

    max over assemblies of release + earliest possible first ready + sum of shortest
    processing times (an assembly's operations never overlap), and the work bound over
    the stations that can coexist.
    """
    inst = Instance.build(problem)
    frozen = problem.frozen
    now = problem.state.now_s
    first_ready: dict[str, float] = {}
    for k in problem.buildable_kinds:
        travel = 0.0
        for e, _ in k.needs:
            us = problem.units_of_type(e)
            nearest = min(
                (
                    u.release_s
                    + min(problem.travel_s(u.speed_m_s, u.cell, c) for c in problem.allowed_cells)
                    for u in us
                ),
                default=0.0,
            )
            travel = max(travel, nearest)
        first_ready[k.id] = max(now, travel) + k.setup_s
    standing = {
        fs.station_type: fs.ready_s
        for fs in problem.state.stations.values()
        if fs.dissolve_s is None and fs.accepts_new_work
    }
    for t, r in standing.items():
        first_ready[t] = min(first_ready.get(t, math.inf), r)
    best = 0.0
    total_work = 0.0
    earliest = math.inf
    for a in problem.assemblies:
        open_ops = [o for o in a.operations if o not in frozen]
        done_end = max((frozen[o].end_s for o in a.operations if o in frozen), default=0.0)
        work = sum(problem.operation_by_id[o].min_time_s for o in open_ops)
        total_work += work
        if not open_ops:
            best = max(best, done_end)
            continue
        firsts = [o for o in open_ops if all(q in frozen for q in a.predecessors[o])]
        start = min(
            max(
                problem.operation_by_id[o].release_s,
                done_end,
                min(
                    first_ready.get(t, math.inf)
                    for t, _ in problem.options(problem.operation_by_id[o])
                ),
            )
            for o in firsts
        )
        earliest = min(earliest, start)
        best = max(best, start + work)
    if math.isfinite(earliest) and inst.concurrency > 0:
        best = max(best, earliest + total_work / inst.concurrency)
    return best
