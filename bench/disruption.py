"""UC2 disruptions: thesis table 18 on our l3 and h3, and a failure-time sweep (l3, h3, h7).

For each case (generator seed 0) the initial plan is made once (`--plan-limit`), then the
plan is executed with one failure injected at the end of an operation, handled by
LOCAL_FIX, REORGANIZATION and AUTO. The failing unit is the first unit (by id) of the
station running that operation, the operation the one running at the given fraction of the
planned makespan that ends first (the thesis: 54 % for l3, 64 % for h3).

Re-plans get `--replan-limit` seconds. Their cost is charged to the simulated clock: a
fixed `--charge-s` per re-plan (deterministic, the default: the budget itself) or, with
`--charge wall`, the planning wall time x `--charge-factor` (on 2 shared cores this varies
from run to run). Table 18 is run both ways; the sweep with the fixed charge.

    python bench/disruption.py                     # table 18 + sweep, writes bench/results/
    python bench/disruption.py --points 4 --sweep-cases l3   # a quick look
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from lmas_kg.disruption import STRATEGIES, FailureSpec
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.run_case import run_schedule

RESULTS = Path(__file__).parent / "results"
THESIS = {  # table 18
    "l3": {
        "normal": 24986.2,
        "LOCAL_FIX": 26279.3,
        "REORGANIZATION": 26037.8,
        "lf_duration": 44.6,
        "ro_duration": 178.5,
        "t_lf": 14690.1,
        "t_ro": 14716.7,
        "gap": 0.0,
        "op": "AH-0-OP-A-1-9",
        "unit": "rt1_2_13",
        "station": "SH_5",
        "expected": 13375.5,
    },
    "h3": {
        "normal": 26493.7,
        "LOCAL_FIX": 26505.6,
        "REORGANIZATION": 39405.9,
        "lf_duration": 25.4,
        "ro_duration": 11889.2,
        "t_lf": 17039.4,
        "t_ro": 18076.8,
        "gap": 39.7,
        "op": "AH-3-OP-A-1-11",
        "unit": "rt2_9_20",
        "station": "SH_3",
        "expected": 16960.9,
    },
}


NOTES = [
    "## Reading",
    "",
    "- Our re-plans are cheap (1-3 s of CP-SAT wall time, charged as 10 s) where the "
    "thesis's MILP took 178 s (l3) and 11 889 s (h3): the cost that made LOCAL_FIX win on "
    "the thesis's h3 is absent, so REORGANIZATION wins most points. It often finishes "
    "*before* the original plan: re-planning the rest from the state also re-optimises a "
    "plan that was only 15 s good (its gap), not only the failure.",
    "- LOCAL_FIX costs the spare's trip from the resource area plus a resetup (about "
    "500 s on h3); when the failing station has no work left it costs nothing there, but "
    "the spare takes the failed unit's later places and may make those late. It wins where "
    "the re-plan cannot improve the rest (late failures, a plan already tight).",
    "- AUTO's prediction of LOCAL_FIX is exact (a forward simulation replaying the run on a "
    "fresh in-memory store) and includes the decision's own cost (the re-plan budget, "
    "charged before the spare is called); its prediction of REORGANIZATION is the "
    "re-plan's makespan, which the execution then follows. AUTO can beat the fixed "
    "REORGANIZATION because the two re-plans are separate CP-SAT runs on shared cores.",
    "- A sub-assembly already carried to the failing station leaves from there after a "
    "REORGANIZATION: the executed record holds the detour as a chain of transport legs, "
    "which the checker verifies leg by leg (rule `transport-chain`).",
    "",
]


def prepare(name: str, folder: Path, plan_limit: float, threads: int):
    from lmas_kg.generator.cases import benchmark_case
    from lmas_kg.generator.generate import generate
    from lmas_kg.planning.scheduler import plan

    case_dir = folder / name
    if not case_dir.exists():
        generate(benchmark_case(name).params(), 0, name=name).write(case_dir)
    store = KnowledgeStore()
    case = load_case(store, case_dir)
    case = Case(**{**case.__dict__, "name": name})
    cached = case_dir / f"plan-{plan_limit:g}.json"
    if cached.exists():
        schedule = Schedule.read(cached)
    else:
        schedule = plan(case, time_limit_s=plan_limit, threads=threads, seed=0)
        schedule.write(cached)
    return case_dir, case, schedule


def failure_at(schedule: Schedule, fraction: float) -> tuple[str, str, str, float]:
    """(operation, station, unit, its end) for the operation running at `fraction`."""
    t = fraction * schedule.makespan_s

    def has_work_after(o) -> bool:
        return any(x.station == o.station and x.start_s >= o.end_s for x in schedule.operations)

    # the operation running at t (the first to end), preferring one whose station has work
    # left after it; if none runs, the next one to end
    ending = sorted(
        (o for o in schedule.operations if o.end_s > t and o.end_s > o.start_s),
        key=lambda o: (o.start_s > t, o.end_s, o.id),
    )
    running = [o for o in ending if o.start_s <= t] or ending[:1]
    op = next((o for o in running if has_work_after(o)), running[0])
    station = next(s for s in schedule.stations if s.id == op.station)
    return op.id, station.id, sorted(station.equipment)[0], op.end_s


def run_one(case_dir, case, schedule, op, unit, strategy, options) -> dict:
    store = KnowledgeStore()
    load_case(store, case_dir)
    t0 = time.perf_counter()
    rec = run_schedule(
        store,
        case,
        schedule,
        failures=[FailureSpec(unit, None, op, strategy)],
        disruption=options,
    )
    wall = time.perf_counter() - t0
    d = next(x for x in rec.disruptions if x.get("strategy"))
    violations = check_schedule(case, rec.executed, allow_spares=True)
    ids = [o.id for o in rec.executed.operations]
    return {
        "strategy": strategy,
        "applied": d["strategy"],
        "completion_s": rec.executed_completion_s,
        "failure_s": d["at_s"],
        "handling_s": d["handling_duration_s"],
        "charge_s": d.get("charge_s"),
        "planning_wall_s": d.get("planning_wall_s"),
        "gap": (d.get("reorganization") or {}).get("gap"),
        "predicted": d.get("predicted"),
        "reason": d.get("reason"),
        "replacement": d.get("replacement"),
        "station": d.get("station"),
        "ops_executed": len(ids),
        "ops_unique": len(set(ids)),
        "ops_total": len(schedule.operations),
        "violations": sorted({v.rule for v in violations}),
        "wall_s": round(wall, 2),
    }


def fmt(x, nd=1):
    return "-" if x is None else f"{x:.{nd}f}"


def table18(args, prepared, lines, out) -> None:
    lines += [
        "## Table 18 on our l3 and h3",
        "",
        "Failure at the end of the operation running at 54 % (l3) and 64 % (h3) of the planned "
        "makespan, on the first unit of its station, as the thesis's test recipe (table 17). "
        f"Re-plan budget {args.replan_limit:g} s. Two ways of charging the re-plan to the "
        f"clock: a fixed {args.charge_s:g} s (deterministic) and the planning wall time x "
        f"{args.charge_factor:g} (as the thesis did; CPU shared).",
        "",
    ]
    for name, frac in (("l3", 0.54), ("h3", 0.64)):
        if name in prepared:
            _table18_case(args, name, frac, prepared[name], lines, out)


def _table18_case(args, name, frac, prepared, lines, out) -> None:
    case_dir, case, schedule = prepared
    op, station, unit, end = failure_at(schedule, frac)
    res = {}
    for mode in ("fixed", "wall"):
        opts = dict(args.opts)
        if mode == "wall":
            opts["charge_s"] = None
        for s in STRATEGIES:
            res[(mode, s)] = run_one(case_dir, case, schedule, op, unit, s, opts)
            print(name, mode, s, res[(mode, s)]["completion_s"], file=sys.stderr)
    out["table18"][name] = {
        "operation": op,
        "station": station,
        "unit": unit,
        "failure_s": end,
        "normal_s": schedule.makespan_s,
        "runs": {f"{m}/{s}": r for (m, s), r in res.items()},
    }
    th = THESIS[name]
    lines += [
        f"### {name}: {unit} of {station} fails at the end of {op} "
        f"({end:.1f} s = {100 * end / schedule.makespan_s:.1f} % of the plan)",
        "",
        f"Thesis recipe: {th['unit']} of {th['station']} at the end of {th['op']}, "
        f"expected {th['expected']} s.",
        "",
        "| step | ours, fixed charge | ours, wall-time charge | thesis |",
        "|---|---|---|---|",
    ]

    def row(label, key, thesis_val, nd=1):
        a, b = key("fixed"), key("wall")
        lines.append(f"| {label} | {fmt(a, nd)} | {fmt(b, nd)} | {fmt(thesis_val, nd)} |")

    def get(m, s, field):
        return res[(m, s)][field]

    row("normal execution completion [s]", lambda m: schedule.makespan_s, th["normal"])
    row(
        "local fix completion [s]",
        lambda m: get(m, "LOCAL_FIX", "completion_s"),
        th["LOCAL_FIX"],
    )
    row(
        "reorganization completion [s]",
        lambda m: get(m, "REORGANIZATION", "completion_s"),
        th["REORGANIZATION"],
    )
    row("AUTO completion [s]", lambda m: get(m, "AUTO", "completion_s"), None)
    row("local fix duration [s]", lambda m: get(m, "LOCAL_FIX", "handling_s"), th["lf_duration"])
    row(
        "reorganization duration [s]",
        lambda m: get(m, "REORGANIZATION", "handling_s"),
        th["ro_duration"],
    )
    row("failure time local fix [s]", lambda m: get(m, "LOCAL_FIX", "failure_s"), th["t_lf"])
    row(
        "failure time reorganization [s]",
        lambda m: get(m, "REORGANIZATION", "failure_s"),
        th["t_ro"],
    )
    row(
        "optimization gap [%]",
        lambda m: (
            None
            if get(m, "REORGANIZATION", "gap") is None
            else 100 * get(m, "REORGANIZATION", "gap")
        ),
        th["gap"],
    )
    row("re-plan wall time [s]", lambda m: get(m, "REORGANIZATION", "planning_wall_s"), None, 2)
    for m in ("fixed", "wall"):
        a = res[(m, "AUTO")]
        p = a["predicted"] or {}
        lines.append(
            f"| AUTO ({m}): chose | {a['applied']} | predicted LF {fmt(p.get('LOCAL_FIX'))}, "
            f"RO {fmt(p.get('REORGANIZATION'))} | - |"
        )
    bad = {f"{m}/{s}": r["violations"] for (m, s), r in res.items() if r["violations"]}
    lost = {
        f"{m}/{s}"
        for (m, s), r in res.items()
        if r["ops_unique"] != r["ops_total"] or r["ops_executed"] != r["ops_total"]
    }
    lines += [
        "",
        "Executed records: "
        + ("all valid (check_schedule, allow_spares=True)" if not bad else f"violations {bad}")
        + ("; every operation executed exactly once." if not lost else f"; ops lost in {lost}"),
        "",
    ]


def sweep(args, prepared, lines, out) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fracs = [(i + 0.5) / args.points for i in range(args.points)]
    lines += [
        "## Sweep: failure time x strategy",
        "",
        f"Failure at the end of the operation running at {', '.join(f'{f:.0%}' for f in fracs)} "
        f"of the planned makespan; fixed re-plan charge {args.charge_s:g} s, re-plan budget "
        f"{args.replan_limit:g} s. AUTO is within 1 % of the better fixed strategy when its "
        "completion <= 1.01 x min(LOCAL_FIX, REORGANIZATION).",
        "",
    ]
    ok_total = n_total = 0
    for name in args.sweep_cases:
        case_dir, case, schedule = prepared[name]
        rows = []
        for f in fracs:
            op, station, unit, end = failure_at(schedule, f)
            r = {s: run_one(case_dir, case, schedule, op, unit, s, args.opts) for s in STRATEGIES}
            rows.append(
                {
                    "fraction": f,
                    "operation": op,
                    "unit": unit,
                    "station": station,
                    "failure_s": end,
                    "runs": r,
                }
            )
            print(name, f"{f:.2f}", {s: r[s]["completion_s"] for s in r}, file=sys.stderr)
        out["sweep"][name] = {"normal_s": schedule.makespan_s, "points": rows}
        lines += [
            f"### {name} (planned makespan {schedule.makespan_s:.1f} s)",
            "",
            "| failure at | unit @ station | LOCAL_FIX [s] | REORGANIZATION [s] | AUTO [s] | "
            "AUTO chose | predicted LF / RO [s] | better | AUTO within 1 % | checker |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        xs, lf, ro, au = [], [], [], []
        for p in rows:
            r = p["runs"]
            c = {s: r[s]["completion_s"] for s in STRATEGIES}
            fixed = [v for v in (c["LOCAL_FIX"], c["REORGANIZATION"]) if v is not None]
            best = min(fixed) if fixed else None
            ok = best is not None and c["AUTO"] is not None and c["AUTO"] <= 1.01 * best + 1e-6
            ok_total += ok
            n_total += 1
            better = (
                "tie"
                if c["LOCAL_FIX"] == c["REORGANIZATION"]
                else "LF"
                if (c["LOCAL_FIX"] or 1e18) < (c["REORGANIZATION"] or 1e18)
                else "RO"
            )
            pred = r["AUTO"]["predicted"] or {}
            viol = sorted({v for s in STRATEGIES for v in r[s]["violations"]})
            lost = any(r[s]["ops_unique"] != r[s]["ops_total"] for s in STRATEGIES)
            lines.append(
                f"| {p['failure_s']:.1f} ({p['fraction']:.0%}) | {p['unit']} @ {p['station']} | "
                f"{fmt(c['LOCAL_FIX'])} | {fmt(c['REORGANIZATION'])} | {fmt(c['AUTO'])} | "
                f"{r['AUTO']['applied']} | {fmt(pred.get('LOCAL_FIX'))} / "
                f"{fmt(pred.get('REORGANIZATION'))} | {better} | {'yes' if ok else 'NO'} | "
                + ("valid" if not viol else ", ".join(viol))
                + (" LOST OPS" if lost else "")
                + " |"
            )
            xs.append(p["failure_s"])
            lf.append(c["LOCAL_FIX"])
            ro.append(c["REORGANIZATION"])
            au.append(c["AUTO"])
        lines.append("")
        fig, ax = plt.subplots(figsize=(7.5, 4.2))
        ax.axhline(schedule.makespan_s, color="0.6", ls=":", label="no failure (plan)")
        ax.plot(xs, lf, "o-", color="tab:orange", label="LOCAL_FIX")
        ax.plot(xs, ro, "s-", color="tab:blue", label="REORGANIZATION")
        ax.plot(xs, au, "x--", color="tab:green", ms=9, label="AUTO")
        ax.set_xlabel("failure time [s] (end of the operation running then)")
        ax.set_ylabel("completion time [s]")
        ax.set_title(f"{name}: completion after one equipment failure")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        png = RESULTS / f"disruption_sweep_{name}.png"
        fig.tight_layout()
        fig.savefig(png, dpi=110)
        plt.close(fig)
        lines += [f"![{name} sweep]({png.name})", ""]
    share = ok_total / n_total if n_total else 0.0
    out["auto_within_1pct"] = {"ok": ok_total, "points": n_total, "share": share}
    lines += [
        f"**AUTO within 1 % of the better fixed strategy at {ok_total} of {n_total} points "
        f"({share:.0%}).**",
        "",
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan-limit", type=float, default=15.0, help="initial plan seconds")
    ap.add_argument("--replan-limit", type=float, default=10.0, help="re-plan seconds")
    ap.add_argument(
        "--charge-s",
        type=float,
        default=None,
        help="fixed charge per re-plan (default: the re-plan budget)",
    )
    ap.add_argument("--charge-factor", type=float, default=1.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--table-cases", nargs="*", default=["l3", "h3"])
    ap.add_argument("--sweep-cases", nargs="*", default=["l3", "h3", "h7"])
    ap.add_argument("--work", default=None, help="folder for the generated cases")
    args = ap.parse_args(argv)
    if args.charge_s is None:
        args.charge_s = args.replan_limit
    args.opts = {
        "replan_limit_s": args.replan_limit,
        "threads": args.threads,
        "seed": 0,
        "charge_factor": args.charge_factor,
        "charge_s": args.charge_s,
    }
    work = Path(args.work) if args.work else Path(tempfile.gettempdir()) / "lmas-disruption-bench"
    work.mkdir(parents=True, exist_ok=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    prepared = {
        n: prepare(n, work, args.plan_limit, args.threads)
        for n in dict.fromkeys([*args.table_cases, *args.sweep_cases])
    }
    out = {
        "settings": {k: v for k, v in vars(args).items() if k != "opts"},
        "table18": {},
        "sweep": {},
    }
    lines = [
        "# Disruption benchmark (UC2)",
        "",
        "Generated by `bench/disruption.py` (cases of generator seed 0; initial plan "
        f"{args.plan_limit:g} s, CP-SAT, {args.threads} threads, 2 shared cores). A failure of "
        "one equipment unit is injected at the end of an operation (the operation finishes "
        "first, SA21) and handled by the switch mechanism holon with LOCAL_FIX (a spare of the "
        "unit's type comes and the station re-sets up), REORGANIZATION (re-plan from the state "
        "without the failed unit, the planning time charged to the clock) or AUTO (both "
        "predicted, the earlier taken: the re-plan's makespan, and the local fix simulated "
        "forward on a fresh in-memory store replaying the run).",
        "",
    ]
    if args.table_cases:
        table18(args, prepared, lines, out)
    if args.sweep_cases and args.points:
        sweep(args, prepared, lines, out)
    lines += NOTES
    lines.append(f"Total wall time {time.perf_counter() - t0:.0f} s.")
    (RESULTS / "disruption.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (RESULTS / "disruption.json").write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
