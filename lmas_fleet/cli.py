"""`lmas fleet CASE --mqtt URL` (also `python -m lmas_fleet`): simulated vehicles for a case.

Runs until interrupted (Ctrl-C), or for `--duration` simulated seconds; then every vehicle
goes OFFLINE. Broker secrets come from the environment (`lmas_fleet.link`).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("case_dir", help="the case folder (its JSON input files)")
    parser.add_argument(
        "--mqtt",
        default="mqtt://127.0.0.1:1883",
        metavar="URL",
        help="broker, mqtt://host[:port] or mqtts:// (no password: set LMAS_MQTT_PASSWORD)",
    )
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second")
    parser.add_argument(
        "--fail",
        action="append",
        default=[],
        metavar="UNIT@t=S[:MODE]",
        help="at simulated second S the unit fails: fatal (default), offline or broken",
    )
    parser.add_argument(
        "--noise", type=float, default=0.0, metavar="CV", help="time noise, e.g. 0.1"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--manufacturer", default="LMAS", help="unless the unit names its own")
    parser.add_argument("--interface", default="uagv", help="the topics' first level")
    parser.add_argument("--duration", type=float, default=None, help="stop after S simulated s")


def _interrupt(_signal: int, _frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from lmas_fleet.case_files import CaseError, read_case
    from lmas_fleet.fleet import Failure, Fleet, FleetOptions
    from lmas_fleet.link import Broker

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    try:
        case = read_case(Path(args.case_dir), args.manufacturer)
        broker = Broker.from_url(args.mqtt)
        options = FleetOptions(
            broker=broker,
            interface=args.interface,
            speed=args.speed,
            noise_cv=args.noise,
            seed=args.seed,
            failures=tuple(Failure.parse(f) for f in args.fail),
        )
        fleet = Fleet(case, options)
    except (CaseError, ValueError) as error:
        print(f"lmas fleet: {error}", file=sys.stderr)
        return 1
    signal.signal(signal.SIGTERM, _interrupt)  # a service manager's stop: go OFFLINE too
    try:
        fleet.start()
        print(f"fleet: {len(case.units)} vehicles on {broker.safe_url}, speed x{args.speed}")
        _wait(None if args.duration is None else args.duration / args.speed)
    except ConnectionError as error:
        print(f"lmas fleet: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        fleet.stop()
    return 0


def _wait(seconds: float | None) -> None:
    """Until `seconds` have passed, or forever (until interrupted)."""
    started = time.monotonic()
    while seconds is None or time.monotonic() - started < seconds:
        time.sleep(0.2)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lmas-fleet", description=__doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))
