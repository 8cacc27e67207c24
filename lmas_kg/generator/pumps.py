"""The pump catalogue: the nine pump types of the thesis (section 7.2.1, appendices A-C).

The data ships inside the package (`lmas_kg/data/pumps.json`, the thesis's pump families):
operation types with their base times, and the precedence edges of each type.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources


def copy_id(name: str, n: int) -> str:
    """The n-th distinct copy of a pump type or operation type: itself, then `<name>_COPY<n>`."""
    return name if n == 1 else f"{name}_COPY{n}"


@dataclass(frozen=True)
class PumpOperation:
    operation_type: str
    base_time_s: float


@dataclass(frozen=True)
class PumpType:
    id: str
    family: str
    variant: int
    operations: tuple[PumpOperation, ...]
    precedence: tuple[tuple[str, str], ...]

    @property
    def base_time_sum_s(self) -> float:
        return sum(op.base_time_s for op in self.operations)

    def distinct_copy(self, n: int) -> PumpType:
        """The n-th distinct copy (ids by `copy_id`): the same DAG and base times under
        new ids, so it shares no operation type with the pump type or its other variants."""
        if n == 1:
            return self
        rename = {op.operation_type: copy_id(op.operation_type, n) for op in self.operations}
        return PumpType(
            id=copy_id(self.id, n),
            family=self.family,
            variant=self.variant,
            operations=tuple(
                PumpOperation(rename[op.operation_type], op.base_time_s) for op in self.operations
            ),
            precedence=tuple((rename[a], rename[b]) for a, b in self.precedence),
        )


@cache
def catalogue() -> dict[str, PumpType]:
    """The pump types by id, in the file's order (`PUMP_TYPE_A_1` ... `PUMP_TYPE_C_3`)."""
    text = resources.files("lmas_kg").joinpath("data/pumps.json").read_text(encoding="utf-8")
    raw = json.loads(text)
    out: dict[str, PumpType] = {}
    for entry in raw["assembly_types"]:
        out[entry["assembly_type"]] = PumpType(
            id=entry["assembly_type"],
            family=entry["family"],
            variant=int(entry["variant"]),
            operations=tuple(
                PumpOperation(o["operation_type"], float(o["base_time_s"]))
                for o in entry["operations"]
            ),
            precedence=tuple((a, b) for a, b in entry["precedence"]),
        )
    return out


def pump_type(type_id: str) -> PumpType:
    """A pump type by its id; `KeyError` when unknown."""
    return catalogue()[type_id]
