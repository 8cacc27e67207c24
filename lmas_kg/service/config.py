"""The service's settings that the domain needs (the API adds its own)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lmas_kg.knowledge.resources import knowledge_dir
from lmas_kg.knowledge.sparql_endpoint import EndpointConfig

EXAMPLES_DIR = knowledge_dir("examples")  # inside the wheel, or the checkout's examples/
DEVICES = ("simulation", "vda5050")  # the physical sides an execution can have


@dataclass(frozen=True)
class ServiceConfig:
    plan_time_limit_s: float = 30.0  # the most a planning job may take (the case may ask less)
    plan_threads: int = 2
    default_speed: float = 60.0  # simulated seconds per wall second for a paced start
    # orders arriving during a run: planned "replan", "insert", "append" or "auto"
    # (live_replan.py; an order's optimization.live chooses otherwise) within
    # live_time_limit_s (or the case's time limit, if less), a run stepped as fast as
    # possible charged live_charge_factor x the planning wall time
    live_mode: str = "replan"
    live_time_limit_s: float = 3.0
    live_charge_factor: float = 1.0
    examples_dir: Path = EXAMPLES_DIR
    # a server process: the heap settled (heap.settle) at the start, after a case is loaded
    # and after the first plan, so that a full collection no longer stalls an answer
    settle_heap: bool = False
    sparql: EndpointConfig = field(default_factory=EndpointConfig)
    # the execution's physical side: the built-in "simulation", or "vda5050" vehicles over
    # the MQTT broker at mqtt_url, running at device_speed simulated seconds per real one
    # (the fleet's --speed; every start then runs at it), docs/devices.md
    devices: str = "simulation"
    mqtt_url: str | None = None
    device_speed: float | None = None

    def __post_init__(self) -> None:
        from lmas_kg.service.live_replan import LIVE_MODES

        if self.live_mode not in LIVE_MODES:
            raise ValueError(f"live mode {self.live_mode!r} is none of {', '.join(LIVE_MODES)}")
        if self.devices not in DEVICES:
            raise ValueError(f"devices {self.devices!r} are none of {', '.join(DEVICES)}")
        if self.devices == "vda5050" and not (self.mqtt_url and self.device_speed):
            raise ValueError("devices vda5050 need the broker's URL (--mqtt) and a speed (--speed)")
        if self.mqtt_url is not None:
            from lmas_kg.devices.mqtt import MqttSettings

            MqttSettings.from_url(self.mqtt_url)  # ValueError for a URL it cannot use
