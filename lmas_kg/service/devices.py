"""The physical side of the service's execution when it is not the built-in simulation: the
case's VDA 5050 vehicles over MQTT (`lmas serve --devices vda5050`, docs/devices.md), the
same master control `lmas run --devices vda5050` uses."""

from __future__ import annotations

from typing import TYPE_CHECKING

from lmas_kg.service.errors import Conflict

if TYPE_CHECKING:
    from lmas_kg.devices.vda5050.fleet_world import VdaFleet
    from lmas_kg.knowledge.case import Case
    from lmas_kg.planning.schedule import Schedule
    from lmas_kg.simulation.engine import WorldFactory


class FleetDevices:
    """Master control for one execution at a time: connected when the execution is built
    (every vehicle heard, its factsheet checked), closed when it is reset."""

    def __init__(self, mqtt_url: str, speed: float, timeout_s: float = 30.0) -> None:
        self.mqtt_url = mqtt_url
        self.speed = speed  # simulated seconds per real second: the fleet's
        self.timeout_s = timeout_s
        self._fleet: VdaFleet | None = None

    def world(self, case: Case, plan: Schedule) -> WorldFactory:
        """The execution's world over the vehicles of `case` (Conflict naming the broker or
        the vehicles when they cannot be reached, or a factsheet that does not fit)."""
        from lmas_kg.devices.mqtt import MqttSettings
        from lmas_kg.devices.vda5050.fleet_world import VdaFleet, fleet_world

        self.close()
        fleet = VdaFleet(case, MqttSettings.from_url(self.mqtt_url, client_id="lmas-service"))
        try:
            fleet.connect(self.timeout_s)
        except (ConnectionError, ValueError) as exc:
            fleet.close()
            raise Conflict(
                "devices-unavailable",
                f"The execution runs on VDA 5050 vehicles, but {exc}.",
                fields={"devices": "vda5050"},
            ) from None
        self._fleet = fleet
        return fleet_world(fleet, plan)

    def close(self) -> None:
        if self._fleet is not None:
            self._fleet.close()
            self._fleet = None


def devices_for(devices: str, mqtt_url: str | None, speed: float | None) -> FleetDevices | None:
    """The configured vehicles (`ServiceConfig.devices`, `mqtt_url`, `device_speed`, checked
    there), or None for the built-in simulation."""
    if devices != "vda5050":
        return None
    assert mqtt_url is not None and speed is not None  # ServiceConfig.__post_init__
    return FleetDevices(mqtt_url, speed)
