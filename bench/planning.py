"""Planning benchmark: the 18 cases of thesis tables 13-14 (seed 0), CP-SAT search.

    .venv/bin/python bench/planning.py [--time-limit 60] [--threads 2] [--cases l1,h9]

Writes bench/results/planning.md and planning.json: case, operations, makespan, lower
bound, gap, time to first feasible, time to best, beside the thesis's figures; every
schedule is checked with `check_schedule` (the rules of `lmas check-schedule`).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

from lmas_kg.generator.cases import CASE_IDS, benchmark_case
from lmas_kg.generator.generate import generate
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.scheduler import plan

OUT = Path(__file__).resolve().parent / "results"

# thesis tables 15 and 16: (gap %, runtime h, completion s); None where it found nothing
THESIS = {
    "l1": (80.1, 166, 27311.6), "l2": (39.4, 166, 24046.1), "l3": (2.7, 166, 24898.1),
    "l4": (0.0, 5.6, 24770.6), "l5": (3.8, 166, 20207.8), "l6": (33.5, 166, 19789.0),
    "l7": (0.0, 3.5, 38301.8), "l8": (20.4, 166, 34396.5), "l9": (77.5, 166, 33252.2),
    "h1": (97.3, 166, 42123.0), "h2": (84.2, 166, 26216.4), "h3": (15.3, 166, 26358.2),
    "h4": (30.9, 166, 37929.3), "h5": (34.7, 166, 21882.0), "h6": (62.7, 166, 21545.9),
    "h7": (90.7, 166, 64935.6), "h8": None, "h9": None,
}  # fmt: skip


def run_case(case_id: str, time_limit: float, threads: int) -> dict:
    case = generate(benchmark_case(case_id).params(), 0, name=case_id)
    t0 = time.monotonic()
    s = plan(case, time_limit_s=time_limit, threads=threads)
    wall = time.monotonic() - t0
    violations = check_schedule(case, s) if s.operations else ["no schedule"]
    search = s.extra.get("search", {})
    return {
        "case": case_id,
        "operations": len(s.operations),
        "status": s.status,
        "makespan_s": s.makespan_s,
        "lower_bound_s": s.lower_bound_s,
        "gap": s.gap,
        "first_feasible_s": search.get("first_solution_s"),
        "best_found_s": search.get("best_solution_s"),
        "wall_s": round(wall, 1),
        "bounds": search.get("bounds"),
        "notes": search.get("notes"),
        "valid": not violations,
        "load_avg_1min": round(os.getloadavg()[0], 2),  # the machine is shared
        "violations": [str(v) for v in violations[:10]],
    }


def _fmt(x, spec: str = ".1f") -> str:
    return "-" if x is None else format(x, spec)


def _bound_part(row: dict) -> str:
    """The bound part that gives the lower bound (the first listed on a tie)."""
    parts = row.get("bounds") or {}
    if not parts:
        return "-"
    best = max(parts.values())
    return next(k for k, v in parts.items() if v == best)


def write(rows: list[dict], time_limit: float, threads: int) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "planning.json").write_text(
        json.dumps({"time_limit_s": time_limit, "threads": threads, "cases": rows}, indent=1) + "\n"
    )
    gaps = [r["gap"] for r in rows if r["gap"] is not None]
    lines = [
        "# Planning benchmark (CP-SAT search)",
        "",
        f"Seed 0, {time_limit:g} s limit per case, {threads} threads "
        "(`.venv/bin/python bench/planning.py`). Gap = (makespan - lower bound) / makespan;",
        "the lower bound is the best part of `lmas_kg.planning.bounds` (chain, work, equipment,",
        "assignment LP, station sharing; `bound from` names it). Every schedule was checked",
        "with `check_schedule`.",
        "Thesis: tables 15/16 (MILP, up to 166 h; its instances were other random draws).",
        "",
        "| case | ops | status | makespan [s] | lower bound [s] | bound from | gap "
        "| first feasible [s] | best found [s] | valid | thesis gap / runtime "
        "| thesis completion [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        th = THESIS.get(r["case"])
        tg = "none found" if th is None else f"{th[0]:.1f} % / {th[1]:g} h"
        tc = "-" if th is None else f"{th[2]:.1f}"
        gap = "-" if r["gap"] is None else f"{100 * r['gap']:.2f} %"
        lines.append(
            f"| {r['case']} | {r['operations']} | {r['status']} | {_fmt(r['makespan_s'])} "
            f"| {_fmt(r['lower_bound_s'])} | {_bound_part(r)} | {gap} "
            f"| {_fmt(r['first_feasible_s'], '.2f')} "
            f"| {_fmt(r['best_found_s'], '.1f')} | {'yes' if r['valid'] else 'NO'} "
            f"| {tg} | {tc} |"
        )
    if gaps:
        lines += [
            "",
            f"Median gap {100 * statistics.median(gaps):.2f} %, worst "
            f"{100 * max(gaps):.2f} % ({len(gaps)} cases); "
            f"first feasible at most {max(r['first_feasible_s'] or 0 for r in rows):.2f} s.",
        ]
    loads = [r["load_avg_1min"] for r in rows if r.get("load_avg_1min") is not None]
    if loads:
        lines += [
            "",
            f"Machine load (1-min average at the end of each case, 2 cores shared with other "
            f"jobs): {min(loads):.1f}-{max(loads):.1f}.",
        ]
    (OUT / "planning.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cases", default=",".join(CASE_IDS))
    args = ap.parse_args(argv)
    rows = []
    for cid in args.cases.split(","):
        r = run_case(cid.strip(), args.time_limit, args.threads)
        rows.append(r)
        print(
            f"{r['case']}: {r['status']} makespan {r['makespan_s']} lb {r['lower_bound_s']} "
            f"gap {r['gap']} first {r['first_feasible_s']} valid {r['valid']}",
            flush=True,
        )
        write(rows, args.time_limit, args.threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
