"""A markdown table of the 18 benchmark cases as generated: `python -m lmas_kg.generator.summary`.

Columns: operations (instances), distinct operation types, station types, capabilities,
station-building equipment units (rt1 + rtX, spares and transporters excluded), rt1
units, transporters, spare units, and the sum of the operations' base processing times.
"""

from __future__ import annotations

import argparse

from lmas_kg.generator.cases import CASES
from lmas_kg.generator.generate import generate
from lmas_kg.knowledge.case import Case


def case_figures(case: Case) -> dict[str, float | int]:
    spare = {e.id for e in case.equipment_types if e.spare_for is not None}
    transport = {e.id for e in case.equipment_types if e.is_transporter}
    instances = case.assemblies()
    ops = [op for a in instances for op in case.assembly_type(a.assembly_type).operations]
    return {
        "operations": len(ops),
        "operation_types": sum(len(a.operations) for a in case.assembly_types),
        "station_types": len(case.station_types),
        "capabilities": sum(len(s.capabilities) for s in case.station_types),
        "equipment_units": sum(
            1 for u in case.equipment if u.equipment_type not in spare | transport
        ),
        "rt1_units": sum(1 for u in case.equipment if u.equipment_type == "rt1"),
        "transporters": sum(1 for u in case.equipment if u.equipment_type in transport),
        "spares": sum(1 for u in case.equipment if u.equipment_type in spare),
        "base_time_sum_s": round(sum(op.base_time_s for op in ops), 1),
    }


def summary_table(seed: int = 0) -> str:
    lines = [
        "| id | products | tuple | operations | op types | station types | capabilities "
        "| equipment units | rt1 | transporters | spares | sum of base times [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cid, bench in CASES.items():
        params = bench.params()
        f = case_figures(generate(params, seed, name=cid))
        products = ", ".join(
            (f"{q} x " if q > 1 else "") + t.removeprefix("PUMP_TYPE_") for t, q in bench.products
        )
        lines.append(
            f"| {cid} | {products} | {params.tuple_label} | {f['operations']} "
            f"| {f['operation_types']} | {f['station_types']} | {f['capabilities']} "
            f"| {f['equipment_units']} | {f['rt1_units']} | {f['transporters']} "
            f"| {f['spares']} | {f['base_time_sum_s']:.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(summary_table(args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
