"""What a failure injection says: which unit, when, and the strategy asked for.

Text form (the CLI's `--fail`, repeatable): `UNIT@OPERATION[:STRATEGY]` (at the end of that
operation), `UNIT@t=SECONDS[:STRATEGY]` (at a simulated time) or `UNIT@now[:STRATEGY]`;
STRATEGY is LOCAL_FIX, REORGANIZATION or AUTO (default AUTO).
"""

from __future__ import annotations

from dataclasses import dataclass

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.schedule import Schedule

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


def parse_strategy(text: str | None) -> str:
    """A strategy's name as written by a person: any case, `LF`, `RO` or `REORG` for short,
    AUTO when none is given. Not checked here: `FailureSpec` refuses an unknown one."""
    name = (text or "").strip().upper() or "AUTO"
    return _ALIASES.get(name, name)


def parse_when(at: float | str | None) -> tuple[float | None, str | None]:
    """When a failure happens, as (simulated time, operation): `None` or "now" is
    (None, None), a number or "t=SECONDS" is (that time, None), any other text is the id of
    the operation at whose end it happens. The one reader of a failure's time, for the CLI,
    the API and `inject_failure`; `FailureSpecError` for a time that is not one."""
    if at is None:
        return None, None
    if isinstance(at, str):
        where = at.strip()
        if where.lower() in ("", "now"):
            return None, None
        if not where.lower().startswith("t="):
            return None, where
        try:
            at = float(where[2:])
        except ValueError:
            raise FailureSpecError(f"{where!r} is not a time (t=SECONDS)") from None
    seconds = float(at)
    if not 0 <= seconds < float("inf"):
        raise FailureSpecError(f"{at!r} is not a time from 0 on (t=SECONDS)")
    return seconds, None


def parse_failure(text: str) -> FailureSpec:
    """`rt1_2@AH-0-OP-A_1_9:LOCAL_FIX`, `rt1_2@t=13375.5:AUTO`, `rt1_2@now`."""
    unit, sep, rest = text.strip().partition("@")
    if not sep or not unit or not rest:
        raise FailureSpecError(f"cannot read failure {text!r} (UNIT@OPERATION:STRATEGY)")
    where, _, strategy = rest.partition(":")
    if not where.strip():
        raise FailureSpecError(f"cannot read failure {text!r} (UNIT@OPERATION:STRATEGY)")
    strategy = parse_strategy(strategy)
    try:
        at_s, operation = parse_when(where)
    except FailureSpecError as exc:
        raise FailureSpecError(f"in failure {text!r}: {exc}") from None
    return FailureSpec(unit, at_s, operation, strategy)


def unit_problem(case: Case, unit_id: str) -> tuple[str, str, str] | None:
    """Why unit `unit_id` cannot fail in this case, as (where, rule, message), or None: it
    must be an equipment unit of the case, and not a transporter (failures are those of
    station equipment, thesis UC2; a transporter failing is not modelled)."""
    units = {u.id: u for u in case.equipment}
    unit = units.get(unit_id)
    if unit is None:
        known = ", ".join(units)
        return "/unit", "unit-known", f"There is no equipment unit {unit_id!r} ({known})."
    kind = next((t for t in case.equipment_types if t.id == unit.equipment_type), None)
    if kind is not None and kind.is_transporter:
        return (
            "/unit",
            "unit-kind",
            f"{unit_id} is a transporter: failures are injected on station equipment "
            "(robots, fixtures, tools, spares); transporter failures are not modelled.",
        )
    return None


def check_failure(case: Case, schedule: Schedule, spec: FailureSpec) -> None:
    """`FailureSpecError` unless `spec` names a unit that can fail (`unit_problem`) and, if
    at the end of an operation, a planned one."""
    problem = unit_problem(case, spec.unit)
    if problem is not None:
        raise FailureSpecError(problem[2])
    if spec.operation is not None and spec.operation not in {o.id for o in schedule.operations}:
        raise FailureSpecError(f"No planned operation {spec.operation!r}.")
