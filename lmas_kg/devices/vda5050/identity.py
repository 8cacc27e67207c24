"""Which vehicle is which unit: a unit's VDA 5050 identity is part of the case's knowledge
(`vda5050` in `assembly_equipment.json`, `flermo:vdaManufacturer`/`flermo:vdaSerialNumber`
in the graph), else the default manufacturer and the unit's id as serial number
(docs/inputs.md, docs/devices.md)."""

from __future__ import annotations

from lmas_kg.devices.vda5050.topics import VehicleId
from lmas_kg.knowledge.case import Case

MANUFACTURER = "LMAS"


def vehicle_ids(case: Case, manufacturer: str = MANUFACTURER) -> dict[str, VehicleId]:
    """Unit id -> its vehicle, for every unit of the case (transporters and spares too)."""
    return {
        unit.id: VehicleId(unit.vda5050.manufacturer, unit.vda5050.serial_number)
        if unit.vda5050 is not None
        else VehicleId(manufacturer, unit.id)
        for unit in case.equipment
    }
