"""`lmas run CASE_DIR`: load and validate a case, plan it, execute the plan with the holons
and the simulation, and report (execution.json, schedule.json, gantt.png, gantt.html)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.noise import NoiseError, NoiseModel
from lmas_kg.simulation.record import ExecutionRecord, build_record


class RunError(RuntimeError):
    """The case cannot be run (invalid input, no schedule)."""


def run_schedule(
    store: KnowledgeStore,
    case: Case,
    schedule: Schedule,
    *,
    noise: str | NoiseModel | None = None,
    seed: int = 0,
    speed: float | None = None,
    failures=(),
    disruption: dict | None = None,
) -> ExecutionRecord:
    """Execute `schedule` for the case in the store's knowledge graph; the plan graph is
    replaced by the schedule first. `failures` (`lmas_kg.disruption.FailureSpec`s) are
    injected and handled by the switch mechanism holon (`disruption`: its options)."""
    model = NoiseModel.parse(noise, seed) if isinstance(noise, str) or noise is None else noise
    store_schedule(store, schedule)
    ex = Execution(store, case, noise=model, speed=speed)
    if failures:
        from lmas_kg.disruption import SwitchMechanism
        from lmas_kg.disruption.record import build_disruption_record

        smh = SwitchMechanism(ex, schedule, list(failures), **(disruption or {}))
        ex.run()
        return build_disruption_record(ex, smh)
    ex.run()
    return build_record(ex, schedule)


def run_case(
    case_dir: Path | str,
    *,
    noise: str | None = None,
    seed: int = 0,
    time_limit_s: float = 10.0,
    threads: int = 2,
    out_dir: Path | str | None = None,
    schedule: Schedule | None = None,
    failures=(),
    disruption: dict | None = None,
) -> ExecutionRecord:
    """Load, validate, plan (unless `schedule` is given), simulate and report; `failures`
    and `disruption` as in `run_schedule`."""
    from lmas_kg.knowledge.loading import load_case
    from lmas_kg.knowledge.violations import InvalidInput

    case_dir = Path(case_dir)
    store = KnowledgeStore()
    try:
        case = load_case(store, case_dir)
    except InvalidInput as exc:
        raise RunError(str(exc)) from exc
    case = Case(**{**case.__dict__, "name": case_dir.name})
    plan_wall = 0.0
    if schedule is None:
        from lmas_kg.planning.scheduler import plan

        t0 = time.perf_counter()
        schedule = plan(case, time_limit_s=time_limit_s, threads=threads, seed=seed)
        plan_wall = time.perf_counter() - t0
        if not schedule.operations:
            raise RunError(f"{case_dir}: the planner found no schedule ({schedule.status})")
    record = run_schedule(
        store, case, schedule, noise=noise, seed=seed, failures=failures, disruption=disruption
    )
    record.extra["planning_wall_s"] = round(plan_wall, 3)
    if out_dir is not None:
        write_outputs(record, Path(out_dir))
    return record


def write_outputs(record: ExecutionRecord, out: Path) -> list[Path]:
    from lmas_kg.reporting.gantt import gantt_png
    from lmas_kg.reporting.html import gantt_html

    out.mkdir(parents=True, exist_ok=True)
    record.schedule.write(out / "schedule.json")
    return [
        record.write(out / "execution.json"),
        out / "schedule.json",
        gantt_png(record.schedule, out / "gantt.png", executed=record.executed),
        gantt_html(record.schedule, out / "gantt.html", executed=record.executed),
    ]


def report(record: ExecutionRecord) -> str:
    s = record.schedule
    x = record.extra

    def num(v: float | None, unit: str = " s") -> str:
        return "-" if v is None else f"{v:.1f}{unit}"

    gap = "-" if s.gap is None else f"{100 * s.gap:.2f} %"
    drift_pct = "-" if record.drift_pct is None else f"{record.drift_pct:.3f} %"
    lines = [
        f"case {record.case}: {s.status}, {len(s.stations)} stations, "
        f"{len(s.operations)} operations, {len(s.transports)} transports",
        f"  planned makespan  {num(s.makespan_s)}   lower bound {num(s.lower_bound_s)}   gap {gap}",
        f"  executed          {num(record.executed_completion_s)}   "
        f"drift {num(record.drift_s)} ({drift_pct})"
        + (f"   noise {x['noise']} seed {x['seed']}" if x.get("noise") else ""),
        f"  transitions       {record.transitions} (each one SPARQL update), "
        f"{x.get('sparql_queries', 0)} rule queries, {x.get('store_quads', 0)} quads in the store",
        f"  wall time         {record.wall_time_s:.3f} s execution"
        + (f", {x['planning_wall_s']:.1f} s planning" if x.get("planning_wall_s") else "")
        + f"   ({num(x.get('simulated_s_per_wall_s'), '')} simulated s per wall s)",
    ]
    for d in record.disruptions:
        if d.get("strategy") is None:
            continue
        pred = d.get("predicted") or {}
        shown = ", ".join(f"{k} {v:.1f} s" for k, v in pred.items() if v is not None)
        lines.append(
            f"  disruption        {d['unit']} at {d['at_s']:.1f} s ({d.get('station') or '-'}): "
            f"{d['strategy']} by {d['chosen_by']}, handled in {num(d['handling_duration_s'])}"
            + (f", replacement {d['replacement']}" if d.get("replacement") else "")
            + (f"; predicted {shown}" if shown else "")
            + (f"; {d['fallback']}" if d.get("fallback") else "")
        )
    return "\n".join(lines)


def run_command(args: argparse.Namespace) -> int:
    try:
        from lmas_kg.disruption import FailureSpecError, parse_failure

        failures = [parse_failure(f) for f in (getattr(args, "fail", None) or [])]
    except FailureSpecError as exc:
        print(f"lmas run: {exc}", file=sys.stderr)
        return 1
    disruption = {
        "replan_limit_s": getattr(args, "replan_limit", None) or args.time_limit,
        "threads": args.threads,
        "seed": args.seed,
        "charge_factor": getattr(args, "charge_factor", 1.0),
        "charge_s": getattr(args, "charge_s", None),
    }
    try:
        schedule = Schedule.read(Path(args.schedule)) if args.schedule else None
        record = run_case(
            args.case_dir,
            noise=args.noise,
            seed=args.seed,
            time_limit_s=args.time_limit,
            threads=args.threads,
            out_dir=None,
            schedule=schedule,
            failures=failures,
            disruption=disruption,
        )
    except (RunError, NoiseError, OSError, ValueError) as exc:
        print(f"lmas run: {exc}", file=sys.stderr)
        return 1
    out = Path(args.output) if args.output else Path(args.case_dir) / "run"
    written = write_outputs(record, out)
    print(report(record))
    print("  wrote " + ", ".join(str(p) for p in written))
    return 0
