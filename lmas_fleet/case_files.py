"""What the vehicles need of a case, read straight from its JSON files (docs/inputs.md):
the grid, the units with their speeds and start cells, setup and processing times."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SERIAL = re.compile(r"[A-Za-z0-9_.:\-]+")  # VDA 5050 6.3: the characters of a serial number


class CaseError(ValueError):
    """The case folder cannot drive a fleet; the message names the file and the place."""


@dataclass(frozen=True)
class UnitSpec:
    unit_id: str
    manufacturer: str
    serial_number: str
    kind: str
    equipment_type: str
    speed_m_s: float
    start: tuple[float, float]  # metres: the centre of the unit's start cell


@dataclass(frozen=True)
class FleetCase:
    map_id: str
    cell_size_m: float
    units: tuple[UnitSpec, ...]
    setup_s: dict[str, float]  # station type -> setup time
    processing_s: dict[tuple[str, str], float]  # (station type, operation type) -> time


def _read(folder: Path, name: str) -> Any:
    path = folder / name
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as error:
        raise CaseError(f"{path}: missing (a case folder holds the input files)") from error
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CaseError(f"{path}: not valid JSON ({error})") from error


def _centre(cell: Any, size: float) -> tuple[float, float]:
    return cell[0] * size + size / 2, cell[1] * size + size / 2


def _unit(raw: dict[str, Any], types: dict[str, Any], size: float, maker: str) -> UnitSpec:
    kind = types.get(raw["equipment_type"])
    if kind is None:
        raise CaseError(
            f"assembly_equipment.json: unit {raw['id']}: unknown type {raw['equipment_type']!r}"
        )
    identity = raw.get("vda5050", {})
    serial = identity.get("serial_number", raw["id"])
    if not SERIAL.fullmatch(serial):
        raise CaseError(
            f"assembly_equipment.json: unit {raw['id']}: serial number {serial!r} may hold only "
            "A-Z a-z 0-9 _ . : - (give it a vda5050.serial_number)"
        )
    return UnitSpec(
        unit_id=raw["id"],
        manufacturer=identity.get("manufacturer", maker),
        serial_number=serial,
        kind=kind["kind"],
        equipment_type=raw["equipment_type"],
        speed_m_s=float(kind["speed_m_s"]),
        start=_centre(raw["location"], size),
    )


def read_case(folder: Path, manufacturer: str) -> FleetCase:
    """The fleet's view of the case in `folder`; a unit's VDA 5050 identity is its optional
    `vda5050` field (`manufacturer`, `serial_number`), else `manufacturer` and its id."""
    floor = _read(folder, "shop_floor.json")
    types = {t["id"]: t for t in _read(folder, "assembly_equipment_type.json")}
    stations = _read(folder, "station_type.json")
    size = float(floor["cell_size_m"])
    units = tuple(
        _unit(u, types, size, manufacturer) for u in _read(folder, "assembly_equipment.json")
    )
    return FleetCase(
        map_id=floor["id"],
        cell_size_m=size,
        units=units,
        setup_s={s["id"]: float(s["setup_time_s"]) for s in stations},
        processing_s={
            (s["id"], c["operation_type"]): float(c["processing_time_s"])
            for s in stations
            for c in s["capabilities"]
        },
    )
