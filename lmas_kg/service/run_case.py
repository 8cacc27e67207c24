"""Run a case (the use case behind `lmas run`): load and validate it, plan it, execute the
plan with the holons and the simulation, and write the outputs (execution.json,
schedule.json, gantt.png, gantt.html; floor.html with the animation). Orders may arrive
during the run (`OrderArrival`): each is planned live from the state (`live_replan.py`)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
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


@dataclass(frozen=True)
class OrderArrival:
    """A customer_order.json content arriving at simulated time `at_s` (`lmas run --order`)."""

    source: str  # the file it was read from, for messages
    content: Any
    at_s: float


def parse_order_arrival(text: str) -> OrderArrival:
    """`FILE@t=SECONDS` read (the file parsed); `RunError` naming the file and the field."""
    name, sep, when = text.rpartition("@")
    if not sep or not name:
        raise RunError(f"--order {text}: expected FILE@t=SECONDS")
    seconds = when[2:] if when.startswith("t=") else None
    try:
        at_s = float(seconds) if seconds is not None else math.nan
    except ValueError:
        at_s = math.nan
    if not (math.isfinite(at_s) and at_s >= 0):
        raise RunError(f"--order {text}: the time is t=SECONDS with SECONDS >= 0, not {when!r}")
    path = Path(name)
    try:
        content = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RunError(f"{name}: cannot be read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise RunError(f"{name}: not JSON ({exc.msg}, line {exc.lineno})") from None
    return OrderArrival(name, content, at_s)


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
    orders: Iterable[OrderArrival] = (),
    live: dict[str, Any] | None = None,
) -> ExecutionRecord:
    """Execute `schedule` for the case in the store's knowledge graph; the plan graph is
    replaced by the schedule first. `failures` (`lmas_kg.disruption.FailureSpec`s) are
    injected and handled by the switch mechanism holon (`disruption`: its options).
    `orders` arrive during the run and are planned live (`live`: `mode` replan or
    append, `time_limit_s`, `threads`, `charge_s` or `charge_factor`, as `replan_now`
    takes them); the record's `extra.live_replans` says how each went."""
    model = NoiseModel.parse(noise, seed) if isinstance(noise, str) or noise is None else noise
    store_schedule(store, schedule)
    ex = Execution(store, case, noise=model, speed=speed)
    smh = None
    if failures:
        from lmas_kg.disruption import SwitchMechanism

        smh = SwitchMechanism(ex, schedule, list(failures), **(disruption or {}))
    replans = _orders_arriving(ex, store, sorted(orders, key=lambda o: o.at_s), live or {})
    ex.run()
    if smh is not None:
        from lmas_kg.disruption.record import build_disruption_record

        record = build_disruption_record(ex, smh)
    else:
        from lmas_kg.service.live_replan import in_force

        record = build_record(ex, in_force(ex).schedule if replans else schedule)
    if replans:
        record.extra["live_replans"] = replans
    return record


def _orders_arriving(
    ex: Execution, store: KnowledgeStore, arrivals: list[OrderArrival], live: dict[str, Any]
) -> list[dict[str, Any]]:
    """Run up to each arrival time, add its orders to the graph and plan them live (the
    orders arriving at one time together, once)."""
    from lmas_kg.knowledge.loading import read_case, submit_orders
    from lmas_kg.knowledge.violations import InvalidInput
    from lmas_kg.service.live_replan import REPLAN, replan_now

    options: dict[str, Any] = {"mode": REPLAN, "time_limit_s": 10.0, "threads": 2} | live
    replans: list[dict[str, Any]] = []
    for at_s, group in itertools.groupby(arrivals, key=lambda o: o.at_s):
        ex.set_time(at_s)
        ids: list[str] = []
        for arrival in group:
            try:
                created = submit_orders(store, arrival.content)
            except InvalidInput as exc:
                first = exc.violations[0]
                raise RunError(f"{arrival.source}: {first.location}: {first.message}") from None
            ids += sorted({a.order for a in created})
        case = dataclasses.replace(read_case(store), name=ex.case.name)
        outcome = replan_now(ex, case, **options)
        if outcome.plan is None:
            raise RunError(f"orders {', '.join(ids)} at t={at_s:g}: no plan ({outcome.raw.status})")
        replans.append({"at_s": at_s, "orders": ids} | outcome.to_json())
    return replans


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
    orders: Iterable[OrderArrival] = (),
    live: dict[str, Any] | None = None,
) -> ExecutionRecord:
    """Load, validate, plan (unless `schedule` is given), simulate and report; `failures`,
    `disruption`, `orders` and `live` as in `run_schedule`; `animation` as in
    `write_outputs`."""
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
        store, case, schedule, noise=noise, seed=seed, failures=failures,
        disruption=disruption, orders=orders, live={"threads": threads} | (live or {}),
    )  # fmt: skip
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
