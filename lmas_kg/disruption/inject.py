"""Injecting a failure into a running (or not yet started) execution: the API's and the
operator's way in (the CLI arms its `--fail`s when it builds the switch mechanism holon)."""

from __future__ import annotations

from typing import Any

from lmas_kg.disruption.spec import FailureSpec, parse_when
from lmas_kg.disruption.switch import SwitchMechanism
from lmas_kg.planning.plan_graph import read_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution


def execution_of(engine_or_run: Any) -> Execution:
    """The execution itself, or the one an object holds as `execution`, `ex` or `engine`
    (e.g. the service's live simulation)."""
    if isinstance(engine_or_run, Execution):
        return engine_or_run
    for name in ("execution", "ex", "engine"):
        inner = getattr(engine_or_run, name, None)
        if isinstance(inner, Execution):
            return inner
    raise TypeError(f"no execution in {engine_or_run!r}")


def switch_mechanism(
    engine_or_run: Any, schedule: Schedule | None = None, **options: Any
) -> SwitchMechanism:
    """The execution's switch mechanism holon, created on first use (`options`: those of
    `SwitchMechanism`, e.g. `replan_limit_s`, `charge_s`); `schedule` defaults to the plan
    in the plan graph."""
    ex = execution_of(engine_or_run)
    smh: SwitchMechanism | None = ex.disruptions
    if smh is None:
        if schedule is None:
            schedule = read_schedule(ex.store)
            if schedule is None:
                raise ValueError("nothing is planned: no schedule in the plan graph")
        smh = SwitchMechanism(ex, schedule, **options)
    return smh


def inject_failure(
    engine_or_run: Any,
    unit: str,
    at: float | str | None = None,
    strategy: str = "AUTO",
    **options: Any,
) -> FailureSpec:
    """Fail equipment unit `unit` of a running (or not yet started) execution.

    `at` (read by `parse_when`): None or "now", a simulated time in seconds (a number or
    "t=SECONDS"; never before now, so that a replay puts it at the same place), or the id
    of an operation (at its end); `strategy`: LOCAL_FIX, REORGANIZATION or AUTO. The
    operation running on the unit's station then finishes first (SA21). Returns the armed
    failure.
    """
    at_s, operation = parse_when(at)
    if operation is None:
        now = execution_of(engine_or_run).clock.now
        at_s = now if at_s is None else max(at_s, now)
    spec = FailureSpec(unit, at_s, operation, strategy.upper())
    switch_mechanism(engine_or_run, **options).add(spec)
    return spec
