"""Which vehicle is which unit: a unit's VDA 5050 identity is its optional `vda5050` field
in `assembly_equipment.json` (`manufacturer`, `serial_number`), else the default
manufacturer and the unit's id as serial number (docs/inputs.md, docs/devices.md)."""

from __future__ import annotations

from lmas_kg.devices.vda5050.topics import VehicleId
from lmas_kg.knowledge.case import Case

MANUFACTURER = "LMAS"


def vehicle_ids(case: Case, manufacturer: str = MANUFACTURER) -> dict[str, VehicleId]:
    """Unit id -> its vehicle, for every unit of the case (transporters and spares too)."""
    out: dict[str, VehicleId] = {}
    for unit in case.equipment:
        identity = unit.extra.get("vda5050") or {}
        out[unit.id] = VehicleId(
            str(identity.get("manufacturer", manufacturer)),
            str(identity.get("serial_number", unit.id)),
        )
    return out
