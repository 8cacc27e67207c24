"""`lmas fleet CASE --mqtt URL [--speed X] [--fail UNIT@t=S[:MODE]]`: simulated VDA 5050
vehicles for a case's units, for demos against a broker (docs/devices.md). The simulator
is `lmas_fleet`, apart from the master code; this module only hands it the command line."""

from __future__ import annotations

import argparse

from lmas_kg.cli import Subparsers


def _run_fleet(args: argparse.Namespace) -> int:
    from lmas_fleet.cli import run

    return run(args)


def add_fleet_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    from lmas_fleet.cli import add_arguments

    p = subparsers.add_parser("fleet", help="simulated VDA 5050 vehicles for a case, over MQTT")
    add_arguments(p)
    p.set_defaults(handler=_run_fleet)
    return p
