"""The search: from a planning problem to the best plan found in the time limit.

The pipeline of `search` (docs/planning.md, "The search"), all in integer ticks
(`problem.TICKS_PER_S`):
1. `instance.Instance`: the problem in ticks, the cluster of candidate cells, the allowances;
2. `greedy.greedy`: the first plan (well under a second), then `greedy.grasp` restarts;
   right after the first plan (before the bounds, which may take seconds), on a
   job-shop-like case (`interval_model.fits`: from scratch, makespan, every equipment
   type serving one station type, a cell for each of its machines; not a small case), the
   interval model hinted with the greedy plan, until `INTERVAL_SHARE` of the limit (at
   least 15 % of it) or a stall. Chosen by these figures because there stations never
   need to dissolve, so machines formed once and kept lose nothing, and CP-SAT's interval
   propagation on that job shop beats the slot model's station slots (job shop
   `<51,1,51>`: optimal for its model in 0.2 s, where the slot path stalled far above).
   Its plan is kept only when `_improves` says it is better, so the others still win
   where they do;
3. `slot_model.PlanningModel`: CP-SAT over a pool of optional station slots, hinted with
   the best restart (small cases: the exact model, which can prove the optimum);
4. `realise.realise`: concrete units and transporters, moves and transports;
5. `tighten`: with the unit sequences fixed, the allowances replaced by exact travel.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from lmas_kg.planning import interval_model
from lmas_kg.planning.greedy import best_greedy, grasp, greedy
from lmas_kg.planning.instance import Instance, Solution
from lmas_kg.planning.objective import (
    MAKESPAN,
    improves,
    schedule_key,
    solution_key,
    urgency_by_assembly,
)
from lmas_kg.planning.problem import PlanningProblem, seconds, ticks
from lmas_kg.planning.progress import ProgressTracker
from lmas_kg.planning.realise import Realised, Unrealisable, realise, realise_fixed
from lmas_kg.planning.schedule import Schedule
from lmas_kg.planning.slot_model import PlanningModel
from lmas_kg.planning.slot_pool import (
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
INTERVAL_SHARE = 0.5  # the interval model (job shops) runs until this share of the limit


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
    after_first: Callable[[], None] | None = None,
    candidates: int | None = None,
) -> SearchResult:
    """Greedy (first plan), randomised greedy restarts, CP-SAT over the slot pool,
    exact-travel tightening of the best plan."""
    tracker = tracker or ProgressTracker()
    t0 = time.monotonic()
    notes: list[str] = []
    inst = Instance.build(problem)
    tracker.set_phase("greedy")
    hint = greedy(inst)
    if problem.objective != MAKESPAN:
        hint = _better(inst, hint, greedy(inst, urgency=urgency_by_assembly(problem)))
    if hint is None:
        hint = best_greedy(inst, seed=seed, budget_s=min(2.0, 0.04 * time_limit_s + 0.2))
    if hint is None:
        return SearchResult(None, None, 0, "infeasible", None, None, ["greedy found no plan"])
    real0 = realise(inst, hint)
    best, best_sched = hint, real0.schedule
    tracker.solution(_ms(best_sched), "greedy")
    notes.append(f"greedy makespan {_ms(best_sched):.1f} s")
    if interval_model.fits(problem) and not is_small(problem):  # before the bounds: docstring
        best, best_sched = _interval_phase(
            inst, best, best_sched,
            max(t0 + INTERVAL_SHARE * time_limit_s, time.monotonic() + 0.15 * time_limit_s),
            threads, tracker, seed, notes,
        )  # fmt: skip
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
    for cand in pool:
        sched = realised_or_none(inst, cand, notes)
        if sched is not None and _improves(problem, sched, best_sched):
            best, best_sched = cand, sched
    notes.append(f"restarts: {runs} runs, best {_ms(best_sched):.1f} s")
    open_ops = problem.open_operations
    avg_options = sum(len(inst.p[o.id]) for o in open_ops) / max(1, len(open_ops))
    if candidates is None:
        candidates = CANDIDATES if avg_options > CANDIDATES_ABOVE else 0
    kinds_for = candidate_kinds(inst, hint, candidates) if candidates else None
    if kinds_for is not None:
        notes.append(f"candidate station types per operation: best {candidates}")
    slots = slot_pool(inst, hint, kinds_for=kinds_for)
    mapping = map_hint(inst, slots, hint)
    t_build = time.monotonic()
    model = PlanningModel(inst, slots, horizon=_horizon(problem, hint), kinds_for=kinds_for)
    built_s = time.monotonic() - t_build
    tracker.set_phase("search")
    deadline = t0 + time_limit_s * (1.0 - tighten_share)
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
        ex = _better(inst, _at(pool, 1), _at(more, 1))
        pool = [_best_of(inst, pool[0], more[0]), *([ex] if ex is not None else [])]
        notes.append(f"cp-sat stalled; {runs2} more restarts")
        for cand in pool:
            sched = realised_or_none(inst, cand, notes)
            if sched is not None and _improves(problem, sched, best_sched):
                best, best_sched = cand, sched
    cp_sched = None if sol is None else realised_or_none(inst, sol, notes)
    if cp_sched is None:
        sol = None
    elif sol is not None and not _improves(problem, best_sched, cp_sched):
        best, best_sched = sol, cp_sched
    # exact travel: fix unit sequences and cells, re-optimise timing and assignment, for
    # the CP plan (the most slack in its allowances) and the best exact-greedy plan
    tracker.set_phase("exact-travel")
    todo = [sol if sol is not None else hint, *pool[1:]]
    for n, cand in enumerate(todo):
        remaining = time_limit_s - (time.monotonic() - t0)
        share = remaining * (0.6 if n == 0 and len(todo) > 1 else 1.0)
        if share < 0.3 + 2 * built_s:  # building its model takes about as long as the search's
            break
        better = tighten(inst, cand, time.monotonic() + share, threads, tracker, seed)
        if better is not None:
            sol2, sched2 = better
            if _improves(problem, sched2, best_sched):
                notes.append(f"exact travel: {_ms(best_sched):.1f} -> {_ms(sched2):.1f} s")
                best, best_sched = sol2, sched2
    tracker.solution(_ms(best_sched))
    return SearchResult(
        best,
        best_sched,
        0,
        "feasible",
        tracker.first_solution_s,
        tracker.best_solution_s,
        notes + ([] if not optimal else ["restricted model solved to optimality"]),
    )


def _interval_phase(
    inst: Instance,
    best: Solution,
    best_sched: Schedule,
    deadline: float,
    threads: int,
    tracker: ProgressTracker,
    seed: int,
    notes: list[str],
) -> tuple[Solution, Schedule]:
    """The interval model (`interval_model`) hinted with the incumbent until `deadline`
    (or a stall); its plan replaces the incumbent only when `_improves` says it is better."""
    tracker.set_phase("interval")
    limit = deadline - time.monotonic()
    if limit < 0.2:
        return best, best_sched
    stall = max(2.0, 0.4 * limit)  # a stall: 40 % of its share without a better plan
    t = time.monotonic()
    sol, status = interval_model.solve_interval(
        inst, best, limit, threads, tracker, seed=seed, stall_s=stall
    )
    notes.append(f"interval model {status} in {time.monotonic() - t:.1f} s")
    sched = None if sol is None else realised_or_none(inst, sol, notes)
    if sol is not None and sched is not None and _improves(inst.problem, sched, best_sched):
        notes.append(f"interval model: {_ms(best_sched):.1f} -> {_ms(sched):.1f} s")
        return sol, sched
    return best, best_sched


def realised_or_none(inst: Instance, cand: Solution, notes: list[str]) -> Schedule | None:
    """A candidate plan (a restart's, the CP-SAT model's) with exact times, or None (noted)
    when it cannot have them: planned from a state (a re-plan), its travel allowances may
    time a unit tighter than its exact trip, and one such candidate must not end the search;
    the others (at least the greedy plan it started from) go on."""
    try:
        return realise(inst, cand).schedule
    except Unrealisable as exc:
        notes.append(f"a restart's plan dropped: {exc}")
        return None


def _ms(schedule: Schedule) -> float:
    """The makespan of a realised plan (always set: it holds every operation)."""
    assert schedule.makespan_s is not None
    return schedule.makespan_s


def _improves(problem: PlanningProblem, a: Schedule, b: Schedule) -> bool:
    """Is realised plan `a` strictly better than `b` for the problem's objective? Under
    `makespan` exactly `makespan(a) < makespan(b) − 1e-9` (its key is the makespan alone)."""
    return improves(schedule_key(problem, a), schedule_key(problem, b))


def _horizon(problem: PlanningProblem, hint: Solution) -> int:
    """The CP models' horizon: the hint's makespan (nothing longer can be better); under
    `weighted_tardiness` or with a stability weight twice that, so that a plan less tardy
    or calmer but longer stays open."""
    if problem.minimises_makespan:
        return hint.makespan
    return 2 * hint.makespan


def _at(xs: list[Solution], i: int) -> Solution | None:
    return xs[i] if i < len(xs) else None


def _best_of(inst: Instance, a: Solution, b: Solution) -> Solution:
    """The better plan in ticks for the objective (`a` on ties)."""
    return a if solution_key(inst, a) <= solution_key(inst, b) else b


def _better(inst: Instance, a: Solution | None, b: Solution | None) -> Solution | None:
    if a is None or b is None:
        return a or b
    return _best_of(inst, a, b)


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
    model = PlanningModel(inst, slots, horizon=_horizon(inst.problem, best), exact=True)
    if mapping is not None:
        model.add_hint(best, mapping, real0.unit_sequences, real0.transporter_of)
    tracker.set_phase("exact")
    res = model.solve(max(0.2, deadline - time.monotonic()), threads, tracker, log=log, seed=seed)
    notes.append(f"exact model {res.status} in {res.wall_s:.1f} s, {len(slots)} slots")
    if res.solution is not None:
        sched = realise(inst, res.solution).schedule
        if not _improves(inst.problem, best_sched, sched):
            best, best_sched = res.solution, sched
    bound = 0
    # the model's bound bounds the makespan only when the makespan is what it minimised
    if exact_in_ticks(inst) and inst.problem.minimises_makespan:
        if res.status == "OPTIMAL":
            bound = ticks(_ms(best_sched), up=False)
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


def tighten(
    inst: Instance,
    sol: Solution,
    deadline: float,
    threads: int,
    tracker: ProgressTracker | None,
    seed: int = 0,
) -> tuple[Solution, Schedule] | None:
    """Re-optimise with each station's cell and each unit's station sequence fixed, the
    travel allowances replaced by exact unit travel (op assignment and timing stay free),
    until `deadline` (time.monotonic()). None when nothing better is found, or `sol`
    cannot have exact times to start from."""
    try:
        r = realise(inst, sol)
    except Unrealisable:
        return None
    slots: list[Slot] = []
    for i, st in enumerate(sol.stations):
        slots.append(Slot(i, st.kind, (st.cell,), st.frozen_id))
    exact = {u: seq for u, seq in r.unit_sequences.items() if seq}
    model = PlanningModel(inst, slots, horizon=sol.makespan, exact_units=exact)
    # presence is fixed: every station of the plan stays
    for s in slots:
        if s.frozen_id is None:
            model.m.add(model.present[s.index] == 1)
    # without allowances the transporter cumulative is still allowance-based (exact in
    # realise); unit travel is exact
    model.add_hint(sol, {i: i for i in range(len(sol.stations))})
    if deadline - time.monotonic() < 0.2:
        return None
    res = model.solve(deadline - time.monotonic(), threads, tracker, seed=seed)
    if res.solution is None:
        return None
    # the units must stay on their sequences: realise with the same sequences
    sched = realise_fixed(inst, res.solution, exact)
    if sched is None:
        return None
    return res.solution, sched


def solver_version() -> str:
    import ortools

    return str(ortools.__version__)  # type: ignore[attr-defined]  # not in ortools' stubs


def chain_bound_s(problem: PlanningProblem) -> float:
    """A simple lower bound (seconds), the part `cpsat-chain`: the one `plan` still has
    when `bounds.lower_bound` fails.

    max over assemblies of release + earliest possible first ready + sum of shortest
    processing times (an assembly's operations never overlap), and the work bound over
    the stations that can coexist.
    """
    inst = Instance.build(problem)
    chains = _chains(problem)
    best = max((c.finish for c in chains.values()), default=0.0)
    total_work = sum(c.work for c in chains.values())
    earliest = min((c.start for c in chains.values()), default=math.inf)
    if math.isfinite(earliest) and inst.concurrency > 0:
        best = max(best, earliest + total_work / inst.concurrency)
    return best


def earliest_completions_s(problem: PlanningProblem) -> dict[str, float]:
    """Per assembly, a time it cannot be done before (the chain part of `chain_bound_s`):
    what the weighted-tardiness bound (`objective.tardiness_lower_bound_s`) reads."""
    return {a: c.finish for a, c in _chains(problem).items()}


@dataclass
class _Chain:
    """An assembly's chain figures: earliest start of its open work (inf when all of it is
    done), its open work, and the time it cannot be done before."""

    start: float
    work: float
    finish: float


def _chains(problem: PlanningProblem) -> dict[str, _Chain]:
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
                    + min(problem.travel_s(u.cell, c, u.speed_m_s) for c in problem.allowed_cells)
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
    out: dict[str, _Chain] = {}
    for a in problem.assemblies:
        open_ops = [o for o in a.operations if o not in frozen]
        done_end = max((frozen[o].end_s for o in a.operations if o in frozen), default=0.0)
        work = sum(problem.operation_by_id[o].min_time_s for o in open_ops)
        if not open_ops:
            out[a.id] = _Chain(math.inf, work, done_end)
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
        out[a.id] = _Chain(start, work, start + work)
    return out
