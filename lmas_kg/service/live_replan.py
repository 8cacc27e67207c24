"""Orders that arrive while the plan runs (issue 14, O02/UC1): planned from the factory's
state and put in force inside the running execution, without a reset (R35, R37
update_schedule).

The state is the one REORGANIZATION plans from (`lmas_kg.disruption.state`): the plan in
force as it really went, and from a commit time `t_c` on the rest to plan. What starts
before `t_c` keeps its plan (the frozen zone): nothing executed or running changes. Modes:

- `replan`: all unstarted work after `t_c` re-optimised with the new orders, optionally
  weighing each change of the running plan (`stability_weight_s`);
- `insert`: the running plan kept as it is, the new work placed in its gaps and on free
  units (`lmas_kg.planning.insertion`, milliseconds);
- `append`: the running plan kept as it is, the new assemblies planned after it, every
  resource released at its end (the naive baseline);
- `auto`: `insert` and `replan` both predicted from the same state, the better by the
  case's objective taken (`insert` on a tie: it changes nothing that was promised).

Three steps, so that a paced run keeps running while the planner works: `capture` (under
the execution's lock: the state and `t_c`), `solve` (no lock) and `commit` (under the lock:
the new plan replaces the one in force for every holon, as a reorganisation's does). A run
paced at `speed` has `t_c = now + (limit x margin) x speed`; a run stepped as fast as
possible stands while the planner works and is charged the planning time instead (the new
work moves `charge_s` later, `state.shifted`), as REORGANIZATION is.

Every live re-plan reports its churn: the not-yet-started operations of the plan in force
that changed station, units or start by more than `CHURN_SHIFT_S`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from lmas_kg.disruption.plan_store import (
    match_iris,
    put_in_force,
    revision_of,
    store_plan,
    stored_iris,
)
from lmas_kg.disruption.state import (
    EPS_S,
    as_executed,
    from_where_they_are,
    handing_on,
    shifted,
    withheld,
)
from lmas_kg.holons import equipment as equipment_rules
from lmas_kg.knowledge.case import ORDERS_FILE, Case
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.planning.geometry import as_cell
from lmas_kg.planning.objective import CHANGE_SHIFT_S, MAKESPAN
from lmas_kg.planning.problem import PlanningState
from lmas_kg.planning.progress import ProgressCallback
from lmas_kg.planning.schedule import PlannedStation, Schedule
from lmas_kg.service.equipment_changes import withheld_units

if TYPE_CHECKING:
    from lmas_kg.service.live_simulation import Simulation
    from lmas_kg.simulation.engine import Execution

REPLAN = "replan"
INSERT = "insert"
APPEND = "append"
AUTO = "auto"
LIVE_MODES = (REPLAN, INSERT, APPEND, AUTO)
PLANNER_SHARE = 0.85  # of a live re-plan's time limit given to the planner itself
CHURN_SHIFT_S = CHANGE_SHIFT_S  # a start moved by more than this is a change


def live_mode(optimization_extra: dict[str, Any], default: str) -> str:
    """The live mode a case's `optimization.live` asks for, else `default`."""
    mode = optimization_extra.get("live", default)
    return mode if isinstance(mode, str) else default


def stability_weight(optimization_extra: dict[str, Any], default: float = 0.0) -> float:
    """The seconds of makespan a change of the running plan costs a `replan`
    (`optimization.stability_weight_s`), else `default`."""
    w = optimization_extra.get("stability_weight_s", default)
    return float(w) if _is_weight(w) else default


def _is_weight(w: Any) -> bool:
    """A stability weight: seconds, a number >= 0 (not a boolean)."""
    return isinstance(w, int | float) and not isinstance(w, bool) and w >= 0


def check_live_mode(content: Any, source: str = ORDERS_FILE) -> None:
    """`InvalidInput` naming `/optimization/live` when a customer_order.json content asks
    for a live mode there is none of."""
    opt = content.get("optimization") if isinstance(content, dict) else None
    if not isinstance(opt, dict):
        return
    if "live" in opt and opt["live"] not in LIVE_MODES:
        known = ", ".join(LIVE_MODES)
        message = f"optimization.live is one of {known}, not {opt['live']!r}."
        raise InvalidInput([Violation(source, "/optimization/live", "live-mode", message)])
    w = opt.get("stability_weight_s", 0.0)
    if not _is_weight(w):
        message = f"optimization.stability_weight_s is a number of seconds >= 0, not {w!r}."
        path = "/optimization/stability_weight_s"
        raise InvalidInput([Violation(source, path, "stability-weight", message)])


@dataclass(frozen=True)
class InForce:
    """The plan in force of a running execution, with what names its activities."""

    schedule: Schedule
    move_iris: list[str]
    transport_iris: list[str]
    revision: int
    failed: list[str]  # units failed so far (the switch mechanism's), never planned with
    station_ids: frozenset[str]  # every station id any plan of the run used


@dataclass(frozen=True)
class Capture:
    """The state a live re-plan plans from."""

    mode: str
    now_s: float  # the execution's time when captured
    commit_s: float  # t_c: what starts before it keeps its plan
    state: PlanningState
    executed: Schedule  # the plan in force as it went up to now (the churn's reference)
    system_id: int  # which build of the execution it was taken on (a reset makes another)


@dataclass(frozen=True)
class LiveOutcome:
    """One live re-plan: the planner's answer and what was put in force."""

    raw: Schedule  # the planner's answer
    plan: Schedule | None  # the plan put in force, charge included (None: none found)
    mode: str
    now_s: float
    commit_s: float
    charge_s: float
    wall_s: float
    churn: int | None
    attempts: int = 1

    def to_json(self) -> dict[str, Any]:
        live = self.raw.extra.get("live", {})
        return {
            "mode": self.mode,
            "chosen": chosen_mode(self.mode, self.raw),
            "predicted": live.get("predicted"),
            "objective_value": None if self.plan is None else objective_value(self.plan),
            "now_s": round(self.now_s, 3),
            "commit_s": round(self.commit_s, 3),
            "charge_s": round(self.charge_s, 3),
            "planning_wall_s": round(self.wall_s, 3),
            "attempts": self.attempts,
            "makespan_s": None if self.plan is None else self.plan.makespan_s,
            "churn": self.churn,
        }


def chosen_mode(mode: str, raw: Schedule) -> str:
    """The mode whose answer `raw` is (under `auto`, the one `better_of` took)."""
    chosen = raw.extra.get("live", {}).get("chosen", mode)
    return chosen if isinstance(chosen, str) else mode


def objective_value(plan: Schedule) -> float | None:
    """The plan's figure under its objective: the weighted tardiness, else the makespan."""
    if plan.objective == MAKESPAN or plan.objective_value is None:
        return plan.makespan_s
    return plan.objective_value


def in_force(ex: Execution) -> InForce:
    """The plan in force: the switch mechanism's when failures were injected, else the
    plan graph's (with the IRIs a previous live re-plan gave its activities)."""
    from lmas_kg.planning.plan_graph import read_schedule

    smh = ex.disruptions
    if smh is not None:
        run = smh.run
        earlier = [smh.original, *(s for _, s in run.superseded)]
        named = frozenset(st.id for p in [*earlier, run.schedule] for st in p.stations)
        return InForce(
            run.schedule, run.move_iris, run.transport_iris, run.revision, list(run.failed), named
        )
    schedule = read_schedule(ex.store)
    if schedule is None:
        raise LookupError("no plan in force")
    moves, transports = stored_iris(ex.store)
    named = frozenset(st.id for st in schedule.stations)
    return InForce(schedule, moves, transports, revision_of(moves, transports), [], named)


def plan_end_s(schedule: Schedule) -> float:
    """When everything of `schedule` has ended (its last station dissolved)."""
    ends = [o.end_s for o in schedule.operations]
    ends += [s.dissolve_s for s in schedule.stations]
    ends += [t.end_s for t in schedule.transports] + [m.end_s for m in schedule.equipment_moves]
    return max(ends, default=0.0)


def capture(
    ex: Execution, case: Case, mode: str, commit_s: float, stability_weight_s: float = 0.0
) -> Capture:
    """The state to plan from: the plan in force as it went up to now, frozen up to
    `commit_s` (`append`: up to the plan's end, whatever `commit_s`); with the plan in
    force's open operations as the reference a stability weight counts changes against.
    Hold the execution still while this runs."""
    if mode not in LIVE_MODES:
        raise ValueError(f"unknown live mode {mode!r}")
    now = ex.now
    current = in_force(ex)
    executed = as_executed(ex, current.schedule, current.move_iris, current.transport_iris, now)
    commit = max(commit_s, now + EPS_S)
    if mode == APPEND:
        commit = max(commit, plan_end_s(executed) + EPS_S)
    state = handing_on(PlanningState.from_schedule(case, executed, commit, current.failed))
    state = dataclasses.replace(state, station_ids=state.station_ids | current.station_ids)
    state = withheld(state, withheld_units(ex.store, commit))  # maintenance windows
    if stability_weight_s > 0 and mode in (REPLAN, AUTO):
        cell_of = {s.id: as_cell(s.cell) for s in executed.stations}
        reference = {
            o.id: (o.start_s, cell_of[o.station])
            for o in executed.operations
            if o.id not in state.operations
        }
        state = dataclasses.replace(
            state, reference=reference, stability_weight_s=stability_weight_s
        )
    return Capture(mode, now, commit, state, executed, id(ex.system))


def solve(
    case: Case,
    taken: Capture,
    *,
    time_limit_s: float,
    threads: int,
    seed: int = 0,
    progress: ProgressCallback | None = None,
) -> tuple[Schedule, float]:
    """The planner's answer from the captured state, and its wall time. Under `auto` the
    answer is the better of `insert` and `replan` (`extra["live"]` says which, and what
    each predicted)."""
    from lmas_kg.planning.scheduler import plan  # the solvers load when first needed

    t0 = time.perf_counter()
    by_insert = inserted(case, taken, taken.commit_s) if taken.mode in (INSERT, AUTO) else None
    if by_insert is not None and taken.mode == INSERT:
        return by_insert, time.perf_counter() - t0
    budget = PLANNER_SHARE * time_limit_s - (time.perf_counter() - t0)  # the rest: overshoot
    raw = plan(
        case,
        time_limit_s=max(0.5, budget),
        threads=threads,
        state=taken.state,
        seed=seed,
        progress=progress,
        bounds=False,  # the factory waits for the plan, not for a proof of its quality
    )
    if by_insert is not None:
        raw = better_of(case, taken, by_insert, raw)
    return raw, time.perf_counter() - t0


def inserted(case: Case, taken: Capture, not_before_s: float) -> Schedule:
    """The running plan with the new assemblies inserted (`planning.insertion`); a
    schedule without operations when they fit nowhere."""
    from lmas_kg.planning.insertion import NoInsertion, insert

    try:
        return insert(
            case,
            taken.executed,
            not_before_s=not_before_s,
            failed_units=taken.state.failed_units,
            station_ids=taken.state.station_ids,
        )
    except NoInsertion as err:
        return Schedule(case.name, "infeasible", None, None, None, 0.0, {},
                        extra={"reasons": [str(err)]})  # fmt: skip


def better_of(case: Case, taken: Capture, by_insert: Schedule, by_replan: Schedule) -> Schedule:
    """`auto`: the better of the two answers by the case's objective (`insert` on a tie),
    with both predictions in `extra["live"]`."""
    from lmas_kg.planning.objective import improves, schedule_key
    from lmas_kg.planning.problem import PlanningProblem

    problem = PlanningProblem.from_case(case, taken.state)
    answers = {INSERT: by_insert, REPLAN: by_replan}
    keys = {m: schedule_key(problem, s) for m, s in answers.items() if s.operations}
    chosen = INSERT if INSERT in keys else REPLAN
    if REPLAN in keys and INSERT in keys and improves(keys[REPLAN], keys[INSERT]):
        chosen = REPLAN
    out = answers[chosen]
    predicted = {m: list(k) for m, k in keys.items()}
    out.extra = {**out.extra, "live": {"chosen": chosen, "predicted": predicted}}
    return out


def commit(
    ex: Execution, case: Case, taken: Capture, raw: Schedule, *, wall_s: float, charge_s: float
) -> LiveOutcome:
    """Put the planner's answer in force inside the running execution (hold it still while
    this runs): the holons of the new orders are created, every holon gets its new local
    schedule, the planned wake-ups of what has not begun are those of the new plan."""
    if not raw.operations:
        return LiveOutcome(raw, None, taken.mode, taken.now_s, taken.commit_s, 0.0, wall_s, None)
    # nothing new starts before the planner has answered (`now + charge`); what comes after
    # the commit time is already that late (an append's work, after the plan's end)
    charge_s = max(0.0, taken.now_s + charge_s - taken.commit_s)
    chosen = chosen_mode(taken.mode, raw)
    if chosen == INSERT:  # nothing of the running plan moves: insert after the charge
        plan = raw if charge_s <= 0 else inserted(case, taken, taken.commit_s + charge_s)
    else:
        plan = shifted(from_where_they_are(case, raw, taken.state), taken.state, charge_s)
    current = in_force(ex)
    executed = as_executed(ex, current.schedule, current.move_iris, current.transport_iris, ex.now)
    moves, transports = match_iris(
        plan, executed, current.move_iris, current.transport_iris, current.revision + 1
    )
    ex.case = case  # the execution's case now has the new orders
    ex.world.add_units(case)  # and the units added during the run
    smh = ex.disruptions
    if smh is not None:
        smh.case = case
        run = smh.run
        run.superseded.append((f"{case.name}-rev{run.revision}", run.schedule))
        run.adopt(ex.system, plan, moves, transports)
        if not run.decisions:  # a reset replays from the plan with the new orders
            smh.original = copy.deepcopy(plan)
    else:
        store_plan(ex.store, plan, moves, transports)
        put_in_force(ex.system)
    for unit in list(ex.system.local.unit_transports):  # a free one heads for its next pick-up
        equipment_rules.position_transporter(ex.system, unit)
    churned = churn(taken.executed, plan, taken.state.operations)
    return LiveOutcome(
        raw, plan, taken.mode, taken.now_s, taken.commit_s, charge_s, wall_s, churned
    )


def replan_now(
    ex: Execution,
    case: Case,
    mode: str,
    *,
    time_limit_s: float,
    threads: int,
    charge_s: float | None = None,
    charge_factor: float = 1.0,
    seed: int = 0,
    stability_weight_s: float = 0.0,
) -> LiveOutcome:
    """A live re-plan of an execution that stands while the planner works (the CLI, a run
    stepped as fast as possible): charged `charge_s` (default `charge_factor` x the
    planning wall time) on the simulated clock. It plans from a commit time that already
    leaves the planner that charge (`charge_factor` x its time limit when the charge is
    the wall time), so the plan is put in force as planned; only what the planner takes
    beyond it moves the new work later (`state.shifted`)."""
    ahead = charge_s if charge_s is not None else charge_factor * time_limit_s
    taken = capture(ex, case, mode, ex.now + ahead, stability_weight_s)
    raw, wall = solve(case, taken, time_limit_s=time_limit_s, threads=threads, seed=seed)
    charge = charge_s if charge_s is not None else charge_factor * wall
    return commit(ex, case, taken, raw, wall_s=wall, charge_s=charge)


def standing_charge_s(
    running: bool, speed: float | None, charge_factor: float, wall_s: float
) -> float:
    """The simulated seconds a run that stood `wall_s` for the planner is charged: none when
    paused, what the clock would have run when paced, `charge_factor` x the wall time when
    stepped as fast as possible. With the planner's time limit for `wall_s`: how far ahead
    of now such a re-plan commits (see `replan_now`)."""
    if not running:
        return 0.0
    return wall_s * speed if speed is not None else charge_factor * wall_s


def churn(before: Schedule, after: Schedule, frozen: Collection[str]) -> int:
    """How many operations of `before` not in `frozen` changed station (its type, cell or
    units: a station not yet formed may be renamed and still be the same), or start by
    more than `CHURN_SHIFT_S`, in `after` (one left out counts as changed)."""
    where_before = {s.id: _where(s) for s in before.stations}
    where_after = {s.id: _where(s) for s in after.stations}
    later = {o.id: o for o in after.operations}
    changed = 0
    for o in before.operations:
        if o.id in frozen:
            continue
        n = later.get(o.id)
        if (
            n is None
            or where_after.get(n.station) != where_before.get(o.station)
            or abs(n.start_s - o.start_s) > CHURN_SHIFT_S
        ):
            changed += 1
    return changed


def _where(station: PlannedStation) -> tuple[str, tuple[int, ...], tuple[str, ...]]:
    return station.station_type, tuple(station.cell), tuple(sorted(station.equipment))


class LiveReplanner:
    """Live re-plans of the service's execution, for the planning queue's worker.

    A paced run keeps running while the planner works; its commit time leaves the planner
    `margin` x its time limit of simulated time. If the run has gone past the commit time
    by the answer (the planner took longer, the speed was raised), the re-plan is done
    again from the later state with twice the margin; the last of `attempts` holds the run
    still while it plans. A run stepped as fast as possible (or paused) stands while the
    planner works; a running one is charged `charge_factor` x the planning wall time.
    """

    def __init__(
        self, simulation: Simulation, *, charge_factor: float = 1.0, margin: float = 2.0
    ) -> None:
        self._simulation = simulation
        self._charge_factor = charge_factor
        self._margin = margin
        self.attempts = 3

    def plan(
        self,
        case: Case,
        *,
        mode: str,
        time_limit_s: float,
        threads: int,
        progress: ProgressCallback | None = None,
        still_current: Callable[[], bool] = lambda: True,
        stability_weight_s: float = 0.0,
    ) -> LiveOutcome | None:
        """Plan the orders of `case` into the running execution and put the plan in force;
        None when no execution runs (configured and not finished) to plan into."""
        sim = self._simulation
        margin = self._margin
        for attempt in range(1, self.attempts + 1):
            paced = sim.state == "running" and sim.speed is not None
            stand = not paced or attempt == self.attempts
            with sim.held() if stand else contextlib.nullcontext():
                with sim.lock:
                    ex = sim.execution
                    if ex is None or not ex.configured or ex.finished:
                        return None
                    speed = sim.speed or 0.0
                    running = sim.state == "running"
                    if not stand:
                        commit_s = sim.now() + time_limit_s * margin * speed
                    else:  # leave the planner what it will be charged (see replan_now)
                        ahead = standing_charge_s(running, sim.speed, self._charge_factor,
                                                  time_limit_s)  # fmt: skip
                        commit_s = ex.now + ahead
                    taken = capture(ex, case, mode, commit_s, stability_weight_s)
                raw, wall = solve(
                    case, taken, time_limit_s=time_limit_s, threads=threads, progress=progress
                )
                with sim.lock:
                    if sim.execution is not ex or id(ex.system) != taken.system_id:
                        continue  # reset meanwhile: plan again from the new state
                    if not still_current():
                        return LiveOutcome(
                            raw, None, mode, taken.now_s, taken.commit_s, 0.0, wall, None
                        )
                    moved = ex.now > taken.now_s + EPS_S if stand else ex.now >= taken.commit_s
                    if moved:
                        margin *= 2
                        continue
                    charge = 0.0
                    if stand:  # the clock stood for the planner: charge it
                        charge = standing_charge_s(running, sim.speed, self._charge_factor, wall)
                    outcome = commit(ex, case, taken, raw, wall_s=wall, charge_s=charge)
                    if outcome.plan is not None:
                        sim.plan_replaced(outcome.plan)
                        if sim.state == "finished":  # it ran out of work meanwhile: go on
                            sim.start(sim.speed)
                    return dataclasses.replace(outcome, attempts=attempt)
        return None
