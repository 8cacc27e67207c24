"""`lmas plan`: load and validate a case into a store, plan it, store and write the schedule."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from lmas_kg.planning.progress import Progress
from lmas_kg.planning.schedule import Schedule


def _format_progress(p: Progress) -> str:
    """Elapsed time, incumbent (and the engine that found it), bound (and which one), gap."""
    incumbent = "-" if p.incumbent_s is None else f"{p.incumbent_s:.1f} s ({p.incumbent_by})"
    bound = "-" if p.bound_s is None else f"{p.bound_s:.1f} s ({p.bound_by})"
    gap = "-" if p.gap is None else f"{100 * p.gap:.2f} %"
    return f"  {p.elapsed_s:6.1f} s  incumbent {incumbent}  bound {bound}  gap {gap}"


def _live_progress_line(p: Progress) -> None:
    """On a terminal: one line, rewritten in place."""
    print("\r" + _format_progress(p).ljust(78), end="", file=sys.stderr, flush=True)


class _ProgressLog:
    """Not on a terminal (a log, a pipe): one line per new incumbent or bound."""

    def __init__(self) -> None:
        self.last: tuple[float | None, float | None] = (None, None)

    def __call__(self, p: Progress) -> None:
        if (p.incumbent_s, p.bound_s) != self.last:
            self.last = (p.incumbent_s, p.bound_s)
            print(_format_progress(p), file=sys.stderr, flush=True)


def summary(schedule: Schedule) -> str:
    if schedule.makespan_s is None:
        return f"{schedule.case}: {schedule.status}"
    gap = "-" if schedule.gap is None else f"{100 * schedule.gap:.2f} %"
    return (
        f"{schedule.case}: {schedule.status}, makespan {schedule.makespan_s:.1f} s, "
        f"lower bound {schedule.lower_bound_s:.1f} s, gap {gap}, "
        f"{len(schedule.stations)} stations, {len(schedule.operations)} operations, "
        f"{len(schedule.transports)} transports, solved in {schedule.solve_time_s:.1f} s"
    )


def objective_line(schedule: Schedule) -> str | None:
    """The weighted tardiness and its bound (None under `makespan`: the summary says it)."""
    if schedule.objective == "makespan" or schedule.objective_value is None:
        return None
    bound = "-" if schedule.objective_bound is None else f"{schedule.objective_bound:.1f} s"
    return (
        f"objective {schedule.objective}: {schedule.objective_value:.1f} s "
        f"(bound {bound}; lower bound and gap above are the makespan's)"
    )


def order_lines(schedule: Schedule) -> list[str]:
    """One line per order: planned completion, due date, lateness, tardiness, priority."""
    lines = []
    for o in schedule.orders:
        due = "-" if o.latest_finish_s is None else f"{o.latest_finish_s:.1f}"
        late = "-" if o.lateness_s is None else f"{o.lateness_s:+.1f}"
        lines.append(
            f"  {o.order}: done {o.planned_completion_s:.1f} s, due {due}, "
            f"lateness {late}, tardiness {o.tardiness_s:.1f} s, priority {o.priority}"
        )
    return lines


def run_plan(args: argparse.Namespace) -> int:
    from lmas_kg.knowledge.loading import load_case, read_case
    from lmas_kg.knowledge.store import KnowledgeStore
    from lmas_kg.knowledge.violations import InvalidInput
    from lmas_kg.planning.plan_graph import read_schedule, store_schedule
    from lmas_kg.planning.problem import PlanningProblem
    from lmas_kg.planning.scheduler import plan
    from lmas_kg.service.history import save_history

    case_dir = Path(args.case_dir)
    store = KnowledgeStore()
    try:
        load_case(store, case_dir)
    except InvalidInput as exc:
        print(exc, file=sys.stderr)
        return 1
    case = replace(read_case(store), name=case_dir.resolve().name)
    limit = args.time_limit or case.orders.optimization.time_limit_s
    live = sys.stderr.isatty()
    progress = None if args.quiet else (_live_progress_line if live else _ProgressLog())
    schedule = plan(
        case,
        time_limit_s=limit,
        threads=args.threads,
        progress=progress,
        objective=args.objective,
    )
    if progress is not None and live:
        print(file=sys.stderr)
    store_schedule(store, schedule)
    stored = read_schedule(store)
    assert stored is not None
    if args.output:
        stored.write(Path(args.output))
    if args.history:
        folder = save_history(Path(args.history), case, PlanningProblem.from_case(case), stored)
        print(f"history: {folder}")
    print(summary(stored))
    if not args.quiet:
        for line in filter(None, [objective_line(stored), *order_lines(stored)]):
            print(line)
    if schedule.status == "infeasible":
        for reason in schedule.extra.get("reasons", []):
            print(f"  {reason}", file=sys.stderr)
        return 1
    return 0
