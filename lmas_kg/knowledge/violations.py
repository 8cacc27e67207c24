"""What is wrong with an input, said so that a production planner can fix it.

A `Violation` names the file, where in it (a JSON pointer such as
`/2/capabilities/0/operation_type`, a line and column for unparseable JSON, or `/` for
the whole file), the rule broken (a short, stable id such as `precedence-acyclic`) and
a sentence. `InvalidInput` carries every violation of a rejected case or order at once.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True, order=True)
class Violation:
    file: str
    location: str
    rule: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}  {self.location}  [{self.rule}]  {self.message}"


class InvalidInput(Exception):
    """A case or an order was rejected; nothing was stored. `violations` says why."""

    def __init__(self, violations: Iterable[Violation]) -> None:
        self.violations: list[Violation] = list(violations)
        super().__init__(str(self))

    def __str__(self) -> str:
        n = len(self.violations)
        head = f"the input was rejected with {n} violation{'s' if n != 1 else ''}:"
        return "\n".join([head, *(f"  {v}" for v in self.violations)])


def pointer(*tokens: str | int) -> str:
    """A JSON pointer (RFC 6901) from its reference tokens: `pointer(2, "id")` -> `/2/id`."""
    if not tokens:
        return "/"
    return "".join("/" + str(t).replace("~", "~0").replace("/", "~1") for t in tokens)
