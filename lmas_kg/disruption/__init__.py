"""Disruptions (UC2, thesis 5.2.5.5 and 7.2.4-7.2.7): failure injection (`spec.py`,
`inject.py`) and the switch mechanism holon (`switch.py`) with its decision (`decision.py`)
and strategies LOCAL_FIX (`local_fix.py`) and REORGANIZATION (`reorganization.py`)."""

from __future__ import annotations

from lmas_kg.disruption.inject import inject_failure, switch_mechanism
from lmas_kg.disruption.run import Decision
from lmas_kg.disruption.spec import (
    STRATEGIES,
    FailureSpec,
    FailureSpecError,
    parse_failure,
    parse_when,
)
from lmas_kg.disruption.switch import SwitchMechanism

__all__ = [
    "STRATEGIES",
    "Decision",
    "FailureSpec",
    "FailureSpecError",
    "SwitchMechanism",
    "inject_failure",
    "parse_failure",
    "parse_when",
    "switch_mechanism",
]
