"""Run a case (the use case behind `lmas run`): load and validate it, plan it, execute the
plan with the holons and the simulation, and write the outputs (execution.json,
schedule.json, gantt.png, gantt.html; floor.html with the animation). Orders may arrive
during the run (`OrderArrival`), and so may equipment changes (`UnitArrival`, a unit added;
`MaintenanceWindow`, a unit out for a window): each is planned live from the state
(`live_replan.py`)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lmas_kg.disruption.spec import FailureSpec
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution, WorldFactory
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


@dataclass(frozen=True)
class UnitArrival:
    """An assembly_equipment.json entry (one unit) added at simulated time `at_s`
    (`lmas run --add-unit`)."""

    source: str
    content: Any
    at_s: float


@dataclass(frozen=True)
class MaintenanceWindow:
    """Unit `unit` out for maintenance from `from_s` until `until_s` (`lmas run
    --maintenance`): taken out by a re-plan at `from_s`, given work again by one at `until_s`."""

    unit: str
    from_s: float
    until_s: float


@dataclass(frozen=True)
class OrderCancel:
    """Order `order` cancelled at simulated time `at_s` (`lmas run --cancel`)."""

    order: str
    at_s: float


def parse_order_cancel(text: str) -> OrderCancel:
    """`ORDER@t=SECONDS`; `RunError` naming the argument."""
    order, at_s = _file_at("--cancel", text, what="ORDER")
    return OrderCancel(order, at_s)


def parse_order_arrival(text: str) -> OrderArrival:
    """`FILE@t=SECONDS` read (the file parsed); `RunError` naming the file and the field."""
    name, at_s = _file_at("--order", text)
    return OrderArrival(name, _read_json(name), at_s)


def parse_unit_arrival(text: str) -> UnitArrival:
    """`FILE@t=SECONDS`, FILE holding one assembly_equipment.json entry; `RunError` naming
    the file and the field."""
    name, at_s = _file_at("--add-unit", text)
    return UnitArrival(name, _read_json(name), at_s)


def parse_maintenance(text: str) -> MaintenanceWindow:
    """`UNIT@FROM-UNTIL` (simulated seconds, FROM < UNTIL); `RunError` saying what is wrong."""
    unit, sep, window = text.rpartition("@")
    start, dash, until = window.partition("-")
    if not sep or not unit or not dash:
        raise RunError(f"--maintenance {text}: expected UNIT@FROM-UNTIL (seconds)")
    from_s, until_s = _seconds(start), _seconds(until)
    if not (from_s >= 0 and until_s > from_s):
        raise RunError(
            f"--maintenance {text}: FROM and UNTIL are seconds with 0 <= FROM < UNTIL, "
            f"not {window!r}"
        )
    return MaintenanceWindow(unit, from_s, until_s)


def _seconds(text: str) -> float:
    """`text` as finite seconds, NaN when it is not."""
    try:
        x = float(text)
    except ValueError:
        return math.nan
    return x if math.isfinite(x) else math.nan


def _file_at(flag: str, text: str, what: str = "FILE") -> tuple[str, float]:
    """`FILE@t=SECONDS` (`what`@t=SECONDS) split; `RunError` naming the flag when it is not."""
    name, sep, when = text.rpartition("@")
    if not sep or not name:
        raise RunError(f"{flag} {text}: expected {what}@t=SECONDS")
    at_s = _seconds(when[2:]) if when.startswith("t=") else math.nan
    if not at_s >= 0:
        raise RunError(f"{flag} {text}: the time is t=SECONDS with SECONDS >= 0, not {when!r}")
    return name, at_s


def _read_json(name: str) -> Any:
    try:
        return json.loads(Path(name).read_text(encoding="utf-8"))
    except OSError as exc:
        raise RunError(f"{name}: cannot be read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise RunError(f"{name}: not JSON ({exc.msg}, line {exc.lineno})") from None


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
    units: Iterable[UnitArrival] = (),
    maintenance: Iterable[MaintenanceWindow] = (),
    cancels: Iterable[OrderCancel] = (),
    devices: Callable[[Schedule], WorldFactory] | None = None,
) -> ExecutionRecord:
    """Execute `schedule` for the case in the store's knowledge graph; the plan graph is
    replaced by the schedule first. `failures` (`lmas_kg.disruption.FailureSpec`s) are
    injected and handled by the switch mechanism holon (`disruption`: its options).
    `orders` arrive during the run and are planned live (`live`: `mode` replan or
    append, `time_limit_s`, `threads`, `charge_s` or `charge_factor`, as `replan_now`
    takes them), and so are the equipment changes: `units` added, units out for
    `maintenance` (a re-plan at each end of the window), and the orders cancelled
    (`cancels`, after the other changes at their time); the record's
    `extra.live_replans` says how each went. `devices` builds the physical side for the
    schedule instead of the simulation (e.g. the VDA 5050 fleet, lmas_kg.devices)."""
    model = NoiseModel.parse(noise, seed) if isinstance(noise, str) or noise is None else noise
    store_schedule(store, schedule)
    world = None if devices is None else devices(schedule)
    ex = Execution(store, case, noise=model, speed=speed, world=world)
    smh = None
    if failures or devices is not None:  # a device may report a failure itself
        from lmas_kg.disruption import SwitchMechanism

        smh = SwitchMechanism(ex, schedule, list(failures), **(disruption or {}))
    changes = _timeline(orders, units, maintenance, cancels)
    replans = _changes_during_run(ex, store, changes, live or {})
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


#: one change during a run: (simulated time, what: "order" | "unit" | "out" | "back" |
#: "cancel", input)
Change = tuple[float, str, Any]


def _timeline(
    orders: Iterable[OrderArrival],
    units: Iterable[UnitArrival],
    maintenance: Iterable[MaintenanceWindow],
    cancels: Iterable[OrderCancel] = (),
) -> list[Change]:
    """Every change of a run in time order (orders first at one time, as given)."""
    changes: list[Change] = [(o.at_s, "order", o) for o in orders]
    changes += [(u.at_s, "unit", u) for u in units]
    for w in maintenance:
        changes += [(w.from_s, "out", w), (w.until_s, "back", w)]
    changes += [(c.at_s, "cancel", c) for c in cancels]
    rank = {"order": 0, "unit": 1, "out": 2, "back": 3, "cancel": 4}
    return sorted(changes, key=lambda c: (c[0], rank[c[1]]))


def _changes_during_run(
    ex: Execution, store: KnowledgeStore, changes: list[Change], live: dict[str, Any]
) -> list[dict[str, Any]]:
    """Run up to each change's time, make it in the graph (orders added, a unit added, a
    maintenance window recorded) and plan live from the state (the changes at one time
    together, once)."""
    from lmas_kg.knowledge.loading import read_case
    from lmas_kg.service.live_replan import REPLAN, replan_now

    options: dict[str, Any] = {"mode": REPLAN, "time_limit_s": 10.0, "threads": 2} | live
    replans: list[dict[str, Any]] = []
    for at_s, group in itertools.groupby(changes, key=lambda c: c[0]):
        ex.set_time(at_s)
        ids: list[str] = []
        equipment: list[str] = []
        cancels: list[OrderCancel] = []
        for _, what, change in group:
            if what == "order":
                ids += _add_orders(store, change)
            elif what == "cancel":
                cancels.append(change)
            else:
                equipment.append(_change_equipment(ex, store, what, change))
        replans += [_cancel(ex, store, c, options) for c in cancels]
        if not ids and not equipment:
            continue
        case = dataclasses.replace(read_case(store), name=ex.case.name)
        # an equipment change re-optimises the plan in force (insert/append would keep it,
        # work of a unit gone to maintenance included)
        forced: dict[str, Any] = {"mode": REPLAN} if equipment else {}
        outcome = replan_now(ex, case, **(options | forced))
        if outcome.plan is None:
            what = ", ".join(ids + equipment)
            reasons = "; ".join(outcome.raw.extra.get("reasons") or [])
            raise RunError(
                f"{what} at t={at_s:g}: no plan ({outcome.raw.status})"
                + (f": {reasons}" if reasons else "")
            )
        replans.append({"at_s": at_s, "orders": ids, "equipment": equipment} | outcome.to_json())
    return replans


def _cancel(
    ex: Execution, store: KnowledgeStore, cancel: OrderCancel, options: dict[str, Any]
) -> dict[str, Any]:
    """Cancel an order now (`order_changes.py`, by "cli"); its `live_replans` entry."""
    from lmas_kg.service.errors import ServiceError
    from lmas_kg.service.live_replan import replan_now
    from lmas_kg.service.order_changes import CANCEL_MODE, CLI, cancel_while_standing

    planning: dict[str, Any] = options | {"mode": CANCEL_MODE}
    try:
        done, outcome = cancel_while_standing(
            ex, store, cancel.order, CLI, lambda case: replan_now(ex, case, **planning)
        )
    except ServiceError as exc:
        raise RunError(f"--cancel {cancel.order}@t={cancel.at_s:g}: {exc.message}") from None
    entry = {"at_s": cancel.at_s, "cancel": cancel.order, "removed": list(done.removed),
             "kept": list(done.kept), "orders": [], "equipment": []}  # fmt: skip
    return entry | (outcome or {})


def _add_orders(store: KnowledgeStore, arrival: OrderArrival) -> list[str]:
    """The orders of `arrival` added to the graph; their ids."""
    from lmas_kg.knowledge.loading import submit_orders
    from lmas_kg.knowledge.violations import InvalidInput

    try:
        created = submit_orders(store, arrival.content)
    except InvalidInput as exc:
        first = exc.violations[0]
        raise RunError(f"{arrival.source}: {first.location}: {first.message}") from None
    return sorted({a.order for a in created})


def _change_equipment(ex: Execution, store: KnowledgeStore, what: str, change: Any) -> str:
    """Make one equipment change in the graph (recorded as an event); its description."""
    from lmas_kg.knowledge.loading import add_equipment_unit
    from lmas_kg.knowledge.violations import InvalidInput
    from lmas_kg.service.equipment_changes import ADDED, MAINTENANCE, Window, record_change

    if what == "unit":
        try:
            _, unit = add_equipment_unit(store, change.content)
        except InvalidInput as exc:
            first = exc.violations[0]
            raise RunError(f"{change.source}: {first.location}: {first.message}") from None
        record_change(store, ADDED, unit.id, ex.now, requested_by="cli", cause="--add-unit")
        return f"{unit.id} added"
    if what == "out":
        if all(u.id != change.unit for u in ex.case.equipment):
            raise RunError(f"--maintenance {change.unit}: there is no unit {change.unit!r}")
        window = Window(change.from_s, change.until_s)
        record_change(
            store, MAINTENANCE, change.unit, ex.now,
            requested_by="cli", cause="--maintenance", window=window,
        )  # fmt: skip
        return f"{change.unit} out until {change.until_s:g} s"
    return f"{change.unit} back"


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
    units: Iterable[UnitArrival] = (),
    maintenance: Iterable[MaintenanceWindow] = (),
    cancels: Iterable[OrderCancel] = (),
    speed: float | None = None,
    devices: Callable[[Schedule], WorldFactory] | None = None,
) -> ExecutionRecord:
    """Load, validate, plan (unless `schedule` is given), simulate and report; `failures`,
    `disruption`, `orders`, `live`, `units`, `maintenance` and `cancels` as in `run_schedule`;
    `animation` as in `write_outputs`; `speed` and `devices` as in `run_schedule`."""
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
        units=units, maintenance=maintenance, cancels=cancels, speed=speed, devices=devices,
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
