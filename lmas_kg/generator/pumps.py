"""The pump catalogue: the nine pump types of the thesis (section 7.2.1, appendices A-C).

The data ships inside the package (`lmas_kg/data/pumps.json`, the thesis's pump families):
operation types with their base times, and the precedence edges of each type.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources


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
