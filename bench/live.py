"""Orders arriving while the plan runs: `append`, `insert`, `replan` and `auto` compared.

Part 1 (offline, `run_schedule` as `lmas run --order` does): on h3, h7 and h9 (generator
seed 0, each planned once with `--plan-limit`), for each of `--seeds` seeds, 3-6 orders of
one assembly each (type, priority 1-3 drawn) arrive as a seeded Poisson stream over the
first 60 % of the planned makespan: the stream conditioned on that many arrivals, i.e.
sorted uniform times. Each order is due one average flow time of the initial plan after it
arrives. Every mode runs the same arrivals; each re-plan gets `--live-limit` seconds and is
charged its wall time on the simulated clock (the run stands while it plans, as a run
stepped as fast as possible does). Measured: the final completion, the new orders' mean
and max tardiness, churn per re-plan, planning wall time per arrival, and every executed
record checked by the checker (`lmas check-schedule`'s rules).

`auto` plans both `insert` and `replan` from the same state at each arrival and takes the
better by the objective; the table says how often its choice was within 1 % of the better
of the two predictions (by construction) and, across runs, how often auto's final
completion was within 1 % of the better of the `insert` and `replan` runs' (not by
construction: the runs' states part after the first arrival).

Part 2 (`--service-case`, default h9): a real `lmas serve` on a temp store, the case planned
and run paced; `--service-orders` orders are posted one after the other while it runs.
The server runs with its own defaults (live time limit, `auto` unless `--service-mode`);
the client polls the job 10 times a second (a tighter loop is load on the server it
measures). Measured: how long `POST /orders` takes to answer (202) and how long from the
POST until the job is done, i.e. the new plan is in force and every holon holds its new
schedule.

    .venv/bin/python bench/live.py                      # everything (about 20 min)
    .venv/bin/python bench/live.py --cases h3 --seeds 2 --service-orders 3   # a quick look

Writes bench/results/live.md and live.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import reliability  # bench/reliability.py: the same way to start a server
from disruption import prepare  # bench/disruption.py: the generated cases and their plans

from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.live_replan import APPEND, AUTO, INSERT, REPLAN
from lmas_kg.service.run_case import OrderArrival, run_schedule

RESULTS = Path(__file__).parent / "results"
MODES = (APPEND, INSERT, REPLAN, AUTO)
WITHIN = 0.01  # auto "within 1 %"


# -- the arrivals -------------------------------------------------------------------------------


def mean_flow_s(schedule: Schedule) -> float:
    """The average assembly's time from its first operation's start to its last's end."""
    spans: dict[str, list[float]] = {}
    for o in schedule.operations:
        s = spans.setdefault(o.assembly, [o.start_s, o.end_s])
        s[0], s[1] = min(s[0], o.start_s), max(s[1], o.end_s)
    return statistics.mean(e - s for s, e in spans.values())


def arrivals(case: Case, schedule: Schedule, seed: int) -> list[OrderArrival]:
    """3-6 one-assembly orders over the first 60 % of the plan (see module doc)."""
    rng = random.Random(seed)
    makespan = schedule.makespan_s or 0.0
    n = rng.randint(3, 6)
    times = sorted(rng.uniform(0.0, 0.6 * makespan) for _ in range(n))
    due_after = mean_flow_s(schedule)
    types = sorted(a.id for a in case.assembly_types)
    out = []
    for i, at in enumerate(times):
        order = {
            "id": f"LIVE_{seed}_{i}",
            "items": [{"assembly_type": rng.choice(types), "quantity": 1}],
            "earliest_start_s": 0.0,
            "latest_finish_s": round(at + due_after, 1),
            "priority": rng.randint(1, 3),
        }
        out.append(OrderArrival(f"live-{i}.json", {"orders": [order]}, round(at, 1)))
    return out


# -- part 1: the modes offline ------------------------------------------------------------------


def run_mode(
    case_dir: Path, schedule: Schedule, orders: list[OrderArrival], mode: str, args: Any
) -> dict[str, Any]:
    store = KnowledgeStore()
    case = load_case(store, case_dir)
    t0 = time.perf_counter()
    live = {"mode": mode, "time_limit_s": args.live_limit, "threads": args.threads,
            "charge_factor": 1.0, "seed": 0}  # fmt: skip
    rec = run_schedule(store, case, schedule, orders=orders, live=live)
    wall = time.perf_counter() - t0
    from lmas_kg.knowledge.loading import read_case

    full = read_case(store)
    violations = check_schedule(full, rec.executed, allow_spares=True)
    done: dict[str, float] = {}
    for o in rec.executed.operations:
        done[o.order] = max(done.get(o.order, 0.0), o.end_s)
    due = {o.id: o.latest_finish_s for o in full.orders.orders}
    late = [max(0.0, done[i] - d) for i, d in due.items() if d is not None and i in done]
    wanted = sum(len(full.assembly_type(a.assembly_type).operations) for a in full.assemblies())
    replans = rec.extra.get("live_replans", [])
    return {
        "mode": mode,
        "completion_s": rec.executed_completion_s,
        "mean_tardiness_s": statistics.mean(late) if late else 0.0,
        "max_tardiness_s": max(late, default=0.0),
        "churn": [r["churn"] for r in replans],
        "planning_wall_s": [r["planning_wall_s"] for r in replans],
        "chosen": [r.get("chosen") for r in replans],
        "predicted": [r.get("predicted") for r in replans],
        "violations": sorted({v.rule for v in violations}),
        "ops_done": len(rec.executed.operations),
        "ops_wanted": wanted,
        "wall_s": round(wall, 2),
    }


def part1(args: Any, work: Path) -> list[dict[str, Any]]:
    rows = []
    for name in args.cases:
        case_dir, case, schedule = prepare(name, work, args.plan_limit, args.threads)
        for seed in range(args.seeds):
            orders = arrivals(case, schedule, seed)
            for mode in MODES:
                r = run_mode(case_dir, schedule, orders, mode, args)
                r |= {"case": name, "seed": seed, "arrivals": [o.at_s for o in orders],
                      "planned_s": schedule.makespan_s}  # fmt: skip
                rows.append(r)
                print(
                    f"{name} seed {seed} {mode:7s} completion {r['completion_s']:.1f} "
                    f"tardiness {r['mean_tardiness_s']:.1f} churn {r['churn']} "
                    f"wall {r['planning_wall_s']} {r['violations'] or 'valid'}",
                    flush=True,
                )
    return rows


def auto_choices(rows: list[dict[str, Any]]) -> tuple[int, int]:
    """(auto's choices within 1 % of the better prediction, arrivals)."""
    good = total = 0
    for r in rows:
        if r["mode"] != AUTO:
            continue
        for p in r["predicted"]:
            if not p:
                continue
            total += 1
            values = {m: v[-1] for m, v in p.items()}
            best = min(values.values())
            chosen = min(values, key=lambda m: (values[m], m != INSERT))
            good += values[chosen] <= best * (1 + WITHIN)
    return good, total


def auto_runs(rows: list[dict[str, Any]]) -> tuple[int, int]:
    """(runs where auto's completion is within 1 % of the better of insert's and replan's
    runs, runs)."""
    by = {(r["case"], r["seed"], r["mode"]): r["completion_s"] for r in rows}
    good = total = 0
    for (c, s, m), v in by.items():
        if m != AUTO:
            continue
        total += 1
        good += v <= min(by[(c, s, INSERT)], by[(c, s, REPLAN)]) * (1 + WITHIN)
    return good, total


# -- part 2: the service ------------------------------------------------------------------------


def part2(args: Any, work: Path) -> dict[str, Any]:
    _, case, schedule = prepare(args.service_case, work, args.plan_limit, args.threads)
    types = sorted(a.id for a in case.assembly_types)
    with tempfile.TemporaryDirectory() as tmp:
        process, url = reliability.spawn_server(
            Path(tmp) / "store", plan_time_limit_s=args.plan_limit, plan_threads=args.threads,
            live_mode=args.service_mode,  # the service's own live time limit
        )  # fmt: skip
        try:
            return _post_orders(url, args, types, schedule)
        finally:
            process.terminate()
            process.wait(30)


def _post_orders(url: str, args: Any, types: list[str], schedule: Schedule) -> dict[str, Any]:
    posts, in_force, makespans, lives = [], [], [], []
    with httpx.Client(base_url=url, timeout=120) as c:
        body = {"case": args.service_case, "seed": 0}
        c.post("/knowledge/generate", json=body).raise_for_status()
        c.post("/schedule/load", json=schedule.to_json()).raise_for_status()
        speed = (schedule.makespan_s or 1.0) / args.service_window_s
        c.post("/simulation/start", json={"speed": speed}).raise_for_status()
        rng = random.Random(0)
        for i in range(args.service_orders):
            item = {"assembly_type": rng.choice(types), "quantity": 1}
            order = {"orders": [{"id": f"SVC_{i}", "earliest_start_s": 0.0, "items": [item]}]}
            t0 = time.perf_counter()
            res = c.post("/orders", json=order)
            posts.append(time.perf_counter() - t0)
            res.raise_for_status()
            job = res.json()["job"]["id"]
            while True:
                j = c.get(f"/jobs/{job}").json()
                if j["status"] not in ("queued", "running"):
                    break
                time.sleep(0.1)  # a client polling 10 times a second
            in_force.append(time.perf_counter() - t0)
            if j["status"] != "done" or not j["result"].get("live"):
                raise RuntimeError(f"order {i}: job {j['status']}: {j.get('error')}")
            makespans.append(j["result"]["makespan_s"])
            live = j["result"]["live"]
            seen = {k: live.get(k) for k in ("chosen", "attempts", "planning_wall_s")}
            seen |= {k: j[k][11:23] for k in ("created_at", "started_at", "finished_at")}
            lives.append(seen)
            print(f"order {i}: POST {posts[-1]:.3f} s, in force {in_force[-1]:.2f} s, {seen}")
            time.sleep(rng.expovariate(1 / args.service_gap_s))
        sim = c.get("/simulation").json()
    return {
        "case": args.service_case,
        "speed": round(speed, 2),
        "orders": args.service_orders,
        "post_s": posts,
        "in_force_s": in_force,
        "makespans": makespans,
        "live": lives,
        "simulation_state": sim.get("state"),
    }


# -- the report -------------------------------------------------------------------------------


def pct(xs: list[float], p: float) -> float:
    s = sorted(xs)
    k = (len(s) - 1) * p
    lo, hi = int(k), min(int(k) + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def markdown(rows: list[dict[str, Any]], service: dict[str, Any] | None, args: Any) -> str:
    out = [
        "# Live orders benchmark",
        "",
        f"Generated by `bench/live.py` ({platform.node()}, 2 shared cores): initial plans "
        f"{args.plan_limit:g} s, live re-plans {args.live_limit:g} s on {args.threads} threads, "
        "charged their wall time. See the script's docstring for the arrivals.",
        "",
        "## Modes per case (means over the seeds)",
        "",
        "| case | mode | final completion [s] | mean tardiness [s] | max tardiness [s] "
        "| churn per re-plan | planning wall per arrival [s] | checker |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in args.cases:
        for mode in MODES:
            rs = [r for r in rows if r["case"] == name and r["mode"] == mode]
            if not rs:
                continue
            churn = [c for r in rs for c in r["churn"] if c is not None]
            wall = [w for r in rs for w in r["planning_wall_s"]]
            bad = sorted({v for r in rs for v in r["violations"]})
            incomplete = sum(r["ops_done"] != r["ops_wanted"] for r in rs)
            check = "valid" if not bad and not incomplete else f"{bad} {incomplete} incomplete"
            out.append(
                f"| {name} | {mode} | {statistics.mean(r['completion_s'] for r in rs):.1f} "
                f"| {statistics.mean(r['mean_tardiness_s'] for r in rs):.1f} "
                f"| {max(r['max_tardiness_s'] for r in rs):.1f} "
                f"| {statistics.mean(churn) if churn else 0:.1f} "
                f"| {statistics.mean(wall):.2f} (max {max(wall):.2f}) | {check} |"
            )
    good, total = auto_choices(rows)
    rgood, rtotal = auto_runs(rows)
    out += ["", "## auto", ""]
    out.append(f"- auto's choice within 1 % of the better prediction of insert and replan: "
               f"{good} of {total} arrivals (by construction: it plans both).")  # fmt: skip
    out.append(f"- auto's final completion within 1 % of the better of the insert and replan "
               f"runs: {rgood} of {rtotal} runs.")  # fmt: skip
    wins = {m: 0 for m in (REPLAN, AUTO)}
    for name in args.cases:
        base = [r["completion_s"] for r in rows if r["case"] == name and r["mode"] == APPEND]
        for m in wins:
            mine = [r["completion_s"] for r in rows if r["case"] == name and r["mode"] == m]
            if base and mine and statistics.mean(mine) < statistics.mean(base):
                wins[m] += 1
    out.append(f"- better than append on mean completion: replan in {wins[REPLAN]} of "
               f"{len(args.cases)} cases, auto in {wins[AUTO]} of {len(args.cases)}.")  # fmt: skip
    chosen = [c for r in rows if r["mode"] == AUTO for c in r["chosen"]]
    out.append(f"- auto chose insert {chosen.count(INSERT)} and replan {chosen.count(REPLAN)} "
               "times.")  # fmt: skip
    if service is not None:
        p, f = service["post_s"], service["in_force_s"]
        out += [
            "",
            f"## The service ({service['case']}, paced at {service['speed']}x, "
            f"{service['orders']} orders posted while it runs, the service's defaults)",
            "",
            "| figure | p50 | p95 | max |",
            "|---|---|---|---|",
            f"| POST /orders answered [ms] | {1000 * pct(p, 0.5):.0f} | {1000 * pct(p, 0.95):.0f} "
            f"| {1000 * max(p):.0f} |",
            f"| POST to new plan in force, holons updated [s] | {pct(f, 0.5):.2f} "
            f"| {pct(f, 0.95):.2f} | {max(f):.2f} |",
            "",
            f"The run was still `{service['simulation_state']}` after the last order.",
        ]
    return "\n".join(out) + "\n"


def kept_from_last_run(
    rows: list[dict[str, Any]], service: dict[str, Any] | None, args: Any
) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """A part not run this time (`--cases` with no case, `--no-service`) keeps its figures
    from the last live.json, so that the two parts can be run at different times."""
    last_file = RESULTS / "live.json"
    last = json.loads(last_file.read_text()) if last_file.exists() else {}
    if not rows:
        rows = last.get("rows", [])
        args.cases = list(dict.fromkeys(r["case"] for r in rows))
    if service is None:
        service = last.get("service")
    return rows, service


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="*", default=["h3", "h7", "h9"])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--plan-limit", type=float, default=30.0)
    ap.add_argument("--live-limit", type=float, default=3.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--service-case", default="h9")
    ap.add_argument("--service-orders", type=int, default=20)
    ap.add_argument("--service-mode", default=AUTO)
    ap.add_argument("--service-window-s", type=float, default=600.0,
                    help="the paced run lasts about this many wall seconds")  # fmt: skip
    ap.add_argument("--service-gap-s", type=float, default=4.0,
                    help="mean wall seconds between orders (exponential)")  # fmt: skip
    ap.add_argument("--work", default=None, help="folder for the generated cases")
    ap.add_argument("--no-service", action="store_true")
    args = ap.parse_args(argv)
    work = Path(args.work) if args.work else Path(tempfile.gettempdir()) / "lmas-bench-cases"
    work.mkdir(parents=True, exist_ok=True)
    rows = part1(args, work) if args.cases else []
    service = None if args.no_service else part2(args, work)
    RESULTS.mkdir(exist_ok=True)
    rows, service = kept_from_last_run(rows, service, args)
    (RESULTS / "live.json").write_text(json.dumps({"rows": rows, "service": service}, indent=1))
    text = markdown(rows, service, args)
    (RESULTS / "live.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
