"""The input generator of thesis section 6.5: a tuple <S, K, L> and products -> a case.

The steps follow the thesis's figure 47:
1. read the products' operation types and base times;
2. name the S station types `STATION_TYPE_1` ... `STATION_TYPE_S`;
3. distribute the operation types over the station types, at most K each, every ordered
   operation type offered at least once, unique combinations where possible; every
   capability's processing time is the base time x a drawn factor;
4. draw how many equipment types each station type requires (mean, variance), plus the
   type `rt1` common to all of them;
5. draw how many equipment units each station type requires (mean, variance);
6. give `rt1` exactly L units, so no more than L stations can exist at once;
7. write the equipment types, units and station types (plus shop floor, parts, order).
Beyond the thesis: spare types and units (SA03), transporters (SA02), and enough units
of every type that each station type can be built; for other shapes than the thesis's,
`equipment="dedicated"` (every station type one machine of one unit: job shops) and
`distinct_products` (every unit ordered a product type of its own).

Determinism: every random draw comes from a `random.Random` seeded with a SHA-256 of
the case content, the seed and a stream name (one stream per step, so changing, say,
the transporter count does not change processing times). Only `random()`,
`randrange`, `sample`, `shuffle` and `choice` are used (Mersenne Twister, bit-identical
everywhere); the normal draws are Irwin-Hall sums of 12 uniforms (no libm), and every
float written is rounded explicitly.
"""

from __future__ import annotations

import hashlib
import math
import random
from collections.abc import Callable
from dataclasses import dataclass

from lmas_kg.generator.params import NON_TRANSPORT_KINDS, GeneratorError, GeneratorParams
from lmas_kg.generator.pumps import PumpType, pump_type
from lmas_kg.knowledge.case import (
    AssemblyType,
    Capability,
    Case,
    CustomerOrder,
    EquipmentRequirement,
    EquipmentType,
    EquipmentUnit,
    OperationSpec,
    OptimizationSettings,
    OrderItem,
    Orders,
    PartType,
    ShopFloor,
    StationType,
)

COMMON_TYPE = "rt1"
TRANSPORTER_TYPE = "TRANSPORTER"
SPARE_SUFFIX = "_SPARE"
ORDER_ID = "ORDER_1"
CUSTOMER = "CUSTOMER_1"
SHOP_FLOOR_ID = "SHOP_FLOOR_1"


def _stream(key: str, seed: int, name: str) -> random.Random:
    digest = hashlib.sha256(f"{key}:{seed}:{name}".encode()).digest()
    return random.Random(int.from_bytes(digest[:8], "big"))


def _standard_normal(rng: random.Random) -> float:
    """An approximately standard normal draw: Irwin-Hall, 12 uniforms minus 6."""
    total = 0.0
    for _ in range(12):
        total += rng.random()
    return total - 6.0


def _round_half_up(x: float) -> int:
    return math.floor(x + 0.5)


def _draw_count(rng: random.Random, mean: float, var: float, low: int, high: int) -> int:
    value = _round_half_up(mean + math.sqrt(var) * _standard_normal(rng))
    return max(low, min(high, value))


@dataclass(frozen=True)
class _Operation:
    operation_type: str
    base_time_s: float
    index: int


def _ordered_operations(pumps: list[PumpType]) -> list[_Operation]:
    out: list[_Operation] = []
    seen: set[str] = set()
    for pump in pumps:
        for op in pump.operations:
            if op.operation_type in seen:
                raise GeneratorError(f"operation type {op.operation_type} appears twice")
            seen.add(op.operation_type)
            out.append(_Operation(op.operation_type, op.base_time_s, len(out)))
    return out


def _ops_counts(params: GeneratorParams, n: int, rng: random.Random) -> list[int]:
    """How many operation types each station type offers: min(K, n), or drawn below it."""
    s = params.station_types
    k_eff = min(params.max_ops_per_station, n)
    if s * k_eff < n:
        raise GeneratorError(
            f"tuple {params.tuple_label} cannot offer all {n} ordered operation types: "
            f"S x min(K, n) = {s * k_eff} < {n}"
        )
    if params.min_ops_per_station is None:
        return [k_eff] * s
    low = min(params.min_ops_per_station, k_eff)
    counts = [low + rng.randrange(k_eff - low + 1) for _ in range(s)]
    order = list(range(s))
    rng.shuffle(order)
    for st in order:  # raise station types to min(K, n), in a drawn order, until n fit
        if sum(counts) >= n:
            break
        counts[st] = k_eff
    return counts


def _distribute(ops: list[str], counts: list[int], rng: random.Random) -> list[list[str]]:
    """Deal every operation type to some station type, then fill each one up to its count.

    Coverage first: the operation types, shuffled, are dealt round-robin to station
    types that still have room. Then each station type is filled with operation types
    drawn from those it lacks, re-drawn (up to 50 times) while its combination equals an
    earlier station type's, so combinations are unique where the numbers allow.
    """
    s = len(counts)
    covered: list[list[str]] = [[] for _ in range(s)]
    deal = list(ops)
    rng.shuffle(deal)
    pointer = 0
    for op in deal:
        while len(covered[pointer % s]) >= counts[pointer % s]:
            pointer += 1
        covered[pointer % s].append(op)
        pointer += 1
    position = {op: i for i, op in enumerate(ops)}
    seen: set[tuple[str, ...]] = set()
    out: list[list[str]] = []
    for st in range(s):
        lacking = [op for op in ops if op not in set(covered[st])]
        need = counts[st] - len(covered[st])
        combo: tuple[str, ...] = ()
        for _attempt in range(50):
            chosen = covered[st] + rng.sample(lacking, need)
            combo = tuple(sorted(chosen, key=position.__getitem__))
            if combo not in seen or need == 0 or need == len(lacking):
                break
        seen.add(combo)
        out.append(list(combo))
    return out


def _processing_time(params: GeneratorParams, base: float, rng: random.Random) -> float:
    spread = params.time_spread
    if params.time_distribution == "uniform":
        factor = 1.0 - spread + 2.0 * spread * rng.random()
    else:
        factor = 1.0 + 0.5 * spread * _standard_normal(rng)
        factor = max(1.0 - spread, min(1.0 + spread, factor))
    if base == 0.0:
        return 0.0
    return max(0.1, round(base * factor, 1))


def _station_equipment(params: GeneratorParams, rng: random.Random) -> list[dict[int, int]]:
    """Per station type: pool index (0 = rt2) -> units required, besides its rt1 unit."""
    pool = params.equipment_type_pool
    out: list[dict[int, int]] = []
    for _ in range(params.station_types):
        n_types = _draw_count(
            rng, params.types_per_station_mean, params.types_per_station_var, 1, pool
        )
        n_units = _draw_count(
            rng,
            params.units_per_station_mean,
            params.units_per_station_var,
            n_types,
            max(n_types, 10 * pool),
        )
        types = sorted(rng.sample(range(pool), n_types))
        counts = dict.fromkeys(types, 1)
        for _ in range(n_units - n_types):
            counts[types[rng.randrange(n_types)]] += 1
        out.append(counts)
    return out


_Equipment = tuple[
    list[str], dict[str, str], list[tuple[EquipmentRequirement, ...]], dict[str, int]
]
"""Station-building types, their kinds, each station type's needs, each type's units."""


def _drawn_equipment(params: GeneratorParams, stream: Callable[[str], random.Random]) -> _Equipment:
    """Thesis 6.5 steps 4-6: rt1 plus drawn types and units per station type; unused pool
    types vanish and the used ones are renumbered rt2, rt3, ... in pool order. rt1 has
    exactly L units, every other type the sum of its N largest per-station-type demands
    (N = supply_stations, default L)."""
    demand = _station_equipment(params, stream("equipment"))
    used = sorted({i for d in demand for i in d})
    type_name = {pool_index: f"rt{n + 2}" for n, pool_index in enumerate(used)}
    building_types = [COMMON_TYPE] + [type_name[i] for i in used]
    kinds_rng = stream("kinds")
    kind = {COMMON_TYPE: params.rt1_kind}
    for t in building_types[1:]:
        kind[t] = kinds_rng.choice(NON_TRANSPORT_KINDS)
    needs = [
        (
            EquipmentRequirement(COMMON_TYPE, 1),
            *(EquipmentRequirement(type_name[i], need[i]) for i in sorted(need)),
        )
        for need in demand
    ]
    supply = {COMMON_TYPE: params.max_stations}
    for i in used:
        counts = sorted((d[i] for d in demand if i in d), reverse=True)
        supply[type_name[i]] = sum(counts[: params.supply()])
    return building_types, kind, needs, supply


def _dedicated_equipment(params: GeneratorParams, kinds_rng: random.Random) -> _Equipment:
    """One machine per station type: STATION_TYPE_k needs the one unit of type `rt<k>`."""
    building_types = [f"rt{k + 1}" for k in range(params.station_types)]
    kind = {t: kinds_rng.choice(NON_TRANSPORT_KINDS) for t in building_types}
    needs: list[tuple[EquipmentRequirement, ...]] = [
        (EquipmentRequirement(t, 1),) for t in building_types
    ]
    return building_types, kind, needs, dict.fromkeys(building_types, 1)


def _ordered_pumps(params: GeneratorParams) -> list[PumpType]:
    """The ordered pump types, one per `params.ordered()` item (distinct copies included)."""
    pumps = []
    for t, q in params.products:
        copies = range(1, q + 1) if params.distinct_products else range(1, 2)
        pumps += [pump_type(t).distinct_copy(n) for n in copies]
    return pumps


def _cell(rng: random.Random, params: GeneratorParams) -> tuple[int, int]:
    return (rng.randrange(params.rows), rng.randrange(params.cols))


def generate(params: GeneratorParams, seed: int, name: str = "case") -> Case:
    """The case the tuple, products and parameters describe, drawn with `seed`."""
    params.check()
    key = params.seed_key()

    def stream(step: str) -> random.Random:
        return _stream(key, seed, step)

    pumps = _ordered_pumps(params)
    operations = _ordered_operations(pumps)
    by_type = {op.operation_type: op for op in operations}
    op_ids = [op.operation_type for op in operations]

    # Step 3: operation types per station type, with processing times.
    counts = _ops_counts(params, len(op_ids), stream("operation-counts"))
    offers = _distribute(op_ids, counts, stream("operations"))
    times_rng = stream("processing-times")
    capabilities = [
        tuple(
            Capability(op, _processing_time(params, by_type[op].base_time_s, times_rng))
            for op in offered
        )
        for offered in offers
    ]

    # Steps 4-6: equipment types, what each station type needs, and the supply.
    if params.equipment == "dedicated":
        building_types, kind, needs, supply = _dedicated_equipment(params, stream("kinds"))
    else:
        building_types, kind, needs, supply = _drawn_equipment(params, stream)

    setup_rng = stream("setup-times")
    station_types = []
    for st, (caps, need) in enumerate(zip(capabilities, needs, strict=True)):
        setup = (
            params.setup_time_min_s
            + (params.setup_time_max_s - params.setup_time_min_s) * setup_rng.random()
        )
        station_types.append(StationType(f"STATION_TYPE_{st + 1}", round(setup, 1), need, caps))

    # Step 7: equipment types and units (spares and transporters included).
    equipment_types = [EquipmentType(t, kind[t], params.speed(kind[t])) for t in building_types]
    equipment_types += [
        EquipmentType(f"{t}{SPARE_SUFFIX}", kind[t], params.speed(kind[t]), spare_for=t)
        for t in building_types
    ]
    equipment_types.append(
        EquipmentType(TRANSPORTER_TYPE, "transporter", params.speed("transporter"))
    )
    unit_specs: list[tuple[str, str]] = []
    for t in building_types:
        unit_specs += [(f"{t}_{n}", t) for n in range(1, supply[t] + 1)]
    for t in building_types:
        spare = f"{t}{SPARE_SUFFIX}"
        unit_specs += [(f"{spare}_{n}", spare) for n in range(1, params.spares_per_type + 1)]
    unit_specs += [(f"T_{n}", TRANSPORTER_TYPE) for n in range(1, params.transporters + 1)]
    place_rng = stream("placement")
    units = tuple(
        EquipmentUnit(
            uid,
            t,
            params.resource_area
            if params.unit_placement == "resource-area"
            else _cell(place_rng, params),
        )
        for uid, t in unit_specs
    )

    # Shop floor.
    station_cells = None
    if params.station_cell_count is not None:
        candidates = [
            (r, c)
            for r in range(params.rows)
            for c in range(params.cols)
            if (r, c) != params.resource_area
        ]
        station_cells = tuple(sorted(stream("cells").sample(candidates, params.station_cell_count)))
    shop_floor = ShopFloor(
        SHOP_FLOOR_ID,
        params.rows,
        params.cols,
        float(params.cell_size_m),
        params.resource_area,
        station_cells,
    )

    # Parts (synthetic: SA04 keeps them at the stations, so only their ids matter) and
    # assembly types.
    parts_rng = stream("parts")
    part_types: list[PartType] = []
    assembly_types: list[AssemblyType] = []
    for pump in pumps:
        specs = []
        for op in pump.operations:
            parts: tuple[str, ...] = ()
            if params.parts == "per-operation" and op.base_time_s > 0:
                part_id = f"PART_{op.operation_type}"
                mass = round(1.0 + 49.0 * parts_rng.random(), 1)
                dims = (_dimension(parts_rng), _dimension(parts_rng), _dimension(parts_rng))
                part_types.append(PartType(part_id, f"part of {op.operation_type}", mass, dims))
                parts = (part_id,)
            specs.append(OperationSpec(op.operation_type, op.base_time_s, parts))
        assembly_types.append(
            AssemblyType(pump.id, tuple(specs), pump.precedence, family=pump.family)
        )

    orders = Orders(
        orders=(
            CustomerOrder(
                ORDER_ID,
                tuple(OrderItem(t, q) for t, q in params.ordered()),
                customer=CUSTOMER,
                earliest_start_s=0.0,
                latest_finish_s=float(params.latest_finish_s),
                priority=1,
            ),
        ),
        optimization=OptimizationSettings(
            objective="makespan",
            time_limit_s=float(params.time_limit_s),
            completion_graph=params.completion_graph,
            animation=False,
        ),
    )
    return Case(
        shop_floor=shop_floor,
        part_types=tuple(part_types),
        assembly_types=tuple(assembly_types),
        equipment_types=tuple(equipment_types),
        station_types=tuple(station_types),
        equipment=units,
        orders=orders,
        name=name,
    )


def _dimension(rng: random.Random) -> float:
    """One side of a part's box, 0.1 to 1.0 m."""
    return round(0.1 + 0.9 * rng.random(), 2)
