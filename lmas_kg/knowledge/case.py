"""The seven input files of a case as plain, typed domain objects (docs/inputs.md).

This module only converts between already shape-checked JSON and these objects;
checking the JSON shape is `knowledge.json_shape`'s job, and the RDF mapping is
`knowledge.mapping`'s. Fields a file carries beyond the contract are kept in `extra`
and written back unchanged.

One piece (about 500 lines): one small frozen dataclass per JSON object of the seven files,
each with its `from_json`/`to_json`, read side by side with docs/inputs.md.
"""

from __future__ import annotations

import json
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

Cell = tuple[int, int]
Json = dict[str, Any]

ORDERS_FILE = "customer_order.json"
FILES = (
    "shop_floor.json",
    "part_type.json",
    "assembly_type.json",
    "assembly_equipment_type.json",
    "station_type.json",
    "assembly_equipment.json",
    "customer_order.json",
)

EQUIPMENT_KINDS = ("agv", "robot", "fixture", "tool", "metrology", "transporter")


def _extra(obj: Json, known: AbstractSet[str]) -> Json:
    return {k: v for k, v in obj.items() if k not in known}


def _box(dims: Any) -> tuple[float, float, float]:
    """Length, width and height in metres (the JSON shape checked there are three)."""
    length, width, height = (float(d) for d in dims)
    return length, width, height


def _cell(value: Any) -> Cell:
    return (int(value[0]), int(value[1]))


@dataclass(frozen=True)
class ShopFloor:
    id: str
    rows: int
    cols: int
    cell_size_m: float
    resource_area: Cell
    station_cells: tuple[Cell, ...] | None = None
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"id", "rows", "cols", "cell_size_m", "resource_area", "station_cells"})

    @classmethod
    def from_json(cls, obj: Json) -> ShopFloor:
        cells = obj.get("station_cells")
        return cls(
            id=obj["id"],
            rows=int(obj["rows"]),
            cols=int(obj["cols"]),
            cell_size_m=float(obj["cell_size_m"]),
            resource_area=_cell(obj["resource_area"]),
            station_cells=None if cells is None else tuple(_cell(c) for c in cells),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        out: Json = {
            "id": self.id,
            "rows": self.rows,
            "cols": self.cols,
            "cell_size_m": self.cell_size_m,
            "resource_area": list(self.resource_area),
        }
        if self.station_cells is not None:
            out["station_cells"] = [list(c) for c in self.station_cells]
        return out | self.extra

    def allowed_station_cells(self) -> list[Cell]:
        """Where a station may be formed: the listed cells, or every cell but the resource area."""
        if self.station_cells is not None:
            return list(self.station_cells)
        return [
            (r, c)
            for r in range(self.rows)
            for c in range(self.cols)
            if (r, c) != self.resource_area
        ]

    def distance_m(self, a: Cell, b: Cell) -> float:
        """Manhattan distance over cells times the cell size (SA06, SA08)."""
        return (abs(a[0] - b[0]) + abs(a[1] - b[1])) * self.cell_size_m


@dataclass(frozen=True)
class PartType:
    id: str
    name: str | None = None
    mass_kg: float | None = None
    dimensions_m: tuple[float, float, float] | None = None
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"id", "name", "mass_kg", "dimensions_m"})

    @classmethod
    def from_json(cls, obj: Json) -> PartType:
        dims = obj.get("dimensions_m")
        return cls(
            id=obj["id"],
            name=obj.get("name"),
            mass_kg=None if obj.get("mass_kg") is None else float(obj["mass_kg"]),
            dimensions_m=None if dims is None else _box(dims),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        out: Json = {"id": self.id}
        if self.name is not None:
            out["name"] = self.name
        if self.mass_kg is not None:
            out["mass_kg"] = self.mass_kg
        if self.dimensions_m is not None:
            out["dimensions_m"] = list(self.dimensions_m)
        return out | self.extra


@dataclass(frozen=True)
class OperationSpec:
    operation_type: str
    base_time_s: float
    parts: tuple[str, ...] = ()
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"operation_type", "base_time_s", "parts"})

    @classmethod
    def from_json(cls, obj: Json) -> OperationSpec:
        return cls(
            operation_type=obj["operation_type"],
            base_time_s=float(obj["base_time_s"]),
            parts=tuple(obj.get("parts", ())),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        out: Json = {"operation_type": self.operation_type, "base_time_s": self.base_time_s}
        if self.parts:
            out["parts"] = list(self.parts)
        return out | self.extra


@dataclass(frozen=True)
class AssemblyType:
    id: str
    operations: tuple[OperationSpec, ...]
    precedence: tuple[tuple[str, str], ...] = ()
    family: str | None = None
    mass_kg: float | None = None
    dimensions_m: tuple[float, float, float] | None = None
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"id", "family", "mass_kg", "dimensions_m", "operations", "precedence"})

    @classmethod
    def from_json(cls, obj: Json) -> AssemblyType:
        dims = obj.get("dimensions_m")
        return cls(
            id=obj["id"],
            operations=tuple(OperationSpec.from_json(o) for o in obj["operations"]),
            precedence=tuple((a, b) for a, b in obj.get("precedence", ())),
            family=obj.get("family"),
            mass_kg=None if obj.get("mass_kg") is None else float(obj["mass_kg"]),
            dimensions_m=None if dims is None else _box(dims),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        out: Json = {"id": self.id}
        if self.family is not None:
            out["family"] = self.family
        if self.mass_kg is not None:
            out["mass_kg"] = self.mass_kg
        if self.dimensions_m is not None:
            out["dimensions_m"] = list(self.dimensions_m)
        out["operations"] = [o.to_json() for o in self.operations]
        out["precedence"] = [list(e) for e in self.precedence]
        return out | self.extra


@dataclass(frozen=True)
class EquipmentType:
    id: str
    kind: str
    speed_m_s: float
    spare_for: str | None = None
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"id", "kind", "speed_m_s", "spare_for"})

    @classmethod
    def from_json(cls, obj: Json) -> EquipmentType:
        return cls(
            id=obj["id"],
            kind=obj["kind"],
            speed_m_s=float(obj["speed_m_s"]),
            spare_for=obj.get("spare_for"),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        out: Json = {"id": self.id, "kind": self.kind, "speed_m_s": self.speed_m_s}
        if self.spare_for is not None:
            out["spare_for"] = self.spare_for
        return out | self.extra

    @property
    def is_transporter(self) -> bool:
        return self.kind == "transporter"


@dataclass(frozen=True)
class EquipmentRequirement:
    equipment_type: str
    count: int
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"equipment_type", "count"})

    @classmethod
    def from_json(cls, obj: Json) -> EquipmentRequirement:
        return cls(obj["equipment_type"], int(obj["count"]), _extra(obj, cls.KEYS))

    def to_json(self) -> Json:
        return {"equipment_type": self.equipment_type, "count": self.count} | self.extra


@dataclass(frozen=True)
class Capability:
    operation_type: str
    processing_time_s: float
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"operation_type", "processing_time_s"})

    @classmethod
    def from_json(cls, obj: Json) -> Capability:
        return cls(obj["operation_type"], float(obj["processing_time_s"]), _extra(obj, cls.KEYS))

    def to_json(self) -> Json:
        return {
            "operation_type": self.operation_type,
            "processing_time_s": self.processing_time_s,
        } | self.extra


@dataclass(frozen=True)
class StationType:
    id: str
    setup_time_s: float
    equipment: tuple[EquipmentRequirement, ...]
    capabilities: tuple[Capability, ...]
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"id", "setup_time_s", "equipment", "capabilities"})

    @classmethod
    def from_json(cls, obj: Json) -> StationType:
        return cls(
            id=obj["id"],
            setup_time_s=float(obj["setup_time_s"]),
            equipment=tuple(EquipmentRequirement.from_json(e) for e in obj["equipment"]),
            capabilities=tuple(Capability.from_json(c) for c in obj["capabilities"]),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        return {
            "id": self.id,
            "setup_time_s": self.setup_time_s,
            "equipment": [e.to_json() for e in self.equipment],
            "capabilities": [c.to_json() for c in self.capabilities],
        } | self.extra

    def processing_time(self, operation_type: str) -> float | None:
        for cap in self.capabilities:
            if cap.operation_type == operation_type:
                return cap.processing_time_s
        return None


@dataclass(frozen=True)
class VdaIdentity:
    """A unit's VDA 5050 vehicle, when it is a real one: how its topics name it."""

    manufacturer: str
    serial_number: str

    @classmethod
    def from_json(cls, obj: Json) -> VdaIdentity:
        return cls(obj["manufacturer"], obj["serial_number"])

    def to_json(self) -> Json:
        return {"manufacturer": self.manufacturer, "serial_number": self.serial_number}


@dataclass(frozen=True)
class EquipmentUnit:
    id: str
    equipment_type: str
    location: Cell
    extra: Json = field(default_factory=dict)
    vda5050: VdaIdentity | None = None

    KEYS = frozenset({"id", "equipment_type", "location", "vda5050"})

    @classmethod
    def from_json(cls, obj: Json) -> EquipmentUnit:
        identity = VdaIdentity.from_json(obj["vda5050"]) if obj.get("vda5050") else None
        return cls(
            obj["id"],
            obj["equipment_type"],
            _cell(obj["location"]),
            _extra(obj, cls.KEYS),
            identity,
        )

    def to_json(self) -> Json:
        out: Json = {
            "id": self.id,
            "equipment_type": self.equipment_type,
            "location": list(self.location),
        }
        if self.vda5050 is not None:
            out["vda5050"] = self.vda5050.to_json()
        return out | self.extra


@dataclass(frozen=True)
class OrderItem:
    assembly_type: str
    quantity: int
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"assembly_type", "quantity"})

    @classmethod
    def from_json(cls, obj: Json) -> OrderItem:
        return cls(obj["assembly_type"], int(obj["quantity"]), _extra(obj, cls.KEYS))

    def to_json(self) -> Json:
        return {"assembly_type": self.assembly_type, "quantity": self.quantity} | self.extra


@dataclass(frozen=True)
class CustomerOrder:
    id: str
    items: tuple[OrderItem, ...]
    customer: str | None = None
    earliest_start_s: float = 0.0
    latest_finish_s: float | None = None
    priority: int | None = None
    extra: Json = field(default_factory=dict)
    # assemblies (`AH-<n>`) of the order cancelled before they began: no longer planned,
    # still counted in the numbering (docs/execution.md, "Cancelling and changing orders")
    cancelled_assemblies: tuple[str, ...] = ()

    KEYS = frozenset(
        {"id", "customer", "items", "earliest_start_s", "latest_finish_s", "priority",
         "cancelled_assemblies"}
    )  # fmt: skip

    @classmethod
    def from_json(cls, obj: Json) -> CustomerOrder:
        lf = obj.get("latest_finish_s")
        return cls(
            id=obj["id"],
            items=tuple(OrderItem.from_json(i) for i in obj["items"]),
            customer=obj.get("customer"),
            earliest_start_s=float(obj.get("earliest_start_s", 0.0)),
            latest_finish_s=None if lf is None else float(lf),
            priority=obj.get("priority"),
            extra=_extra(obj, cls.KEYS),
            cancelled_assemblies=tuple(obj.get("cancelled_assemblies", ())),
        )

    def to_json(self) -> Json:
        out: Json = {"id": self.id}
        if self.customer is not None:
            out["customer"] = self.customer
        out["items"] = [i.to_json() for i in self.items]
        out["earliest_start_s"] = self.earliest_start_s
        if self.latest_finish_s is not None:
            out["latest_finish_s"] = self.latest_finish_s
        if self.priority is not None:
            out["priority"] = self.priority
        if self.cancelled_assemblies:
            out["cancelled_assemblies"] = list(self.cancelled_assemblies)
        return out | self.extra


@dataclass(frozen=True)
class OptimizationSettings:
    objective: str = "makespan"
    time_limit_s: float = 60.0
    completion_graph: bool = False
    animation: bool = False
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"objective", "time_limit_s", "completion_graph", "animation"})

    @classmethod
    def from_json(cls, obj: Json | None) -> OptimizationSettings:
        obj = obj or {}
        return cls(
            objective=obj.get("objective", "makespan"),
            time_limit_s=float(obj.get("time_limit_s", 60.0)),
            completion_graph=bool(obj.get("completion_graph", False)),
            animation=bool(obj.get("animation", False)),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        return {
            "objective": self.objective,
            "time_limit_s": self.time_limit_s,
            "completion_graph": self.completion_graph,
            "animation": self.animation,
        } | self.extra


@dataclass(frozen=True)
class Orders:
    orders: tuple[CustomerOrder, ...]
    optimization: OptimizationSettings = field(default_factory=OptimizationSettings)
    extra: Json = field(default_factory=dict)

    KEYS = frozenset({"orders", "optimization"})

    @classmethod
    def from_json(cls, obj: Json) -> Orders:
        return cls(
            orders=tuple(CustomerOrder.from_json(o) for o in obj["orders"]),
            optimization=OptimizationSettings.from_json(obj.get("optimization")),
            extra=_extra(obj, cls.KEYS),
        )

    def to_json(self) -> Json:
        return {
            "orders": [o.to_json() for o in self.orders],
            "optimization": self.optimization.to_json(),
        } | self.extra


@dataclass(frozen=True)
class AssemblyInstance:
    """One ordered product: `AH-<n>`, n counted over all order items in order of appearance."""

    id: str
    assembly_type: str
    order: str

    def operation_id(self, operation_type: str) -> str:
        return f"{self.id}-OP-{operation_type}"


@dataclass(frozen=True)
class Case:
    """A whole case: the content of the seven files."""

    shop_floor: ShopFloor
    part_types: tuple[PartType, ...]
    assembly_types: tuple[AssemblyType, ...]
    equipment_types: tuple[EquipmentType, ...]
    station_types: tuple[StationType, ...]
    equipment: tuple[EquipmentUnit, ...]
    orders: Orders
    name: str = "case"

    @classmethod
    def from_json_files(cls, files: dict[str, Any], name: str = "case") -> Case:
        """Build from the parsed content of the seven files, keyed by file name."""
        return cls(
            shop_floor=ShopFloor.from_json(files["shop_floor.json"]),
            part_types=tuple(PartType.from_json(p) for p in files["part_type.json"]),
            assembly_types=tuple(AssemblyType.from_json(a) for a in files["assembly_type.json"]),
            equipment_types=tuple(
                EquipmentType.from_json(e) for e in files["assembly_equipment_type.json"]
            ),
            station_types=tuple(StationType.from_json(s) for s in files["station_type.json"]),
            equipment=tuple(EquipmentUnit.from_json(u) for u in files["assembly_equipment.json"]),
            orders=Orders.from_json(files["customer_order.json"]),
            name=name,
        )

    def to_json_files(self) -> dict[str, Any]:
        return {
            "shop_floor.json": self.shop_floor.to_json(),
            "part_type.json": [p.to_json() for p in self.part_types],
            "assembly_type.json": [a.to_json() for a in self.assembly_types],
            "assembly_equipment_type.json": [e.to_json() for e in self.equipment_types],
            "station_type.json": [s.to_json() for s in self.station_types],
            "assembly_equipment.json": [u.to_json() for u in self.equipment],
            "customer_order.json": self.orders.to_json(),
        }

    def write(self, folder: Path) -> None:
        """Write the seven files, deterministically (sorted nothing, fixed indent, newline)."""
        folder.mkdir(parents=True, exist_ok=True)
        for name, content in self.to_json_files().items():
            text = json.dumps(content, indent=1, ensure_ascii=False) + "\n"
            (folder / name).write_text(text, encoding="utf-8")

    def assembly_type(self, type_id: str) -> AssemblyType:
        return next(a for a in self.assembly_types if a.id == type_id)

    def equipment_type(self, type_id: str) -> EquipmentType:
        return next(e for e in self.equipment_types if e.id == type_id)

    def assemblies(self) -> list[AssemblyInstance]:
        """The assembly instances the orders create, named `AH-<n>` in order of appearance;
        an order's cancelled assemblies are left out but keep their numbers."""
        out: list[AssemblyInstance] = []
        n = 0
        for order in self.orders.orders:
            for item in order.items:
                for _ in range(item.quantity):
                    if f"AH-{n}" not in order.cancelled_assemblies:
                        out.append(AssemblyInstance(f"AH-{n}", item.assembly_type, order.id))
                    n += 1
        return out


def read_json_files(folder: Path) -> dict[str, Any]:
    """The parsed content of the seven files of a case folder (no shape check)."""
    return {name: json.loads((folder / name).read_text(encoding="utf-8")) for name in FILES}
