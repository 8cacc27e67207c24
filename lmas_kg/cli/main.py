"""The `lmas` command: one subcommand per thing a planner or engineer does.

Each subcommand imports what it needs when it runs, so `lmas --help` stays instant.
User mistakes end with a one-line message and exit code 1 or 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lmas_kg.cli import Handler, Subparsers


def _validate(args: argparse.Namespace) -> int:
    from lmas_kg.cli.validate import run_validate

    return run_validate(Path(args.case_dir))


def _export_owl(args: argparse.Namespace) -> int:
    from lmas_kg.knowledge.ontology import export_owl

    out = Path(args.out)
    export_owl(out, fmt=args.format)
    print(f"wrote {out} ({args.format})")
    return 0


def _plan(args: argparse.Namespace) -> int:
    from lmas_kg.cli.plan import run_plan

    return run_plan(args)


def _check_schedule(args: argparse.Namespace) -> int:
    from lmas_kg.cli.check_schedule import run_check_schedule

    return run_check_schedule(Path(args.case_dir), Path(args.schedule))


def _add_simple_commands(sub: Subparsers) -> None:
    p = sub.add_parser("validate", help="check a case folder: JSON shape, then SHACL shapes")
    p.add_argument("case_dir")
    p.set_defaults(handler=_validate)

    p = sub.add_parser("export-owl", help="write the merged Holontology for Protégé")
    p.add_argument("--format", choices=("rdfxml", "turtle"), default="rdfxml")
    p.add_argument("out")
    p.set_defaults(handler=_export_owl)

    p = sub.add_parser("plan", help="optimise a case and write its schedule JSON")
    p.add_argument("case_dir")
    p.add_argument("-o", "--output", default=None, help="schedule JSON (default: stdout summary)")
    p.add_argument("--time-limit", type=float, default=None, help="seconds (default: the case's)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--history", default=None, help="folder for the optimisation history (R30)")
    p.add_argument(
        "--objective",
        choices=("makespan", "weighted_tardiness"),
        default=None,
        help="what to minimise (default: the case's optimization.objective)",
    )
    p.add_argument("--quiet", action="store_true", help="no live progress line, no order table")
    p.set_defaults(handler=_plan)

    p = sub.add_parser("check-schedule", help="check a schedule against planning.md's rules")
    p.add_argument("case_dir")
    p.add_argument("schedule")
    p.set_defaults(handler=_check_schedule)


def build_parser() -> argparse.ArgumentParser:
    from lmas_kg import __version__
    from lmas_kg.cli.competency import add_competency_parser
    from lmas_kg.cli.fleet import add_fleet_parser
    from lmas_kg.cli.generate import add_generate_parser
    from lmas_kg.cli.run import add_run_parser
    from lmas_kg.cli.serve import add_serve_parser

    parser = argparse.ArgumentParser(
        prog="lmas",
        description="lmas-kg: knowledge-graph control of Line-Less Mobile Assembly Systems",
    )
    parser.add_argument("--version", action="version", version=f"lmas-kg {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_generate_parser(sub)
    _add_simple_commands(sub)
    add_run_parser(sub)
    add_competency_parser(sub)
    add_serve_parser(sub)
    add_fleet_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        handler: Handler = args.handler
        return handler(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (`lmas competency | head`): not an error of ours.
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
