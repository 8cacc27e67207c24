"""The generator's inputs: the tuple <S, K, L>, the ordered products, and every other knob.

Each field beyond the tuple and the products has a default; `docs/generator.md` says
why. `GeneratorParams.check` turns a bad value into a `GeneratorError` with one sentence.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from lmas_kg.generator.pumps import catalogue, copy_id

Products = tuple[tuple[str, int], ...]

NON_TRANSPORT_KINDS = ("agv", "robot", "fixture", "tool", "metrology")
"""The kinds a station-building equipment type may have (drawn for rt2, rt3, ...)."""

DEFAULT_SPEEDS: tuple[tuple[str, float], ...] = (
    ("agv", 1.0),
    ("robot", 0.8),
    ("fixture", 0.5),
    ("tool", 1.0),
    ("metrology", 0.8),
    ("transporter", 1.0),
)
"""Travel speed per equipment kind, m/s (every kind is mobile)."""

TIME_DISTRIBUTIONS = ("uniform", "normal")
UNIT_PLACEMENTS = ("resource-area", "random")
PART_MODES = ("per-operation", "none")
EQUIPMENT_MODES = ("drawn", "dedicated")


class GeneratorError(ValueError):
    """A generator input that cannot make a case; the message is one sentence."""


@dataclass(frozen=True)
class GeneratorParams:
    # --- the tuple and the products (thesis tables 13 and 14) ---
    station_types: int
    """S: the number of station types (blueprints)."""
    max_ops_per_station: int
    """K (the thesis's lambda_theo): at most this many operation types per station type."""
    max_stations: int
    """L (the thesis's lambda_op): units of `rt1`, so at most L stations at once."""
    products: Products
    """Ordered pump types with quantities, in order of appearance."""
    distinct_products: bool = False
    """Every unit ordered becomes a product type of its own (`pumps.copy_id`: the pump type's
    DAG and base times under new operation type ids), ordered once: no two assemblies
    share an operation type."""

    # --- operation distribution and processing times ---
    min_ops_per_station: int | None = None
    """Each station type offers a number of operation types drawn in [this, min(K, n)];
    None: exactly min(K, n), n the number of distinct ordered operation types."""
    time_spread: float = 0.10
    """Processing time = base time x factor, factor within [1 - spread, 1 + spread]."""
    time_distribution: str = "uniform"
    """`uniform` on that interval, or `normal` (sigma = spread / 2, clipped to it)."""

    # --- equipment (thesis 6.5 steps 4-6) ---
    equipment: str = "drawn"
    """`drawn`: thesis 6.5 steps 4-7 (rt1 plus drawn types and units). `dedicated`: station
    type k needs one unit of a type of its own, `rt<k>`, which has one unit, so every
    station type is one machine (a job shop); L must then equal S."""
    equipment_type_pool: int = 6
    """How many equipment types besides rt1 a station type may draw from (rt2 ...)."""
    types_per_station_mean: float = 2.0
    types_per_station_var: float = 0.5
    """Distinct equipment types per station type besides rt1: mean and variance."""
    units_per_station_mean: float = 3.0
    units_per_station_var: float = 1.0
    """Equipment units per station type besides its rt1 unit: mean and variance."""
    supply_stations: int | None = None
    """Units of each type rtX = the sum of its N largest per-station-type demands, so any
    N distinct station types can be built at once; None: N = L (rt1 is the binding limit).
    1 = just enough to build each station type once."""
    rt1_kind: str = "fixture"
    spares_per_type: int = 1
    """Spare units (`<type>_SPARE_<n>`) per station-building equipment type, rt1 included."""
    transporters: int = 2
    speeds: tuple[tuple[str, float], ...] = DEFAULT_SPEEDS
    unit_placement: str = "resource-area"
    """Where units start: all in the resource area, or each in a random cell."""

    # --- stations ---
    setup_time_min_s: float = 120.0
    setup_time_max_s: float = 600.0
    """Setup time per station type, drawn uniformly in [min, max], rounded to 0.1 s."""

    # --- shop floor ---
    rows: int = 10
    cols: int = 10
    cell_size_m: float = 5.0
    resource_area: tuple[int, int] = (0, 0)
    station_cell_count: int | None = None
    """None: `station_cells` omitted (every cell but the resource area); N: N random cells."""

    # --- parts and order ---
    parts: str = "per-operation"
    """`per-operation`: one part type per operation with a base time > 0; `none`."""
    latest_finish_s: float = 1_000_000.0
    time_limit_s: float = 60.0
    completion_graph: bool = True

    @property
    def tuple_label(self) -> str:
        return f"<{self.station_types},{self.max_ops_per_station},{self.max_stations}>"

    def seed_key(self) -> str:
        """The factory's content as text, the prefix of every RNG seed: the tuple and the
        ordered pump types in order, without quantities.

        So a benchmark id and the same tuple + products given by hand draw the same case,
        and cases that differ only in quantities (l1 and h1, l4 and h4, l7 and h7, ...)
        get the same factory: only `customer_order.json` differs.
        """
        types = ",".join(t for t, _ in self.ordered())
        return f"{self.station_types},{self.max_ops_per_station},{self.max_stations}|{types}"

    def ordered(self) -> Products:
        """The product types as ordered: `products`, or with `distinct_products` every unit
        as a distinct copy of its own with quantity 1 (the first keeps the pump type's id)."""
        if not self.distinct_products:
            return self.products
        return tuple((copy_id(t, n), 1) for t, q in self.products for n in range(1, q + 1))

    def supply(self) -> int:
        return self.max_stations if self.supply_stations is None else self.supply_stations

    def speed(self, kind: str) -> float:
        for k, v in self.speeds:
            if k == kind:
                return v
        raise GeneratorError(f"no speed given for equipment kind {kind!r}")

    def check(self) -> None:
        """Raise `GeneratorError` for the first value that cannot make a case."""
        if self.station_types < 1 or self.max_ops_per_station < 1 or self.max_stations < 1:
            raise GeneratorError(f"tuple {self.tuple_label}: S, K and L must be positive integers")
        if not self.products:
            raise GeneratorError("no products ordered")
        known = catalogue()
        for type_id, qty in self.products:
            if type_id not in known:
                raise GeneratorError(f"unknown pump type {type_id!r} (known: {', '.join(known)})")
            if qty < 1:
                raise GeneratorError(f"quantity of {type_id} must be at least 1, got {qty}")
        if self.min_ops_per_station is not None and self.min_ops_per_station < 1:
            raise GeneratorError("min ops per station must be at least 1")
        if not 0.0 <= self.time_spread < 1.0:
            raise GeneratorError(f"time spread must be in [0, 1), got {self.time_spread}")
        if self.time_distribution not in TIME_DISTRIBUTIONS:
            raise GeneratorError(
                f"time distribution must be one of {', '.join(TIME_DISTRIBUTIONS)}"
            )
        if self.equipment_type_pool < 1:
            raise GeneratorError("equipment type pool must be at least 1")
        for name in (
            "types_per_station_mean",
            "types_per_station_var",
            "units_per_station_mean",
            "units_per_station_var",
        ):
            if getattr(self, name) < 0:
                raise GeneratorError(f"{name.replace('_', ' ')} must not be negative")
        if self.equipment not in EQUIPMENT_MODES:
            raise GeneratorError(f"equipment must be one of {', '.join(EQUIPMENT_MODES)}")
        if self.equipment == "dedicated" and self.max_stations != self.station_types:
            raise GeneratorError(
                f"tuple {self.tuple_label}: with dedicated equipment every station type is "
                "one machine, so L must equal S"
            )
        if self.supply_stations is not None and self.supply_stations < 1:
            raise GeneratorError("supply stations must be at least 1")
        if self.rt1_kind not in NON_TRANSPORT_KINDS:
            raise GeneratorError(f"rt1 kind must be one of {', '.join(NON_TRANSPORT_KINDS)}")
        if self.spares_per_type < 1:
            raise GeneratorError("every station-building equipment type needs a spare unit")
        if self.transporters < 1:
            raise GeneratorError("at least one transporter is needed")
        for kind in (*NON_TRANSPORT_KINDS, "transporter"):
            if self.speed(kind) <= 0:
                raise GeneratorError(f"speed of {kind} must be positive")
        if self.unit_placement not in UNIT_PLACEMENTS:
            raise GeneratorError(f"unit placement must be one of {', '.join(UNIT_PLACEMENTS)}")
        if not 0 <= self.setup_time_min_s <= self.setup_time_max_s:
            raise GeneratorError("setup times need 0 <= min <= max")
        if self.rows < 1 or self.cols < 1 or self.rows * self.cols < 2:
            raise GeneratorError("the shop floor needs at least two cells")
        if self.cell_size_m <= 0:
            raise GeneratorError("cell size must be positive")
        r, c = self.resource_area
        if not (0 <= r < self.rows and 0 <= c < self.cols):
            raise GeneratorError(f"resource area {[r, c]} lies outside the grid")
        if self.station_cell_count is not None and not (
            1 <= self.station_cell_count <= self.rows * self.cols - 1
        ):
            raise GeneratorError(f"station cell count must be in [1, {self.rows * self.cols - 1}]")
        if self.parts not in PART_MODES:
            raise GeneratorError(f"parts must be one of {', '.join(PART_MODES)}")
        if self.latest_finish_s <= 0 or self.time_limit_s <= 0:
            raise GeneratorError("latest finish and time limit must be positive")


_TUPLE_RE = re.compile(r"^\s*<?\s*(\d+)\s*,\s*(\d+)\s*,\s*(\d+)\s*>?\s*$")
_ITEM_RE = re.compile(r"^\s*(?:(\d+)\s*[xX*]\s*)?([A-Za-z][A-Za-z0-9_]*)\s*$")


def parse_tuple(text: str) -> tuple[int, int, int]:
    """`"8,12,8"` or `"<8,12,8>"` -> (8, 12, 8)."""
    m = _TUPLE_RE.match(text)
    if not m:
        raise GeneratorError(f"bad tuple {text!r}: expected S,K,L, e.g. 8,12,8")
    s, k, l_ = (int(g) for g in m.groups())
    if min(s, k, l_) < 1:
        raise GeneratorError(f"bad tuple {text!r}: S, K and L must be positive")
    return s, k, l_


def parse_products(text: str) -> Products:
    """`"2xPUMP_TYPE_A_1,PUMP_TYPE_C_1"` -> (("PUMP_TYPE_A_1", 2), ("PUMP_TYPE_C_1", 1)).

    Short names (`A_1`) are accepted; a type named twice has its quantities added,
    keeping its first position.
    """
    known = catalogue()
    quantities: dict[str, int] = {}
    order: list[str] = []
    for raw in text.split(","):
        if not raw.strip():
            continue
        m = _ITEM_RE.match(raw)
        if not m:
            raise GeneratorError(f"bad product item {raw.strip()!r}: expected e.g. 2xPUMP_TYPE_A_1")
        qty = int(m.group(1)) if m.group(1) else 1
        name = m.group(2)
        type_id = name if name in known else f"PUMP_TYPE_{name}"
        if type_id not in known:
            raise GeneratorError(f"unknown pump type {name!r} (known: {', '.join(known)})")
        if qty < 1:
            raise GeneratorError(f"bad product item {raw.strip()!r}: quantity must be >= 1")
        if type_id not in quantities:
            order.append(type_id)
            quantities[type_id] = 0
        quantities[type_id] += qty
    if not order:
        raise GeneratorError("no products given")
    return tuple((t, quantities[t]) for t in order)
