"""The server's settings: defaults, then `LMAS_*` environment variables, then CLI flags.

Locked down by default: loopback only, SPARQL read-only (no UPDATE, LOAD or SERVICE), CORS
off, a request size limit and a JSON nesting limit. Setting a token makes every mutating
call require `Authorization: Bearer <token>`.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MEMORY = ":memory:"


@dataclass(frozen=True)
class Settings:
    store: str = "./lmas-store"  # a folder, or ":memory:" for an in-memory store
    host: str = "127.0.0.1"
    port: int = 8000
    token: str | None = None
    cors_origins: tuple[str, ...] = ()
    sparql_update: bool = False
    sparql_load: bool = False
    sparql_service: bool = False
    sparql_timeout_s: float = 10.0
    sparql_max_result_bytes: int = 64 * 1024 * 1024
    sparql_max_concurrent: int = 4
    sparql_isolation: str = "fork"  # fork: a killable process per query; thread: no hard timeout
    max_body_bytes: int = 8 * 1024 * 1024
    max_json_depth: int = 64  # deeper JSON bodies are refused (422) before they are parsed
    worker_threads: int = 128  # threads for the (blocking) route functions
    plan_time_limit_s: float = 30.0
    live_time_limit_s: float = 3.0  # a re-plan for orders arriving while the plan runs
    live_mode: str = "replan"  # replan | insert | append | auto (an order may ask otherwise)
    plan_threads: int = 2
    simulation_speed: float = 60.0
    devices: str = "simulation"  # or "vda5050": the vehicles at the `mqtt` broker
    mqtt: str | None = None
    device_speed: float | None = None  # the fleet's simulated seconds per real second

    @property
    def store_path(self) -> Path | None:
        return None if self.store == MEMORY else Path(self.store)

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None, **overrides: Any) -> Settings:
        """Defaults, overridden by `LMAS_<FIELD>` variables, overridden by `overrides`
        (None values are ignored, so CLI flags that were not given change nothing)."""
        env = os.environ if env is None else env
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            raw = env.get(f"LMAS_{f.name.upper()}")
            if raw is not None and raw != "":
                values[f.name] = _convert(f.name, raw, f.type)
        values.update({k: v for k, v in overrides.items() if v is not None})
        if isinstance(values.get("cors_origins"), list):
            values["cors_origins"] = tuple(values["cors_origins"])
        return cls(**values)


def _convert(name: str, raw: str, kind: Any) -> Any:
    kind = str(kind)
    try:
        if kind.startswith("bool"):
            if raw.strip().lower() in ("1", "true", "yes", "on"):
                return True
            if raw.strip().lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(raw)
        if kind.startswith("int"):
            return int(raw)
        if kind.startswith("float"):
            return float(raw)
        if kind.startswith("tuple"):
            return tuple(o.strip() for o in raw.split(",") if o.strip())
    except ValueError:
        raise ValueError(f"LMAS_{name.upper()}={raw!r} is not a valid {kind}") from None
    return raw
