"""Planning at scale: the planner beside a plain CP-SAT model as the cases grow and change shape.

The cases, all from `lmas_kg.generator` at seed 0 (generated once into `--cases-dir`,
each validated with the rules of `lmas validate` and asserted to be what its name says):

- `h9x2`, `h9x4`, `h9x8`: h9's product mix (2 x A_3, 3 x B_2, C_1) times 2, 4, 8 (214,
  428, 856 operations), h9's tuple <32,47,8>;
- `h9x4-8-12-4`, `h9x4-64-47-16`: the x4 mix with h7's tuple <8,12,4>, and with
  <64,47,16> (twice h9's station types and stations);
- `jobshop`: the x2 mix on a classic job shop, <51,1,51>: K = 1, every station type one
  machine (one unit of a type of its own, the generator's `equipment="dedicated"`)
  offering one operation type, each operation type on one machine; no setup, every trip
  under 0.1 s (all speeds 100 km/s);
- `flexjobshop`: the x2 mix on a flexible job shop, <64,3,64>: 64 such machines offering 3
  operation types each (3.8 machines per operation type on average); no setup, no travel;
- `distinct24`: the x4 mix as 24 distinct single-unit products (`distinct_products`: no
  two assemblies share an operation type, 428 operation types), <32,47,8>;
- `h9x16`: the mix times 16, 1712 operations, <32,47,8>: run at the largest limit only
  (does it plan within the machine's memory).
Any name of the form `<benchmark case>x<N>[-S-K-L]` works too (e.g. `h7x2`).

Per case and time limit (`--limits`, default 10,30,60 s), two separate processes, each
with `--threads`:
- **the planner**: `lmas plan CASE --time-limit T --threads N -o FILE` (so loading and
  validating the case into the store counts too). Measured: its wall time against the
  limit, its peak memory (the child's `ru_maxrss`, `os.wait4`), the first feasible plan
  (`extra.search.first_solution_s`, from the planner's start; and from the process's start,
  the first progress line with an incumbent), the makespan, the lower bound with the part
  that gives it, the gap;
- **the plain CP-SAT model** (`bench/plain_cpsat.py`: every operation a station of its
  own, travel and setup as fixed allowances): the same limit and threads, the same
  figures but the bound (CP-SAT's bound of that model bounds the model, not the problem).
Every schedule of both is checked with `check_schedule` (the rules of `lmas
check-schedule`). The targets (issue 16) are judged at the largest limit.

    .venv/bin/python bench/planning_scale.py [--limits 10,30,60] [--cases h9x2,jobshop]
        [--threads 2] [--out DIR] [--cases-dir DIR] [--quick]

`--quick` runs limits of 2 and 4 s (a test of the bench, not a measurement). Writes
`DIR/planning_scale.md` and `.json` (default `bench/results`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from execution_scale import params as mix_params  # bench/execution_scale.py: h9 x N

from lmas_kg.generator.generate import generate
from lmas_kg.generator.params import DEFAULT_SPEEDS, GeneratorError, GeneratorParams
from lmas_kg.knowledge.case import Case, read_json_files
from lmas_kg.knowledge.validation import validate_case_dir
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule

HERE = Path(__file__).resolve()
RESULTS = HERE.parent / "results"
PLAIN = HERE.parent / "plain_cpsat.py"
CASES = (
    "h9x2", "h9x4", "h9x8", "h9x4-8-12-4", "h9x4-64-47-16",
    "jobshop", "flexjobshop", "distinct24", "h9x16",
)  # fmt: skip
LARGEST_ONLY = {"h9x16"}  # planned at the largest limit only (the memory question)
FAST = tuple((kind, 100_000.0) for kind, _ in DEFAULT_SPEEDS)  # every trip under 0.1 s
GiB = 1024**3
_INCUMBENT = re.compile(r"incumbent (\d[\d.]*) s")


# -- the cases ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ScaleCase:
    name: str
    params: GeneratorParams
    shape: str  # one line for the table


def _tuple(p: GeneratorParams, s: int, k: int, l_: int) -> GeneratorParams:
    return dataclasses.replace(p, station_types=s, max_ops_per_station=k, max_stations=l_)


def _machines(s: int, k: int) -> GeneratorParams:
    """The x2 mix on S one-unit machines offering K operation types each, no setup, no travel."""
    return dataclasses.replace(
        _tuple(mix_params("h9x2"), s, k, s),
        equipment="dedicated",
        setup_time_min_s=0.0,
        setup_time_max_s=0.0,
        speeds=FAST,
    )


def scale_case(name: str) -> ScaleCase:
    """The case `name` of the module docstring's table."""
    if name == "jobshop":
        return ScaleCase(name, _machines(51, 1), "job shop: K = 1, one machine per operation type")
    if name == "flexjobshop":
        return ScaleCase(name, _machines(64, 3), "flexible job shop: 64 one-unit machines")
    if name == "distinct24":
        p = dataclasses.replace(mix_params("h9x4"), distinct_products=True)
        return ScaleCase(name, p, "24 distinct single-unit products")
    base, _, tup = name.partition("-")
    p = mix_params(base)
    if tup:
        s, k, l_ = (int(x) for x in tup.split("-"))
        p = _tuple(p, s, k, l_)
    return ScaleCase(name, p, f"h9's mix x {base.partition('x')[2]}")


def assert_shape(sc: ScaleCase, case: Case) -> None:
    """The case is what its name says (AssertionError if not)."""
    p = sc.params
    ops = sum(len(case.assembly_type(a.assembly_type).operations) for a in case.assemblies())
    factor = {"jobshop": 2, "flexjobshop": 2, "distinct24": 4}.get(sc.name)
    factor = factor or int(sc.name.split("-")[0].partition("x")[2])
    assert ops == 107 * factor, (sc.name, ops)
    assert len(case.station_types) == p.station_types
    offered = Counter(c.operation_type for st in case.station_types for c in st.capabilities)
    if p.equipment == "dedicated":
        units = Counter(u.equipment_type for u in case.equipment)
        for st in case.station_types:
            assert st.setup_time_s == 0.0 and len(st.capabilities) == p.max_ops_per_station
            (req,) = st.equipment  # one unit of a type of its own, which has one unit
            assert req.count == 1 and units[req.equipment_type] == 1
        assert all(e.speed_m_s >= 1000.0 for e in case.equipment_types)
        if p.max_ops_per_station == 1:  # every operation type on exactly one machine
            assert set(offered.values()) == {1}
    if p.distinct_products:
        items = case.orders.orders[0].items
        assert len(items) == 24 and all(i.quantity == 1 for i in items)
        assert len(offered) == ops  # no operation type shared between two assemblies


def prepare(name: str, folder: Path) -> Path:
    """The case's folder, generated once, validated and its shape asserted."""
    sc = scale_case(name)
    case_dir = folder / name
    if not case_dir.exists():
        generate(sc.params, 0, name=name).write(case_dir)
    violations = validate_case_dir(case_dir)
    assert not violations, f"{name}: {violations[:3]}"
    assert_shape(sc, Case.from_json_files(read_json_files(case_dir), name=name))
    return case_dir


# -- one measured process -----------------------------------------------------------------


def measured(cmd: list[str]) -> dict[str, Any]:
    """Run `cmd`; its wall time, peak memory (its own `ru_maxrss`), exit code, and when its
    stderr first showed an incumbent (seconds from the start), with the stderr's tail."""
    t0 = time.monotonic()
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=HERE.parents[1]
    )
    first: float | None = None
    tail: list[str] = []
    assert proc.stderr is not None
    for line in proc.stderr:
        if first is None and _INCUMBENT.search(line):
            first = time.monotonic() - t0
        tail = [*tail[-9:], line.rstrip()]
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {
        "wall_s": round(time.monotonic() - t0, 3),
        "peak_mib": round(usage.ru_maxrss / 1024, 1),  # KiB on Linux
        "exit": proc.returncode,
        "first_incumbent_from_start_s": None if first is None else round(first, 3),
        "stderr_tail": tail if proc.returncode else [],
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def checked(case: Case, out: Path) -> tuple[Schedule | None, list[str]]:
    if not out.exists():
        return None, ["no schedule written"]
    schedule = Schedule.read(out)
    if not schedule.operations:
        return schedule, [f"no schedule ({schedule.status})"]
    return schedule, [str(v) for v in check_schedule(case, schedule)]


def run_planner(case_dir: Path, case: Case, limit: float, threads: int) -> dict[str, Any]:
    out = case_dir / f"planner-{limit:g}.json"
    out.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "lmas_kg.cli", "plan", str(case_dir), "--time-limit",
           f"{limit:g}", "--threads", str(threads), "-o", str(out)]  # fmt: skip
    row = measured(cmd)
    schedule, violations = checked(case, out)
    search = schedule.extra.get("search", {}) if schedule else {}
    parts = search.get("bounds") or {}
    best = max(parts.values(), default=None)
    return row | {
        "status": schedule.status if schedule else None,
        "makespan_s": schedule.makespan_s if schedule else None,
        "lower_bound_s": schedule.lower_bound_s if schedule else None,
        "gap": schedule.gap if schedule else None,
        "bound_from": next((k for k, v in parts.items() if v == best), None),
        "first_solution_s": search.get("first_solution_s"),
        "plan_s": schedule.solve_time_s if schedule else None,
        "stations": len(schedule.stations) if schedule else None,
        "violations": violations[:10],
    }


def run_plain(case_dir: Path, case: Case, limit: float, threads: int) -> dict[str, Any]:
    out = case_dir / f"plain-{limit:g}.json"
    out.unlink(missing_ok=True)
    cmd = [sys.executable, str(PLAIN), str(case_dir), "--time-limit", f"{limit:g}",
           "--threads", str(threads), "-o", str(out)]  # fmt: skip
    row = measured(cmd)
    schedule, violations = checked(case, out)
    figures = schedule.extra.get("plain", {}) if schedule else {}
    return row | {
        "status": schedule.status if schedule else None,
        "makespan_s": schedule.makespan_s if schedule else None,
        "model_makespan_s": figures.get("model_makespan_s"),
        "cp_status": figures.get("cp_status"),
        "first_solution_s": figures.get("first_solution_s"),
        "build_s": figures.get("build_s"),
        "violations": violations[:10],
    }


# -- the report ---------------------------------------------------------------------------


def _f(x: float | None, spec: str = ".1f") -> str:
    return "-" if x is None else format(x, spec)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.2f} %"


def _check(r: dict[str, Any]) -> str:
    if r["exit"]:
        last = r["stderr_tail"][-1] if r["stderr_tail"] else ""
        return f"exit {r['exit']}: {last}".replace("|", "/")
    if r["makespan_s"] is None:
        return r["violations"][0] if r["violations"] else "no schedule"
    return "valid" if not r["violations"] else f"{len(r['violations'])}+ violations"


def case_table(c: dict[str, Any]) -> list[str]:
    lines = [
        f"### {c['case']}: {c['shape']}, {c['operations']} operations, tuple {c['tuple']}",
        "",
        "| limit [s] | planner makespan [s] | lower bound [s] | gap | bound from "
        "| first feasible [s] (planner / process) | peak [MiB] | wall [s] (x limit) "
        "| in `plan` [s] | checker "
        "| plain makespan [s] | plain first [s] | plain peak [MiB] | plain wall [s] "
        "| plain checker |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in c["runs"]:
        p, q, t = run["planner"], run["plain"], run["limit_s"]
        lines.append(
            f"| {t:g} | {_f(p['makespan_s'])} | {_f(p['lower_bound_s'])} | {_pct(p['gap'])} "
            f"| {p['bound_from'] or '-'} | {_f(p['first_solution_s'], '.2f')} / "
            f"{_f(p['first_incumbent_from_start_s'], '.2f')} | {p['peak_mib']:,.0f} "
            f"| {p['wall_s']:.1f} ({p['wall_s'] / t:.2f}) | {_f(p.get('plan_s'))} | {_check(p)} "
            f"| {_f(q['makespan_s'])} | {_f(q['first_solution_s'], '.2f')} "
            f"| {q['peak_mib']:,.0f} | {q['wall_s']:.1f} | {_check(q)} |"
        )
    return [*lines, ""]


def targets(cases: list[dict[str, Any]], limit: float) -> list[str]:
    """The issue's targets, judged on the runs at `limit`."""
    at = [(c, r) for c in cases for r in c["runs"] if r["limit_s"] == limit]
    if not at:
        return []

    def verdict(ok: bool | None) -> str:
        return "reported" if ok is None else "met" if ok else "**missed**"

    rows: list[tuple[str, bool | None, str]] = []
    for clock, key in (
        ("planner", "first_solution_s"),
        ("process", "first_incumbent_from_start_s"),
    ):
        late = [
            f"{c['case']} ({_f(r['planner'][key], '.2f')})"
            for c, r in at
            if r["planner"][key] is None or r["planner"][key] > 5.0
        ]
        rows.append(
            (f"a feasible plan within 5 s on every case ({clock}'s clock)", not late,
             ", ".join(late) or "-")
        )  # fmt: skip
    over = [
        f"{c['case']} ({r['planner']['wall_s'] / limit:.2f})"
        for c, r in at
        if r["planner"]["wall_s"] > 1.05 * limit
    ]
    rows.append(
        (f"the `lmas plan` process within {1.05 * limit:g} s", not over, ", ".join(over) or "-")
    )
    worse = [
        c["case"]
        for c, r in at
        if r["planner"]["makespan_s"] is None
        or (r["plain"]["makespan_s"] is not None
            and r["planner"]["makespan_s"] > r["plain"]["makespan_s"])
    ]  # fmt: skip
    none = [c["case"] for c, r in at if r["plain"]["makespan_s"] is None]
    detail = ", ".join(worse) or "-"
    if none:
        detail += f" (the plain model found no plan on {', '.join(none)})"
    rows.append(("makespan <= the plain CP-SAT model's", not worse, detail))
    wide = [
        f"{c['case']} ({_pct(r['planner']['gap'])})"
        for c, r in at
        if c["operations"] <= 428 and (r["planner"]["gap"] is None or r["planner"]["gap"] > 0.05)
    ]
    rows.append(("gap <= 5 % up to 428 operations", not wide, ", ".join(wide) or "-"))
    big = [f"{c['case']}: {_pct(r['planner']['gap'])}" for c, r in at if c["operations"] > 428]
    rows.append(("gap beyond 428 operations", None, ", ".join(big) or "-"))
    x8 = [r["planner"]["peak_mib"] for c, r in at if c["case"] == "h9x8"]
    if x8:
        rows.append(("peak memory <= 4 GiB on x8", x8[0] * 2**20 <= 4 * GiB, f"{x8[0]:,.0f} MiB"))
    x16 = [r["planner"] for c, r in at if c["case"] == "h9x16"]
    if x16:
        ok = x16[0]["makespan_s"] is not None and not x16[0]["violations"]
        rows.append(("x16 planned within the machine's memory", ok,
                     f"{x16[0]['peak_mib']:,.0f} MiB, {_check(x16[0])}"))  # fmt: skip
    invalid = [
        f"{c['case']} {who}"
        for c, r in at
        for who in ("planner", "plain")
        if r[who]["makespan_s"] is not None and r[who]["violations"]
    ]
    rows.append(("every schedule passes the checker", not invalid, ", ".join(invalid) or "-"))
    lines = [f"## Targets at {limit:g} s", "", "| target | verdict | cases |", "|---|---|---|"]
    lines += [f"| {t} | {verdict(ok)} | {detail} |" for t, ok, detail in rows]
    return [*lines, ""]


def report(
    cases: list[dict[str, Any]], limits: list[float], threads: int, quick: bool = False
) -> str:
    loads = [r[w]["load_avg_1min"] for c in cases for r in c["runs"] for w in ("planner", "plain")]
    lines = [
        "# Planning at scale",
        "",
        "Generated by `bench/planning_scale.py` (its docstring says what each case is and "
        f"what is measured): generator seed 0, limits {', '.join(f'{t:g}' for t in limits)} s, "
        f"{threads} threads, each run a process of its own. The planner is `lmas plan` "
        "(loading and validating the case included); the plain model is "
        "`bench/plain_cpsat.py`, CP-SAT alone on an interval model where every operation "
        "forms a station of its own and travel and setup are fixed allowances. Its plans are "
        "real schedules: converted by the planner's `realise` step and checked like the "
        "planner's, so both makespans are of valid schedules. Gap = (makespan - lower bound) "
        "/ makespan, the bound the planner's (`bound from` names its part). First feasible: "
        "from the planner's start (its `search.first_solution_s`) / from the process's start "
        "(the first progress line with an incumbent).",
        "",
    ]
    if quick:
        lines += ["**`--quick`: tiny limits, a test of the bench, not a measurement.**", ""]
    if loads:
        lines += [
            f"Machine: 2 cores shared with other work; 1-min load at the end of the runs "
            f"{min(loads):.1f}-{max(loads):.1f}.",
            "",
        ]
    lines += targets(cases, max(limits))
    lines += ["## The cases", ""]
    for c in cases:
        lines += case_table(c)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limits", default="10,30,60", help="time limits, seconds")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(RESULTS), help="folder for planning_scale.md/.json")
    ap.add_argument("--cases-dir", help="where the generated cases and plans are kept")
    ap.add_argument("--quick", action="store_true", help="limits 2 and 4 s: a test of the bench")
    args = ap.parse_args(argv)
    limits = [2.0, 4.0] if args.quick else [float(x) for x in args.limits.split(",")]
    folder = Path(args.cases_dir or Path(tempfile.gettempdir()) / "lmas-planning-scale")
    folder.mkdir(parents=True, exist_ok=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    names = [n.strip() for n in args.cases.split(",") if n.strip()]
    for name in names:
        try:
            scale_case(name)
        except (GeneratorError, ValueError) as exc:
            ap.error(f"case {name!r}: {exc} (cases: {', '.join(CASES)})")
    cases: list[dict[str, Any]] = []
    for name in names:
        case_dir = prepare(name, folder)
        case = Case.from_json_files(read_json_files(case_dir), name=name)
        sc = scale_case(name)
        entry: dict[str, Any] = {
            "case": name,
            "shape": sc.shape,
            "tuple": sc.params.tuple_label,
            "operations": sum(
                len(case.assembly_type(a.assembly_type).operations) for a in case.assemblies()
            ),
            "runs": [],
        }
        for limit in [max(limits)] if name in LARGEST_ONLY else limits:
            run: dict[str, Any] = {
                "limit_s": limit,
                "planner": run_planner(case_dir, case, limit, args.threads),
                "plain": run_plain(case_dir, case, limit, args.threads),
            }
            entry["runs"].append(run)
            p, q = run["planner"], run["plain"]
            print(
                f"{name} @ {limit:g} s: planner {p['makespan_s']} (gap {p['gap']}, first "
                f"{p['first_solution_s']}, wall {p['wall_s']}, {p['peak_mib']} MiB, "
                f"{len(p['violations'])} violations) | plain {q['makespan_s']} "
                f"(first {q['first_solution_s']}, {q['peak_mib']} MiB, "
                f"{len(q['violations'])} violations)",
                flush=True,
            )
        cases.append(entry)
        figures = {"limits_s": limits, "threads": args.threads, "quick": args.quick, "cases": cases}
        (out / "planning_scale.json").write_text(json.dumps(figures, indent=1) + "\n")
        (out / "planning_scale.md").write_text(
            report(cases, limits, args.threads, args.quick) + "\n"
        )
    print(f"wrote {out / 'planning_scale.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
