"""`lmas run`: its parser, the run, and the summary it prints; the use case itself is
`lmas_kg.service.run_case`, imported when the command runs so that `lmas --help` stays quick."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lmas_kg.cli import Subparsers

if TYPE_CHECKING:
    from lmas_kg.simulation.record import ExecutionRecord


def add_run_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "run", help="plan a case and execute the plan with the holons (simulation)"
    )
    p.add_argument("case_dir")
    p.add_argument(
        "--noise", default=None, help="noise on durations, e.g. lognormal:0.05 (default none)"
    )
    p.add_argument("--seed", type=int, default=0, help="planner and noise seed (default 0)")
    p.add_argument("--time-limit", type=float, default=10.0, help="planner seconds (default 10)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--schedule", default=None, help="execute this schedule JSON, do not plan")
    p.add_argument("-o", "--output", default=None, help="output folder (default CASE_DIR/run)")
    p.add_argument(
        "--animation",
        action="store_true",
        help="also write floor.html, the shop floor replayed (as optimization.animation)",
    )
    p.add_argument(
        "--fail",
        action="append",
        default=[],
        metavar="UNIT@OPERATION:STRATEGY",
        help="fail a unit at the end of an operation (or UNIT@t=SECONDS:STRATEGY); strategy "
        "LOCAL_FIX, REORGANIZATION or AUTO (default); repeatable",
    )
    p.add_argument(
        "--order",
        action="append",
        default=[],
        metavar="FILE@t=SECONDS",
        help="a customer_order.json arriving at simulated time SECONDS, planned from the "
        "state while the plan runs; repeatable (those at one time are planned together)",
    )
    p.add_argument(
        "--cancel",
        action="append",
        default=[],
        metavar="ORDER@t=SECONDS",
        help="cancel ORDER at simulated time SECONDS: its assemblies not begun leave the plan "
        "(re-planned from the state), the begun ones finish; repeatable",
    )
    p.add_argument(
        "--add-unit",
        action="append",
        default=[],
        metavar="FILE@t=SECONDS",
        help="a unit (FILE: one assembly_equipment.json entry) added at simulated time SECONDS "
        "and planned with from the state; repeatable",
    )
    p.add_argument(
        "--maintenance",
        action="append",
        default=[],
        metavar="UNIT@FROM-UNTIL",
        help="take UNIT out for maintenance at simulated time FROM (it finishes what it is "
        "committed to, then takes no new work) and give it work again at UNTIL; repeatable",
    )
    p.add_argument(
        "--live-mode",
        choices=("replan", "insert", "append", "auto"),
        default="replan",
        help="how arriving orders are planned: replan all unstarted work (default), insert "
        "the new work into the running plan's gaps and free units, append it after the "
        "running plan, or auto (the better of insert and replan)",
    )
    p.add_argument(
        "--stability-weight",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="replan/auto: each change of the running plan costs this many seconds of "
        "makespan (default 0: changes are free)",
    )
    p.add_argument(
        "--replan-limit",
        type=float,
        default=None,
        help="re-planning seconds, for a failure or arriving orders (default --time-limit)",
    )
    p.add_argument(
        "--charge-factor",
        type=float,
        default=1.0,
        help="simulated seconds charged per wall second of re-planning (default 1)",
    )
    p.add_argument(
        "--charge-s",
        type=float,
        default=None,
        help="charge this many simulated seconds per re-plan instead (deterministic)",
    )
    p.add_argument(
        "--devices",
        choices=("simulation", "vda5050"),
        default="simulation",
        help="the physical side: the built-in simulation (default) or VDA 5050 vehicles over "
        "MQTT (the fleet simulator `lmas fleet` or real ones; needs --mqtt and --speed)",
    )
    p.add_argument("--mqtt", default=None, metavar="URL", help="the broker, mqtt[s]://host[:port]")
    p.add_argument(
        "--speed",
        type=float,
        default=None,
        help="simulated seconds per real second, paced (as `lmas fleet --speed`)",
    )
    p.set_defaults(handler=_run)
    return p


def _cancel_line(r: dict[str, Any]) -> str:
    """A cancel of `live_replans`: what it removed and kept, and its re-plan if any."""
    removed = ", ".join(r["removed"]) or "nothing"
    kept = f", kept {', '.join(r['kept'])} (begun)" if r["kept"] else ""
    line = f"  cancel at {r['at_s']:.1f} s    {r['cancel']}: removed {removed}{kept}"
    if "planning_wall_s" in r:
        line += (
            f"; {r['mode']}, planned in {r['planning_wall_s']:.1f} s (charged "
            f"{r['charge_s']:.1f} s), makespan {r['makespan_s']:.1f} s, churn {r['churn']}"
        )
    return line


def report(record: ExecutionRecord) -> str:
    """What `lmas run` prints: the plan, the execution and each disruption in a few lines."""
    s = record.schedule
    x = record.extra

    def num(v: float | None, unit: str = " s") -> str:
        return "-" if v is None else f"{v:.1f}{unit}"

    gap = "-" if s.gap is None else f"{100 * s.gap:.2f} %"
    drift_pct = "-" if record.drift_pct is None else f"{record.drift_pct:.3f} %"
    lines = [
        f"case {record.case}: {s.status}, {len(s.stations)} stations, "
        f"{len(s.operations)} operations, {len(s.transports)} transports",
        f"  planned makespan  {num(s.makespan_s)}   lower bound {num(s.lower_bound_s)}   gap {gap}",
        f"  executed          {num(record.executed_completion_s)}   "
        f"drift {num(record.drift_s)} ({drift_pct})"
        + (f"   noise {x['noise']} seed {x['seed']}" if x.get("noise") else ""),
        f"  transitions       {record.transitions} (each one SPARQL update), "
        f"{x.get('sparql_queries', 0)} rule queries, {x.get('store_quads', 0)} quads in the store",
        f"  wall time         {record.wall_time_s:.3f} s execution"
        + (f", {x['planning_wall_s']:.1f} s planning" if x.get("planning_wall_s") else "")
        + f"   ({num(x.get('simulated_s_per_wall_s'), '')} simulated s per wall s)",
    ]
    for r in x.get("live_replans", []):
        if "cancel" in r:
            lines.append(_cancel_line(r))
            continue
        lines.append(
            f"  {'orders' if r['orders'] else 'units '} at {r['at_s']:.1f} s    "
            f"{', '.join(r['orders'] + r.get('equipment', []))}: {r['mode']}"
            + (f" ({r['chosen']})" if r.get("chosen") not in (None, r["mode"]) else "")
            + ", "
            f"planned in {r['planning_wall_s']:.1f} s (charged {r['charge_s']:.1f} s), "
            f"makespan {num(r['makespan_s'])}, churn {r['churn']}"
        )
    for d in record.disruptions:
        if d.get("strategy") is None:
            continue
        pred = d.get("predicted") or {}
        shown = ", ".join(f"{k} {v:.1f} s" for k, v in pred.items() if v is not None)
        lines.append(
            f"  disruption        {d['unit']} at {d['at_s']:.1f} s ({d.get('station') or '-'}): "
            f"{d['strategy']} by {d['chosen_by']}, handled in {num(d['handling_duration_s'])}"
            + (f", replacement {d['replacement']}" if d.get("replacement") else "")
            + (f"; predicted {shown}" if shown else "")
            + (f"; {d['fallback']}" if d.get("fallback") else "")
        )
    return "\n".join(lines)


def _fleet(args: argparse.Namespace) -> tuple[Any, Any] | None:
    """With `--devices vda5050`: master control connected to the fleet (every vehicle
    heard, its factsheet checked) and the execution's world factory for a schedule."""
    if getattr(args, "devices", "simulation") != "vda5050":
        return None
    if not args.mqtt or not args.speed:
        raise ValueError("--devices vda5050 needs --mqtt URL and --speed X (the fleet's)")
    from lmas_kg.devices.mqtt import MqttSettings
    from lmas_kg.devices.vda5050.fleet_world import VdaFleet, fleet_world
    from lmas_kg.knowledge.case import Case, read_json_files

    case = Case.from_json_files(read_json_files(Path(args.case_dir)))
    master = VdaFleet(case, MqttSettings.from_url(args.mqtt, client_id="lmas-master"))
    master.connect()
    return master, lambda schedule: fleet_world(master, schedule)


def _run(args: argparse.Namespace) -> int:
    from lmas_kg.disruption import FailureSpecError, parse_failure
    from lmas_kg.knowledge.case import Case, read_json_files
    from lmas_kg.planning.schedule import Schedule
    from lmas_kg.service.run_case import (
        RunError,
        parse_maintenance,
        parse_order_arrival,
        parse_order_cancel,
        parse_unit_arrival,
        run_case,
        write_outputs,
    )
    from lmas_kg.simulation.noise import NoiseError

    try:
        failures = [parse_failure(f) for f in (getattr(args, "fail", None) or [])]
        orders = [parse_order_arrival(o) for o in (getattr(args, "order", None) or [])]
        units = [parse_unit_arrival(u) for u in (getattr(args, "add_unit", None) or [])]
        windows = [parse_maintenance(m) for m in (getattr(args, "maintenance", None) or [])]
        cancels = [parse_order_cancel(c) for c in (getattr(args, "cancel", None) or [])]
    except (FailureSpecError, RunError) as exc:
        print(f"lmas run: {exc}", file=sys.stderr)
        return 1
    disruption = {
        "replan_limit_s": getattr(args, "replan_limit", None) or args.time_limit,
        "threads": args.threads,
        "seed": args.seed,
        "charge_factor": getattr(args, "charge_factor", 1.0),
        "charge_s": getattr(args, "charge_s", None),
    }
    try:
        fleet = _fleet(args)
    except (OSError, ValueError) as exc:
        print(f"lmas run: {exc}", file=sys.stderr)
        return 1
    try:
        schedule = Schedule.read(Path(args.schedule)) if args.schedule else None
        record = run_case(
            args.case_dir,
            noise=args.noise,
            seed=args.seed,
            time_limit_s=args.time_limit,
            threads=args.threads,
            out_dir=None,
            schedule=schedule,
            failures=failures,
            disruption=disruption,
            orders=orders,
            units=units,
            maintenance=windows,
            cancels=cancels,
            live={
                "mode": getattr(args, "live_mode", "replan"),
                "stability_weight_s": getattr(args, "stability_weight", 0.0),
                "time_limit_s": disruption["replan_limit_s"],
                "charge_factor": disruption["charge_factor"],
                "charge_s": disruption["charge_s"],
                "seed": args.seed,
            },
            speed=getattr(args, "speed", None),
            devices=None if fleet is None else fleet[1],
        )
    except (RunError, NoiseError, OSError, ValueError, RuntimeError) as exc:
        print(f"lmas run: {exc}", file=sys.stderr)
        return 1
    finally:
        if fleet is not None:
            fleet[0].close()
    out = Path(args.output) if args.output else Path(args.case_dir) / "run"
    case_dir = Path(args.case_dir)
    case = Case.from_json_files(read_json_files(case_dir), name=case_dir.name)
    written = write_outputs(record, out, case=case, animation=getattr(args, "animation", False))
    print(report(record))
    print("  wrote " + ", ".join(str(p) for p in written))
    return 0
