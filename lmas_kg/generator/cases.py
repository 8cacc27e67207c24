"""The 18 benchmark cases: thesis tables 13 (l1-l9) and 14 (h1-h9).

h8 and h9 are this project's completion of table 14 (the thesis found no schedule for
them within 166 h): its product mix with the tuples of l8 and l9.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from lmas_kg.generator.params import GeneratorError, GeneratorParams, Products


@dataclass(frozen=True)
class BenchmarkCase:
    id: str
    products: Products
    tuple: tuple[int, int, int]
    operations: int
    """Operation instances the order creates (the thesis's table 13/14 row label)."""

    def params(self, **overrides: Any) -> GeneratorParams:
        s, k, l_ = self.tuple
        base = GeneratorParams(
            station_types=s, max_ops_per_station=k, max_stations=l_, products=self.products
        )
        return dataclasses.replace(base, **overrides) if overrides else base


_A1_LOW: Products = (("PUMP_TYPE_A_1", 2),)
_A1_HIGH: Products = (("PUMP_TYPE_A_1", 4),)
_C_LOW: Products = (("PUMP_TYPE_C_1", 1), ("PUMP_TYPE_C_2", 1), ("PUMP_TYPE_C_3", 1))
_C_HIGH: Products = (("PUMP_TYPE_C_1", 1), ("PUMP_TYPE_C_2", 2), ("PUMP_TYPE_C_3", 2))
_MIX_LOW: Products = (("PUMP_TYPE_A_3", 1), ("PUMP_TYPE_B_2", 1), ("PUMP_TYPE_C_1", 1))
_MIX_HIGH: Products = (("PUMP_TYPE_A_3", 2), ("PUMP_TYPE_B_2", 3), ("PUMP_TYPE_C_1", 1))

_Row = tuple[Products, Products, int, int, tuple[tuple[int, int, int], ...]]
_ROWS: tuple[_Row, ...] = (
    # (products low, products high, operations low, operations high, three tuples)
    (_A1_LOW, _A1_HIGH, 32, 64, ((16, 6, 4), (16, 12, 6), (8, 12, 8))),
    (_C_LOW, _C_HIGH, 45, 75, ((8, 11, 4), (16, 41, 6), (32, 41, 8))),
    (_MIX_LOW, _MIX_HIGH, 51, 107, ((8, 12, 4), (16, 47, 6), (32, 47, 8))),
)


def _build() -> dict[str, BenchmarkCase]:
    out: dict[str, BenchmarkCase] = {}
    for prefix, which in (("l", 0), ("h", 1)):
        n = 0
        for row in _ROWS:
            low, high, ops_low, ops_high, tuples = row
            products, ops = (low, ops_low) if which == 0 else (high, ops_high)
            for tup in tuples:
                n += 1
                out[f"{prefix}{n}"] = BenchmarkCase(f"{prefix}{n}", products, tup, ops)
    return out


CASES: dict[str, BenchmarkCase] = _build()
"""Case id -> definition, in the order l1 ... l9, h1 ... h9."""

CASE_IDS: tuple[str, ...] = tuple(CASES)


def benchmark_case(case_id: str) -> BenchmarkCase:
    try:
        return CASES[case_id]
    except KeyError:
        raise GeneratorError(
            f"unknown case id {case_id!r} (known: {', '.join(CASE_IDS)})"
        ) from None
