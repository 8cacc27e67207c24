"""Run a case (the use case behind `lmas run`): load and validate it, plan it, execute the
plan with the holons and the simulation, and write the outputs (execution.json,
schedule.json, gantt.png, gantt.html; floor.html with the animation)."""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from lmas_kg.disruption.spec import FailureSpec
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.noise import NoiseModel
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
    failures: Iterable[FailureSpec] = (),
    disruption: dict[str, Any] | None = None,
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
    failures: Iterable[FailureSpec] = (),
    disruption: dict[str, Any] | None = None,
    animation: bool = False,
) -> ExecutionRecord:
    """Load, validate, plan (unless `schedule` is given), simulate and report; `failures`
    and `disruption` as in `run_schedule`; `animation` as in `write_outputs`."""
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
        write_outputs(record, Path(out_dir), case=case, animation=animation)
    return record


def write_outputs(
    record: ExecutionRecord, out: Path, *, case: Case | None = None, animation: bool = False
) -> list[Path]:
    """The run's files in `out`; floor.html too (the floor replayed) when `case` is given
    and `animation` is set or the case's `optimization.animation` is true."""
    from lmas_kg.reporting.gantt import gantt_png
    from lmas_kg.reporting.html import gantt_html

    out.mkdir(parents=True, exist_ok=True)
    record.schedule.write(out / "schedule.json")
    written = [
        record.write(out / "execution.json"),
        out / "schedule.json",
        gantt_png(record.schedule, out / "gantt.png", executed=record.executed),
        gantt_html(record.schedule, out / "gantt.html", executed=record.executed),
    ]
    if case is not None and (animation or case.orders.optimization.animation):
        from lmas_kg.reporting.floor import record_floor_model
        from lmas_kg.reporting.floor_page import floor_html

        model = record_floor_model(case, record.to_json())
        written.append(floor_html(model, out / "floor.html"))
    return written
