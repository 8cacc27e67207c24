"""What a failure injection says: which unit, when, and the strategy asked for.

Text form (the CLI's `--fail`, repeatable): `UNIT@OPERATION[:STRATEGY]` (at the end of that
operation), `UNIT@t=SECONDS[:STRATEGY]` (at a simulated time) or `UNIT@now[:STRATEGY]`;
STRATEGY is LOCAL_FIX, REORGANIZATION or AUTO (default AUTO).
"""

from __future__ import annotations

from dataclasses import dataclass

STRATEGIES = ("LOCAL_FIX", "REORGANIZATION", "AUTO")
_ALIASES = {"LF": "LOCAL_FIX", "RO": "REORGANIZATION", "REORG": "REORGANIZATION"}


class FailureSpecError(ValueError):
    """A failure injection cannot be read."""


@dataclass(frozen=True)
class FailureSpec:
    unit: str
    at_s: float | None = None  # a simulated time
    operation: str | None = None  # at the end of this operation
    strategy: str = "AUTO"

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise FailureSpecError(
                f"unknown strategy {self.strategy!r} (one of {', '.join(STRATEGIES)})"
            )
        if self.at_s is not None and self.operation is not None:
            raise FailureSpecError("a failure is at a time or at the end of an operation")

    @property
    def when(self) -> str:
        if self.operation is not None:
            return f"end of {self.operation}"
        return "now" if self.at_s is None else f"t={self.at_s:g} s"

    def text(self) -> str:
        at = self.operation or ("now" if self.at_s is None else f"t={self.at_s:g}")
        return f"{self.unit}@{at}:{self.strategy}"


def parse_failure(text: str) -> FailureSpec:
    """`rt1_2@AH-0-OP-A_1_9:LOCAL_FIX`, `rt1_2@t=13375.5:AUTO`, `rt1_2@now`."""
    unit, sep, rest = text.strip().partition("@")
    if not sep or not unit or not rest:
        raise FailureSpecError(f"cannot read failure {text!r} (UNIT@OPERATION:STRATEGY)")
    where, _, strategy = rest.partition(":")
    strategy = strategy.strip().upper() or "AUTO"
    strategy = _ALIASES.get(strategy, strategy)
    where = where.strip()
    if where.lower() == "now":
        return FailureSpec(unit, None, None, strategy)
    if where.lower().startswith("t="):
        try:
            at = float(where[2:])
        except ValueError:
            raise FailureSpecError(f"not a time in failure {text!r}") from None
        if at < 0:
            raise FailureSpecError(f"negative time in failure {text!r}")
        return FailureSpec(unit, at, None, strategy)
    return FailureSpec(unit, None, where, strategy)
