"""Disruptions (UC2, thesis 5.2.5.5 and 7.2.4-7.2.7): failure injection and the switch
mechanism holon's strategies LOCAL_FIX, REORGANIZATION and AUTO (`switch.py`)."""

from __future__ import annotations

from lmas_kg.disruption.spec import STRATEGIES, FailureSpec, FailureSpecError, parse_failure
from lmas_kg.disruption.switch import Decision, SwitchMechanism

__all__ = [
    "STRATEGIES",
    "Decision",
    "FailureSpec",
    "FailureSpecError",
    "SwitchMechanism",
    "inject_failure",
    "parse_failure",
    "switch_mechanism",
]


def _execution(engine_or_run):
    for name in ("execution", "ex", "engine"):
        inner = getattr(engine_or_run, name, None)
        if inner is not None and hasattr(inner, "build_hooks"):
            return inner
    return engine_or_run


def switch_mechanism(engine_or_run, schedule=None, **options) -> SwitchMechanism:
    """The execution's switch mechanism holon, created on first use (`options`: those of
    `SwitchMechanism`, e.g. `replan_limit_s`, `charge_s`); `schedule` defaults to the plan
    in the plan graph."""
    ex = _execution(engine_or_run)
    smh = getattr(ex, "disruptions", None)
    if smh is None:
        if schedule is None:
            from lmas_kg.planning.plan_graph import read_schedule

            schedule = read_schedule(ex.store)
            if schedule is None:
                raise ValueError("nothing is planned: no schedule in the plan graph")
        smh = SwitchMechanism(ex, schedule, **options)
    return smh


def inject_failure(
    engine_or_run, unit: str, at: float | str | None = None, strategy: str = "AUTO", **options
) -> FailureSpec:
    """Fail equipment unit `unit` of a running (or not yet started) execution.

    `at`: None (now), a simulated time in seconds, or the id of an operation (at its end);
    `strategy`: LOCAL_FIX, REORGANIZATION or AUTO. The operation running on the unit's
    station then finishes first (SA21). Returns the armed failure.
    """
    strategy = strategy.upper()
    if isinstance(at, str) and at.lower().startswith("t="):
        at = float(at[2:])
    if isinstance(at, str) and at.lower() == "now":
        at = None
    if isinstance(at, str):
        spec = FailureSpec(unit, None, at, strategy)
    else:
        ex = _execution(engine_or_run)
        when = ex.clock.now if at is None else max(float(at), ex.clock.now)  # replayable
        spec = FailureSpec(unit, when, None, strategy)
    switch_mechanism(engine_or_run, **options).add(spec)
    return spec
