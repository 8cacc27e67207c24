"""The service's settings that the domain needs (the API adds its own)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lmas_kg.knowledge.resources import knowledge_dir
from lmas_kg.knowledge.sparql_endpoint import EndpointConfig

EXAMPLES_DIR = knowledge_dir("examples")  # inside the wheel, or the checkout's examples/


@dataclass(frozen=True)
class ServiceConfig:
    plan_time_limit_s: float = 30.0  # the most a planning job may take (the case may ask less)
    plan_threads: int = 2
    default_speed: float = 60.0  # simulated seconds per wall second for a paced start
    # orders arriving during a run: planned "replan" or "append" (live_replan.py; an
    # order's optimization.live chooses otherwise), a run stepped as fast as possible
    # charged live_charge_factor x the planning wall time
    live_mode: str = "replan"
    live_charge_factor: float = 1.0
    examples_dir: Path = EXAMPLES_DIR
    sparql: EndpointConfig = field(default_factory=EndpointConfig)
