"""Injecting a failure into a running (or not yet started) execution: the API's and the
operator's way in (the CLI arms its `--fail`s when it builds the switch mechanism holon)."""

from __future__ import annotations

from typing import Any

from lmas_kg.disruption.spec import FailureSpec, parse_when
from lmas_kg.disruption.switch import SwitchMechanism
from lmas_kg.planning.plan_graph import read_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution


def switch_mechanism(
    ex: Execution, schedule: Schedule | None = None, **options: Any
) -> SwitchMechanism:
    """The execution's switch mechanism holon, created on first use (`options`: those of
    `SwitchMechanism`, e.g. `replan_limit_s`, `charge_s`); `schedule` defaults to the plan
    in the plan graph."""
    smh: SwitchMechanism | None = ex.disruptions
    if smh is None:
        if schedule is None:
            schedule = read_schedule(ex.store)
            if schedule is None:
                raise ValueError("nothing is planned: no schedule in the plan graph")
        smh = SwitchMechanism(ex, schedule, **options)
    return smh


def inject_failure(
    ex: Execution,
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
        now = ex.clock.now
        at_s = now if at_s is None else max(at_s, now)
    spec = FailureSpec(unit, at_s, operation, strategy.upper())
    switch_mechanism(ex, **options).add(spec)
    return spec
