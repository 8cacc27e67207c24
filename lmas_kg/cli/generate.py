"""`lmas generate`: write a benchmark case, or any tuple + products, as the seven files.

    lmas generate --case l3 --seed 0 OUT_DIR
    lmas generate --tuple 8,12,8 --products "2xPUMP_TYPE_A_1" --seed 0 OUT_DIR

`add_generate_parser(subparsers)` adds the sub-command to the `lmas` parser;
`run_generate(args)` runs it and returns the exit code (2 for bad input, with a one-line
message on stderr). Flags left out keep `GeneratorParams`'s defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from lmas_kg.cli import Subparsers
from lmas_kg.generator.cases import CASE_IDS, benchmark_case
from lmas_kg.generator.generate import generate
from lmas_kg.generator.params import (
    DEFAULT_SPEEDS,
    EQUIPMENT_MODES,
    NON_TRANSPORT_KINDS,
    PART_MODES,
    TIME_DISTRIBUTIONS,
    UNIT_PLACEMENTS,
    GeneratorError,
    GeneratorParams,
    parse_products,
    parse_tuple,
)

_DEFAULTS = GeneratorParams(1, 1, 1, (("PUMP_TYPE_A_1", 1),))

# flag dest -> GeneratorParams field, for the flags that map one to one
_FIELD_FLAGS = (
    "min_ops_per_station",
    "time_spread",
    "time_distribution",
    "equipment",
    "equipment_type_pool",
    "types_per_station_mean",
    "types_per_station_var",
    "units_per_station_mean",
    "units_per_station_var",
    "supply_stations",
    "rt1_kind",
    "spares_per_type",
    "transporters",
    "unit_placement",
    "setup_time_min_s",
    "setup_time_max_s",
    "rows",
    "cols",
    "cell_size_m",
    "station_cell_count",
    "parts",
    "latest_finish_s",
    "time_limit_s",
)


def add_generate_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add `generate` to an argparse sub-parser collection; returns the new parser."""
    d = _DEFAULTS
    p = subparsers.add_parser(
        "generate",
        help="write a benchmark case (the seven input files)",
        description="Write the seven input files of a benchmark case (thesis section 6.5). "
        f"Case ids: {', '.join(CASE_IDS)}. See docs/generator.md for every parameter.",
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--case", metavar="ID", help="a benchmark case id, e.g. l3")
    which.add_argument(
        "--tuple",
        metavar="S,K,L",
        help="station types, max ops per station "
        "type, max simultaneous stations, e.g. 8,12,8 (needs --products)",
    )
    p.add_argument(
        "--products",
        metavar="LIST",
        help='with --tuple: e.g. "2xPUMP_TYPE_A_1,PUMP_TYPE_C_1" (short names like 2xA_1 work too)',
    )
    p.add_argument(
        "--distinct-products",
        action="store_true",
        default=None,
        help="every unit ordered a product type of its own (a copy of its pump type under "
        "new operation type ids, ordered once)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("out_dir", metavar="OUT_DIR", type=Path, help="folder to write")

    g = p.add_argument_group("operations and processing times")
    g.add_argument(
        "--min-ops-per-station",
        type=int,
        metavar="N",
        help="draw each station "
        "type's operation count in [N, min(K, n)] (default: exactly min(K, n))",
    )
    g.add_argument(
        "--time-spread",
        type=float,
        metavar="F",
        help=f"processing time factor within 1 +- F (default {d.time_spread})",
    )
    g.add_argument(
        "--time-distribution",
        choices=TIME_DISTRIBUTIONS,
        help=f"factor distribution (default {d.time_distribution}; normal has "
        "sigma F/2, clipped to 1 +- F)",
    )

    g = p.add_argument_group("equipment")
    g.add_argument(
        "--equipment",
        choices=EQUIPMENT_MODES,
        help=f"drawn (rt1 plus drawn types and units) or dedicated (station type k needs "
        f"the one unit of its own type rt<k>: a job shop; L must equal S) "
        f"(default {d.equipment})",
    )
    g.add_argument(
        "--equipment-types",
        dest="equipment_type_pool",
        type=int,
        metavar="N",
        help=f"equipment types besides rt1 to draw from (default {d.equipment_type_pool})",
    )
    g.add_argument(
        "--types-per-station-mean",
        type=float,
        metavar="X",
        help=f"equipment types per station type besides rt1, mean "
        f"(default {d.types_per_station_mean})",
    )
    g.add_argument(
        "--types-per-station-var",
        type=float,
        metavar="X",
        help=f"... variance (default {d.types_per_station_var})",
    )
    g.add_argument(
        "--units-per-station-mean",
        type=float,
        metavar="X",
        help=f"equipment units per station type besides rt1, mean "
        f"(default {d.units_per_station_mean})",
    )
    g.add_argument(
        "--units-per-station-var",
        type=float,
        metavar="X",
        help=f"... variance (default {d.units_per_station_var})",
    )
    g.add_argument(
        "--supply-stations",
        type=int,
        metavar="N",
        help="units of each type "
        "other than rt1 suffice for any N distinct station types at once "
        "(default L; 1 = each station type buildable once)",
    )
    g.add_argument(
        "--rt1-kind",
        choices=NON_TRANSPORT_KINDS,
        help=f"kind of the common type rt1 (default {d.rt1_kind})",
    )
    g.add_argument(
        "--spares-per-type",
        type=int,
        metavar="N",
        help=f"spare units per station-building type (default {d.spares_per_type})",
    )
    g.add_argument(
        "--transporters",
        type=int,
        metavar="N",
        help=f"transporter units (default {d.transporters})",
    )
    g.add_argument(
        "--speed",
        action="append",
        metavar="KIND=M_S",
        help="travel speed of a "
        "kind, repeatable (defaults: " + ", ".join(f"{k}={v}" for k, v in DEFAULT_SPEEDS) + ")",
    )
    g.add_argument(
        "--unit-placement",
        choices=UNIT_PLACEMENTS,
        help=f"where units start (default {d.unit_placement})",
    )

    g = p.add_argument_group("stations and shop floor")
    g.add_argument(
        "--setup-time-min",
        dest="setup_time_min_s",
        type=float,
        metavar="S",
        help=f"setup time range, low end (default {d.setup_time_min_s})",
    )
    g.add_argument(
        "--setup-time-max",
        dest="setup_time_max_s",
        type=float,
        metavar="S",
        help=f"setup time range, high end (default {d.setup_time_max_s})",
    )
    g.add_argument("--rows", type=int, help=f"grid rows (default {d.rows})")
    g.add_argument("--cols", type=int, help=f"grid columns (default {d.cols})")
    g.add_argument(
        "--cell-size",
        dest="cell_size_m",
        type=float,
        metavar="M",
        help=f"cell edge in metres (default {d.cell_size_m})",
    )
    g.add_argument(
        "--resource-area",
        metavar="R,C",
        help="the resource area's cell (default {},{})".format(*d.resource_area),
    )
    g.add_argument(
        "--station-cells",
        dest="station_cell_count",
        type=int,
        metavar="N",
        help="allow stations on N drawn cells only (default: every cell but "
        "the resource area, station_cells omitted)",
    )

    g = p.add_argument_group("parts and order")
    g.add_argument("--parts", choices=PART_MODES, help=f"part types (default {d.parts})")
    g.add_argument(
        "--latest-finish",
        dest="latest_finish_s",
        type=float,
        metavar="S",
        help=f"the order's due date (default {d.latest_finish_s:g})",
    )
    g.add_argument(
        "--time-limit",
        dest="time_limit_s",
        type=float,
        metavar="S",
        help=f"optimisation time limit (default {d.time_limit_s:g})",
    )
    g.add_argument(
        "--no-completion-graph",
        dest="completion_graph",
        action="store_false",
        default=None,
        help="set optimization.completion_graph to false",
    )
    p.set_defaults(handler=run_generate, func=run_generate)
    return p


def _parse_cell(text: str) -> tuple[int, int]:
    try:
        r, c = (int(x) for x in text.split(","))
    except ValueError:
        raise GeneratorError(f"bad cell {text!r}: expected R,C, e.g. 0,0") from None
    return (r, c)


def _parse_speeds(items: list[str]) -> tuple[tuple[str, float], ...]:
    speeds = dict(DEFAULT_SPEEDS)
    for item in items:
        kind, _, value = item.partition("=")
        kind = kind.strip()
        if kind not in speeds:
            raise GeneratorError(f"bad --speed {item!r}: kind must be one of {', '.join(speeds)}")
        try:
            speeds[kind] = float(value)
        except ValueError:
            raise GeneratorError(f"bad --speed {item!r}: expected KIND=M_S, e.g. agv=1.2") from None
    return tuple((k, speeds[k]) for k, _ in DEFAULT_SPEEDS)


def params_from_args(args: argparse.Namespace) -> tuple[str, GeneratorParams]:
    """The case name and parameters the parsed flags describe (`GeneratorError` if bad)."""
    if args.case is not None:
        if args.products is not None:
            raise GeneratorError("--products goes with --tuple, not with --case")
        name = args.case
        params = benchmark_case(args.case).params()
    else:
        if args.products is None:
            raise GeneratorError("--tuple needs --products, e.g. --products 2xPUMP_TYPE_A_1")
        s, k, l_ = parse_tuple(args.tuple)
        params = GeneratorParams(s, k, l_, parse_products(args.products))
        name = f"custom_{s}_{k}_{l_}"
    overrides: dict[str, Any] = {
        f: getattr(args, f) for f in _FIELD_FLAGS if getattr(args, f, None) is not None
    }
    if getattr(args, "distinct_products", None):
        overrides["distinct_products"] = True
    if getattr(args, "completion_graph", None) is not None:
        overrides["completion_graph"] = args.completion_graph
    if getattr(args, "resource_area", None) is not None:
        overrides["resource_area"] = _parse_cell(args.resource_area)
    if getattr(args, "speed", None):
        overrides["speeds"] = _parse_speeds(args.speed)
    params = dataclasses.replace(params, **overrides)
    params.check()
    return name, params


def run_generate(args: argparse.Namespace) -> int:
    """Generate and write the case; 0 on success, 2 on bad input (one line on stderr)."""
    try:
        name, params = params_from_args(args)
        case = generate(params, args.seed, name=name)
    except GeneratorError as exc:
        print(f"lmas generate: error: {exc}", file=sys.stderr)
        return 2
    try:
        case.write(args.out_dir)
    except OSError as exc:
        print(f"lmas generate: error: cannot write {args.out_dir}: {exc.strerror}", file=sys.stderr)
        return 2
    n_ops = sum(len(case.assembly_type(a.assembly_type).operations) for a in case.assemblies())
    print(
        f"wrote {name} {params.tuple_label} seed {args.seed}: {n_ops} operations, "
        f"{len(case.station_types)} station types, {len(case.equipment)} equipment units "
        f"-> {args.out_dir}"
    )
    return 0
