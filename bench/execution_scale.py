"""Execution at scale: does the cost of a transition stay flat as the graph grows?

The cases: l3, h9 and h9's product mix multiplied by 2, 4 and 8 (every order quantity
times the factor, same tuple, generator seed 0), each planned once (cached in the case
folder) and executed by the holons without noise. Per case: operations, store quads at
the end, transitions (each one guarded SPARQL update), rule queries, execution wall
time, transitions per second, the cost per transition relative to l3's, the checker on
the executed record, and the drift (0 without noise).

Each execution runs in its own process. `--baseline DIR` runs the same cases, with the
same plans, on the checkout in DIR too (e.g. `git -C . archive HEAD | tar -x -C
/tmp/exec-base`), for a before/after ratio, and says whether both executed the same
schedule and wrote the same event log.

    .venv/bin/python bench/execution_scale.py [--plan-limit 30] [--cases-dir DIR]
        [--baseline DIR] [CASE ...]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from lmas_kg.generator.cases import benchmark_case
from lmas_kg.generator.generate import generate
from lmas_kg.generator.params import GeneratorParams
from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.planning.schedule import Schedule

CASES = ("l3", "h9", "h9x2", "h9x4", "h9x8")
HERE = Path(__file__).resolve()
OUT = HERE.parent / "results" / "execution_scale.md"


def params(name: str) -> GeneratorParams:
    """A benchmark case, or `<case>x<factor>`: its product mix with every quantity times
    the factor."""
    base, _, factor = name.partition("x")
    case = benchmark_case(base)
    if not factor:
        return case.params()
    return case.params(products=tuple((t, q * int(factor)) for t, q in case.products))


def prepare(name: str, folder: Path, plan_limit: float, threads: int) -> tuple[Path, Path]:
    """The case folder and its plan, generated and planned once (cached in `folder`)."""
    from lmas_kg.planning.scheduler import plan

    case_dir = folder / name
    if not case_dir.exists():
        generate(params(name), 0, name=name).write(case_dir)
    cached = case_dir / f"plan-{plan_limit:g}.json"
    if not cached.exists():
        case = Case.from_json_files(read_json_files(case_dir), name=name)
        plan(case, time_limit_s=plan_limit, threads=threads, seed=0).write(cached)
    return case_dir, cached


def measure(case_dir: Path, plan_file: Path) -> dict[str, Any]:
    """Execute the plan on a fresh store (run in the checkout under test)."""
    from lmas_kg.knowledge.loading import load_case
    from lmas_kg.knowledge.query_files import render_query
    from lmas_kg.knowledge.store import KnowledgeStore
    from lmas_kg.planning.checker import check_schedule
    from lmas_kg.service.run_case import run_schedule

    case = Case.from_json_files(read_json_files(case_dir), name=case_dir.name)
    schedule = Schedule.read(plan_file)
    store = KnowledgeStore()
    load_case(store, case_dir)
    record = run_schedule(store, case, schedule)
    executed = record.executed.to_json()
    executed.pop("solver", None)
    events = store.select(render_query("service/events", after="0"))
    log = [[str(v) for v in row.values()] for row in events]
    return {
        "operations": len(schedule.operations),
        "quads": record.extra["store_quads"],
        "transitions": record.transitions,
        "queries": record.extra["sparql_queries"],
        "wall_s": record.wall_time_s,
        "violations": len(check_schedule(case, record.executed)),
        "drift_s": record.drift_s,
        "executed_sha256": _digest(executed),
        "events_sha256": _digest(log),
    }


def plain_loop(quads: int, loops: int = 5000) -> float:
    """The machine's speed: one SELECT and one guarded DELETE/INSERT of a state, per second,
    on a bare pyoxigraph store of `quads` quads (the floor a transition is measured
    against; the same at 10 k and 100 k quads)."""
    import time

    import pyoxigraph as ox

    store = ox.Store()
    g, p = ox.NamedNode("https://example.org/g"), ox.NamedNode("https://example.org/p")
    store.extend(
        ox.Quad(ox.NamedNode(f"https://example.org/s{i}"), p, ox.Literal(str(i)), g)
        for i in range(quads)
    )
    h, state = "<https://example.org/h>", "<https://example.org/state>"
    store.update(f"INSERT DATA {{ GRAPH {g} {{ {h} {state} <https://example.org/A> }} }}")
    select = f"SELECT ?s WHERE {{ GRAPH {g} {{ {h} {state} ?s }} }}"
    t0 = time.perf_counter()
    for i in range(loops):
        old, new = ("A", "B") if i % 2 == 0 else ("B", "A")
        solutions = store.query(select)
        assert isinstance(solutions, ox.QuerySolutions)
        list(solutions)
        was, now = f"<https://example.org/{old}>", f"<https://example.org/{new}>"
        store.update(
            f"DELETE {{ GRAPH {g} {{ {h} {state} {was} }} }} "
            f"INSERT {{ GRAPH {g} {{ {h} {state} {now} }} }} "
            f"WHERE {{ GRAPH {g} {{ {h} {state} {was} }} }}"
        )
    return loops / (time.perf_counter() - t0)


def _digest(figures: object) -> str:
    return hashlib.sha256(json.dumps(figures, sort_keys=True).encode()).hexdigest()


def run_in(checkout: Path, case_dir: Path, plan_file: Path) -> dict[str, Any]:
    """`measure` in a fresh process that imports `lmas_kg` from `checkout`."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    out = subprocess.run(
        [sys.executable, str(HERE), "--measure", str(case_dir), str(plan_file)],
        env=env,
        cwd=checkout,
        check=True,
        capture_output=True,
        text=True,
    )
    figures: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return figures


def with_rates(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Transitions per second and the cost per transition relative to l3's."""
    for r in rows:
        r["per_s"] = r["transitions"] / r["wall_s"] if r["wall_s"] else None
    ref = next((r for r in rows if r["case"] == "l3"), None)
    for r in rows:
        r["cost_vs_l3"] = ref["per_s"] / r["per_s"] if ref and r["per_s"] else None
    return rows


def table(rows: list[dict[str, Any]], label: str) -> list[str]:
    lines = [
        f"## {label}",
        "",
        "| case | operations | store quads | transitions | rule queries | wall [s] "
        "| transitions / s | cost per transition vs l3 | checker | drift [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ok = "valid" if r["violations"] == 0 else f"{r['violations']} violations"
        lines.append(
            f"| {r['case']} | {r['operations']} | {r['quads']:,} | {r['transitions']:,} | "
            f"{r['queries']:,} | {r['wall_s']:.2f} | {r['per_s']:,.0f} | "
            f"{r['cost_vs_l3']:.2f} | {ok} | {r['drift_s']:.1f} |"
        )
    return [*lines, ""]


def report(
    now: list[dict[str, Any]],
    base: list[dict[str, Any]] | None,
    plan_limit: float,
    machine: dict[str, float],
) -> str:
    lines = [
        "# Execution at scale",
        "",
        "Generated by `bench/execution_scale.py`: l3, h9 and h9's product mix times 2, 4 and 8 "
        f"(generator seed 0), each planned once with a {plan_limit:g} s limit, then executed "
        "by the holons without noise, each case in its own process: every state transition "
        "one guarded SPARQL update on the pyoxigraph store, every rule condition one SPARQL "
        "query. Machine: 2 shared cores.",
        "",
        "The machine's speed during the run, for scale: a plain pyoxigraph loop of one SELECT "
        "and one guarded DELETE/INSERT ran "
        + ", ".join(f"{v:,.0f} times a second at {int(k):,} quads" for k, v in machine.items())
        + ".",
        "",
        *table(now, "This checkout"),
    ]
    if base:
        lines += table(base, "Baseline")
        lines += [
            "## Before / after",
            "",
            "| case | transitions / s before | after | speed-up | same executed schedule "
            "| same event log |",
            "|---|---|---|---|---|---|",
        ]
        for a, b in zip(now, base, strict=True):
            same = ["yes" if a[k] == b[k] else "no" for k in ("executed_sha256", "events_sha256")]
            lines.append(
                f"| {a['case']} | {b['per_s']:,.0f} | {a['per_s']:,.0f} | "
                f"{a['per_s'] / b['per_s']:.1f}x | {same[0]} | {same[1]} |"
            )
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="*", default=list(CASES))
    ap.add_argument("--plan-limit", type=float, default=30.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cases-dir", help="where the cases and their plans are kept")
    ap.add_argument("--baseline", help="another checkout to measure the same way")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--measure", nargs=2, metavar=("CASE_DIR", "PLAN"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(Path(args.measure[0]), Path(args.measure[1]))))
        return 0
    folder = Path(args.cases_dir or Path(tempfile.gettempdir()) / "lmas-execution-scale")
    folder.mkdir(parents=True, exist_ok=True)
    here = HERE.parents[1]
    now: list[dict[str, Any]] = []
    base: list[dict[str, Any]] = []
    for name in args.cases:
        case_dir, plan_file = prepare(name, folder, args.plan_limit, args.threads)
        now.append({"case": name} | run_in(here, case_dir, plan_file))
        if args.baseline:
            base.append({"case": name} | run_in(Path(args.baseline), case_dir, plan_file))
        print(json.dumps(now[-1] | ({"baseline": base[-1]} if base else {})), flush=True)
    with_rates(now)
    with_rates(base)
    machine = {str(n): plain_loop(n) for n in (10_000, 100_000)}
    print("plain loop / s:", {k: round(v) for k, v in machine.items()})
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report(now, base or None, args.plan_limit, machine), encoding="utf-8")
    figures = {
        "plan_limit_s": args.plan_limit,
        "plain_loop_per_s": machine,
        "cases": now,
        "baseline": base or None,
    }
    out.with_suffix(".json").write_text(json.dumps(figures, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
