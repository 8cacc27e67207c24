"""`lmas serve [--store DIR] [--host H] [--port P] [--devices vda5050 --mqtt URL --speed X]`:
run the service with uvicorn."""

from __future__ import annotations

import argparse
import sys

from lmas_kg.cli import Subparsers


def add_serve_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("serve", help="run the REST API, SPARQL endpoint and operator page")
    p.add_argument("--store", default=None,
                   help="store folder (default ./lmas-store; ':memory:' for none)")  # fmt: skip
    p.add_argument("--host", default=None, help="default 127.0.0.1 (loopback only)")
    p.add_argument("--port", type=int, default=None, help="default 8000")
    p.add_argument("--token", default=None,
                   help="bearer token required for mutating calls (or LMAS_TOKEN)")  # fmt: skip
    p.add_argument(
        "--cors-origin",
        action="append",
        dest="cors_origins",
        default=None,
        help="allow this browser origin (repeatable); CORS is off by default",
    )
    p.add_argument("--sparql-update", action="store_true", default=None,
                   help="allow SPARQL UPDATE with the bearer token")  # fmt: skip
    p.add_argument("--sparql-timeout", type=float, default=None, dest="sparql_timeout_s",
                   help="seconds a SPARQL query may run (default 10)")  # fmt: skip
    p.add_argument("--plan-time-limit", type=float, default=None, dest="plan_time_limit_s",
                   help="the most seconds a planning job may take (default 30)")  # fmt: skip
    p.add_argument("--live-time-limit", type=float, default=None, dest="live_time_limit_s",
                   help="seconds a re-plan for orders arriving during a run may take "
                        "(default 3)")  # fmt: skip
    p.add_argument("--devices", choices=("simulation", "vda5050"), default=None,
                   help="the execution's physical side: the built-in simulation (default) or "
                        "VDA 5050 vehicles over MQTT (needs --mqtt and --speed)")  # fmt: skip
    p.add_argument("--mqtt", default=None, metavar="URL",
                   help="the vehicles' broker, mqtt[s]://host[:port]")  # fmt: skip
    p.add_argument("--speed", type=float, default=None, dest="device_speed",
                   help="with --devices vda5050: simulated seconds per real second, the "
                        "fleet's (every start runs at it)")  # fmt: skip
    p.add_argument("--log-level", default="info")
    p.set_defaults(handler=run_serve)
    return p


def run_serve(args: argparse.Namespace) -> int:
    from lmas_api.main import create_app, service_config
    from lmas_api.serving import serve
    from lmas_api.settings import Settings

    try:
        settings = Settings.from_env(
            store=args.store,
            host=args.host,
            port=args.port,
            token=args.token,
            cors_origins=args.cors_origins,
            sparql_update=args.sparql_update,
            sparql_timeout_s=args.sparql_timeout_s,
            plan_time_limit_s=args.plan_time_limit_s,
            live_time_limit_s=args.live_time_limit_s,
            devices=args.devices,
            mqtt=args.mqtt,
            device_speed=args.device_speed,
        )
        service_config(settings)  # the domain's checks of the settings, before starting
    except ValueError as exc:
        print(f"lmas serve: {exc}", file=sys.stderr)
        return 2
    if settings.sparql_update and settings.token is None:
        print("lmas serve: --sparql-update needs a token (--token or LMAS_TOKEN)", file=sys.stderr)
        return 2
    serve(create_app(settings), host=settings.host, port=settings.port, log_level=args.log_level)
    return 0
