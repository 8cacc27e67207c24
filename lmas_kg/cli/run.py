"""The `lmas run` subcommand's parser; everything heavy is imported when it runs."""

from __future__ import annotations

import argparse


def add_run_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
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
        "--fail",
        action="append",
        default=[],
        metavar="UNIT@OPERATION:STRATEGY",
        help="fail a unit at the end of an operation (or UNIT@t=SECONDS:STRATEGY); strategy "
        "LOCAL_FIX, REORGANIZATION or AUTO (default); repeatable",
    )
    p.add_argument(
        "--replan-limit",
        type=float,
        default=None,
        help="re-planning seconds (default --time-limit)",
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
    p.set_defaults(handler=_run)
    return p


def _run(args: argparse.Namespace) -> int:
    from lmas_kg.service.run_case import run_command

    return run_command(args)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lmas")
    add_run_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    raise SystemExit(main())
