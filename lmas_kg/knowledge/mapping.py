"""The one place where the seven input files meet RDF (docs/vocabulary.md).

`case_to_triples` turns a `Case` into the triples of the knowledge graph, including the
individuals an order derives (assemblies `AH-<n>`, their sub-assembly, operations and
parts). `read_case` / `triples_to_case` read a knowledge graph back into a `Case` with the
SPARQL files of `queries/knowledge/`. Exporting what was loaded reproduces the input's
content: the lists whose order carries meaning (operations, orders, order items,
equipment requirements, capabilities) keep their order through `flermo:sequenceIndex`;
the other lists, which the contract treats as sets, come back in a canonical order
(top-level entries by id in natural order, precedence edges by their operations'
positions, cells by row then column, an operation's parts by id).

`map_case` also returns where each node and each value came from (file and JSON
pointer), so that a SHACL result can be told back to the person in terms of their files.

One piece (over 500 lines): the two directions of one mapping, file by file, so that a
change to a field is made on both sides in one place.
"""

from __future__ import annotations

import json
import re
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import (
    ORDERS_FILE,
    AssemblyInstance,
    AssemblyType,
    Capability,
    Case,
    CustomerOrder,
    EquipmentRequirement,
    EquipmentType,
    EquipmentUnit,
    OperationSpec,
    OptimizationSettings,
    OrderItem,
    Orders,
    PartType,
    ShopFloor,
    StationType,
    VdaIdentity,
)
from lmas_kg.knowledge.resources import query
from lmas_kg.knowledge.violations import pointer

RDF_TYPE = ox.NamedNode(ns.RDF + "type")
RDFS_LABEL = ox.NamedNode(ns.RDFS + "label")
IDENTIFIER = ox.NamedNode(ns.DCTERMS + "identifier")

KIND_IRIS = {
    "agv": ns.FLERMO + "AGV",
    "robot": ns.FLERMO + "Robot",
    "fixture": ns.FLERMO + "Fixture",
    "tool": ns.FLERMO + "Tool",
    "metrology": ns.FLERMO + "Metrology",
    "transporter": ns.FLERMO + "TransporterKind",
}
KINDS_BY_IRI = {iri: kind for kind, iri in KIND_IRIS.items()}

#: The largest grid whose cells are written out one by one.
MAX_GRID_CELLS = 40_000

# The kinds of instance IRIs: id/<kind>/<json id>.
SHOP_FLOOR = "shop-floor"
PART_TYPE = "part-type"
ASSEMBLY_TYPE = "assembly-type"
OPERATION_TYPE = "operation-type"
EQUIPMENT_TYPE = "equipment-type"
STATION_TYPE = "station-type"
REQUIREMENT = "equipment-requirement"
CAPABILITY = "capability"
EQUIPMENT = "equipment"
ORDER = "order"
ORDER_ITEM = "order-item"
OPTIMIZATION = "optimization"
INPUT_FILE = "input-file"
ASSEMBLY = "assembly"
SUB_ASSEMBLY = "sub-assembly"
OPERATION = "operation"
PART = "part"

OPTIMIZATION_ID = "settings"

Location = tuple[str, str]


def f(local: str) -> ox.NamedNode:
    """A FLERMO term."""
    return ox.NamedNode(ns.FLERMO + local)


def node(kind: str, identifier: str) -> ox.NamedNode:
    return ox.NamedNode(ns.instance_iri(kind, identifier))


def cell_node(row: int, col: int) -> ox.NamedNode:
    return ox.NamedNode(ns.cell_iri(row, col))


@dataclass
class MappedCase:
    """The triples of a case and where in the seven files each node and value came from."""

    triples: list[ox.Triple] = field(default_factory=list)
    #: (subject,) or (subject, predicate) or (subject, predicate, object) IRIs/lexical forms
    #: -> (file, JSON pointer)
    locations: dict[tuple[str, ...], Location] = field(default_factory=dict)
    #: a cell IRI -> every place that names the cell
    cell_references: dict[str, list[Location]] = field(default_factory=lambda: defaultdict(list))

    def locate(
        self, focus: str, path: str | None = None, value: str | None = None
    ) -> Location | None:
        """Where a focus node (with a property and value, when known) was written."""
        for key in ((focus, path or "", value or ""), (focus, path or "")):
            if key in self.locations:
                return self.locations[key]
        return self.locations.get((focus,))


class _Builder:
    def __init__(self) -> None:
        self.out = MappedCase()
        self._cells: set[tuple[int, int]] = set()

    def add(self, s: ox.NamedNode, p: ox.NamedNode, o: ox.NamedNode | ox.Literal) -> None:
        self.out.triples.append(ox.Triple(s, p, o))

    def at(self, s: ox.NamedNode, file: str, *tokens: str | int) -> None:
        self.out.locations[(s.value,)] = (file, pointer(*tokens))

    def value(
        self,
        s: ox.NamedNode,
        p: ox.NamedNode,
        o: Any,
        file: str,
        *tokens: str | int,
        multi: bool = False,
    ) -> None:
        """Add `s p o` (a literal unless `o` is a node) and remember which JSON field it is."""
        obj = o if isinstance(o, ox.NamedNode) else ox.Literal(o)
        self.add(s, p, obj)
        key = (s.value, p.value, _text(obj)) if multi else (s.value, p.value)
        self.out.locations[key] = (file, pointer(*tokens))

    def typed(self, s: ox.NamedNode, cls: str, identifier: str) -> None:
        self.add(s, RDF_TYPE, f(cls))
        self.add(s, IDENTIFIER, ox.Literal(identifier))

    def extra(self, s: ox.NamedNode, extra: dict[str, Any]) -> None:
        if extra:
            self.add(s, f("extraFields"), ox.Literal(json.dumps(extra, ensure_ascii=False)))

    def dimensions(self, s: ox.NamedNode, dims: Iterable[float] | None, file: str, i: int) -> None:
        if dims is None:
            return
        for k, (prop, d) in enumerate(zip(("lengthM", "widthM", "heightM"), dims, strict=True)):
            self.value(s, f(prop), float(d), file, i, "dimensions_m", k)

    def cell(
        self, row: int, col: int, shop_floor: ox.NamedNode, where: Location | None
    ) -> ox.NamedNode:
        c = cell_node(row, col)
        if (row, col) not in self._cells:
            self._cells.add((row, col))
            self.add(c, RDF_TYPE, f("Cell"))
            self.add(c, f("row"), ox.Literal(row))
            self.add(c, f("col"), ox.Literal(col))
            self.add(c, f("onShopFloor"), shop_floor)
        if where is not None:
            self.out.cell_references[c.value].append(where)
        return c


def _text(term: ox.NamedNode | ox.Literal) -> str:
    return term.value


# -- JSON -> RDF ---------------------------------------------------------------------


def case_to_triples(case: Case) -> list[ox.Triple]:
    """The triples of the knowledge graph for a case (docs/vocabulary.md)."""
    return map_case(case).triples


def map_case(case: Case) -> MappedCase:
    """The triples of a case with the file and JSON pointer each node and value came from."""
    b = _Builder()
    sf = _shop_floor(b, case.shop_floor)
    for i, p in enumerate(case.part_types):
        _part_type(b, p, i)
    for i, a in enumerate(case.assembly_types):
        _assembly_type(b, a, i)
    for i, e in enumerate(case.equipment_types):
        _equipment_type(b, e, i)
    for i, s in enumerate(case.station_types):
        _station_type(b, s, i)
    transporter_types = {e.id for e in case.equipment_types if e.is_transporter}
    for i, u in enumerate(case.equipment):
        _equipment_unit(b, u, i, sf, u.equipment_type in transporter_types)
    _orders(b, case, case.orders.orders, first_order_index=0, first_assembly=0)
    _optimization(b, case.orders)
    return b.out


def orders_to_triples(
    case: Case,
    orders: Iterable[CustomerOrder],
    *,
    first_order_index: int,
    first_assembly: int,
) -> tuple[list[ox.Triple], list[AssemblyInstance]]:
    """The triples of orders added to a stored case, numbering their assemblies from
    `AH-<first_assembly>`; also the assemblies they create."""
    mapped, created = map_orders(case, orders, first_order_index, first_assembly)
    return mapped.triples, created


def map_orders(
    case: Case, orders: Iterable[CustomerOrder], first_order_index: int, first_assembly: int = 0
) -> tuple[MappedCase, list[AssemblyInstance]]:
    """`orders_to_triples` with where each node and value came from (`/orders/<i>` is the
    i-th of `orders`)."""
    b = _Builder()
    created = _orders(b, case, tuple(orders), first_order_index, first_assembly)
    return b.out, created


def equipment_unit_triples(case: Case, unit: EquipmentUnit) -> list[ox.Triple]:
    """The triples of one equipment unit added to a stored case (its cell's too)."""
    b = _Builder()
    sf = node(SHOP_FLOOR, case.shop_floor.id)
    transporter = case.equipment_type(unit.equipment_type).is_transporter
    _equipment_unit(b, unit, len(case.equipment), sf, transporter)
    return b.out.triples


def optimization_triples(orders: Orders) -> list[ox.Triple]:
    """The triples of the optimization settings (and of the order file's extra fields)."""
    b = _Builder()
    _optimization(b, orders)
    return b.out.triples


def _shop_floor(b: _Builder, sf: ShopFloor) -> ox.NamedNode:
    file = "shop_floor.json"
    s = node(SHOP_FLOOR, sf.id)
    b.at(s, file)
    b.typed(s, "ShopFloor", sf.id)
    b.value(s, f("rows"), sf.rows, file, "rows")
    b.value(s, f("cols"), sf.cols, file, "cols")
    b.value(s, f("cellSizeM"), float(sf.cell_size_m), file, "cell_size_m")
    if sf.rows > 0 and sf.cols > 0 and sf.rows * sf.cols <= MAX_GRID_CELLS:
        for r in range(sf.rows):
            for c in range(sf.cols):
                b.cell(r, c, s, None)
    ra = b.cell(*sf.resource_area, s, (file, pointer("resource_area")))
    b.value(s, f("resourceArea"), ra, file, "resource_area")
    for i, (r, c) in enumerate(sf.station_cells or ()):
        cell = b.cell(r, c, s, (file, pointer("station_cells", i)))
        b.value(s, f("stationCell"), cell, file, "station_cells", i, multi=True)
    b.extra(s, sf.extra)
    return s


def _part_type(b: _Builder, p: PartType, i: int) -> None:
    file = "part_type.json"
    s = node(PART_TYPE, p.id)
    b.at(s, file, i)
    b.typed(s, "PartType", p.id)
    if p.name is not None:
        b.value(s, RDFS_LABEL, p.name, file, i, "name")
    if p.mass_kg is not None:
        b.value(s, f("massKg"), float(p.mass_kg), file, i, "mass_kg")
    b.dimensions(s, p.dimensions_m, file, i)
    b.extra(s, p.extra)


def _assembly_type(b: _Builder, a: AssemblyType, i: int) -> None:
    file = "assembly_type.json"
    s = node(ASSEMBLY_TYPE, a.id)
    b.at(s, file, i)
    b.typed(s, "AssemblyType", a.id)
    if a.family is not None:
        b.value(s, f("family"), a.family, file, i, "family")
    if a.mass_kg is not None:
        b.value(s, f("massKg"), float(a.mass_kg), file, i, "mass_kg")
    b.dimensions(s, a.dimensions_m, file, i)
    b.extra(s, a.extra)
    for j, op in enumerate(a.operations):
        _operation_type(b, s, op, i, j)
    for k, (before, after) in enumerate(a.precedence):
        b.value(
            node(OPERATION_TYPE, before),
            f("precedes"),
            node(OPERATION_TYPE, after),
            file,
            i,
            "precedence",
            k,
            multi=True,
        )
    b.out.locations[(s.value, f("precedes").value)] = (file, pointer(i, "precedence"))


def _operation_type(b: _Builder, owner: ox.NamedNode, op: OperationSpec, i: int, j: int) -> None:
    file = "assembly_type.json"
    s = node(OPERATION_TYPE, op.operation_type)
    b.at(s, file, i, "operations", j)
    b.value(owner, f("hasOperationType"), s, file, i, "operations", j, multi=True)
    b.typed(s, "OperationType", op.operation_type)
    b.value(s, f("sequenceIndex"), j, file, i, "operations", j)
    b.value(s, f("baseTimeS"), float(op.base_time_s), file, i, "operations", j, "base_time_s")
    for k, part in enumerate(op.parts):
        b.value(
            s,
            f("requiresPartType"),
            node(PART_TYPE, part),
            file,
            i,
            "operations",
            j,
            "parts",
            k,
            multi=True,
        )
    b.extra(s, op.extra)


def _equipment_type(b: _Builder, e: EquipmentType, i: int) -> None:
    file = "assembly_equipment_type.json"
    s = node(EQUIPMENT_TYPE, e.id)
    b.at(s, file, i)
    b.typed(s, "AssemblyEquipmentType", e.id)
    b.value(s, f("hasEquipmentKind"), ox.NamedNode(KIND_IRIS[e.kind]), file, i, "kind")
    b.value(s, f("speedMS"), float(e.speed_m_s), file, i, "speed_m_s")
    if e.spare_for is not None:
        b.value(s, f("spareFor"), node(EQUIPMENT_TYPE, e.spare_for), file, i, "spare_for")
    b.extra(s, e.extra)


def _station_type(b: _Builder, st: StationType, i: int) -> None:
    file = "station_type.json"
    s = node(STATION_TYPE, st.id)
    b.at(s, file, i)
    b.typed(s, "StationType", st.id)
    b.value(s, f("setupTimeS"), float(st.setup_time_s), file, i, "setup_time_s")
    b.extra(s, st.extra)
    for j, req in enumerate(st.equipment):
        _requirement(b, s, st.id, req, i, j)
    for j, cap in enumerate(st.capabilities):
        _capability(b, s, st.id, cap, i, j)


def _requirement(
    b: _Builder, owner: ox.NamedNode, owner_id: str, req: EquipmentRequirement, i: int, j: int
) -> None:
    file = "station_type.json"
    s = node(REQUIREMENT, f"{owner_id}-{j}")
    b.at(s, file, i, "equipment", j)
    b.value(owner, f("requiresEquipment"), s, file, i, "equipment", j, multi=True)
    b.add(s, RDF_TYPE, f("EquipmentRequirement"))
    b.value(s, f("sequenceIndex"), j, file, i, "equipment", j)
    b.value(
        s,
        f("equipmentType"),
        node(EQUIPMENT_TYPE, req.equipment_type),
        file,
        i,
        "equipment",
        j,
        "equipment_type",
    )
    b.value(s, f("count"), req.count, file, i, "equipment", j, "count")
    b.extra(s, req.extra)


def _capability(
    b: _Builder, owner: ox.NamedNode, owner_id: str, cap: Capability, i: int, j: int
) -> None:
    file = "station_type.json"
    s = node(CAPABILITY, f"{owner_id}-{j}")
    b.at(s, file, i, "capabilities", j)
    b.value(owner, f("hasCapability"), s, file, i, "capabilities", j, multi=True)
    b.add(s, RDF_TYPE, f("Capability"))
    b.value(s, f("sequenceIndex"), j, file, i, "capabilities", j)
    b.value(
        s,
        f("operationType"),
        node(OPERATION_TYPE, cap.operation_type),
        file,
        i,
        "capabilities",
        j,
        "operation_type",
    )
    b.value(
        s,
        f("processingTimeS"),
        float(cap.processing_time_s),
        file,
        i,
        "capabilities",
        j,
        "processing_time_s",
    )
    b.extra(s, cap.extra)


def _equipment_unit(
    b: _Builder, u: EquipmentUnit, i: int, shop_floor: ox.NamedNode, transporter: bool
) -> None:
    file = "assembly_equipment.json"
    s = node(EQUIPMENT, u.id)
    b.at(s, file, i)
    b.typed(s, "AssemblyEquipment", u.id)
    if transporter:  # what the ontology's definition of flermo:Transporter infers
        b.add(s, RDF_TYPE, f("Transporter"))
    b.value(
        s, f("ofEquipmentType"), node(EQUIPMENT_TYPE, u.equipment_type), file, i, "equipment_type"
    )
    cell = b.cell(*u.location, shop_floor, (file, pointer(i, "location")))
    b.value(s, f("initialLocation"), cell, file, i, "location")
    if u.vda5050 is not None:
        vda = u.vda5050
        b.value(s, f("vdaManufacturer"), vda.manufacturer, file, i, "vda5050", "manufacturer")
        b.value(s, f("vdaSerialNumber"), vda.serial_number, file, i, "vda5050", "serial_number")
    b.extra(s, u.extra)


def _orders(
    b: _Builder,
    case: Case,
    orders: tuple[CustomerOrder, ...],
    first_order_index: int,
    first_assembly: int,
) -> list[AssemblyInstance]:
    """Orders, their items and the assemblies they derive; returns the assemblies."""
    file = ORDERS_FILE
    created: list[AssemblyInstance] = []
    types = {a.id: a for a in case.assembly_types}
    for i, order in enumerate(orders):
        s = node(ORDER, order.id)
        b.at(s, file, "orders", i)
        b.typed(s, "CustomerOrder", order.id)
        b.value(s, f("sequenceIndex"), first_order_index + i, file, "orders", i)
        if order.customer is not None:
            b.value(s, f("customer"), order.customer, file, "orders", i, "customer")
        es = float(order.earliest_start_s)
        b.value(s, f("earliestStartS"), es, file, "orders", i, "earliest_start_s")
        if order.latest_finish_s is not None:
            lf = float(order.latest_finish_s)
            b.value(s, f("latestFinishS"), lf, file, "orders", i, "latest_finish_s")
        if order.priority is not None:
            b.value(s, f("priority"), int(order.priority), file, "orders", i, "priority")
        b.extra(s, order.extra)
        for j, item in enumerate(order.items):
            created.extend(
                _order_item(b, s, order.id, item, i, j, types, first_assembly + len(created))
            )
        for k, name in enumerate(order.cancelled_assemblies):
            where = (file, "orders", i, "cancelled_assemblies", k)
            b.value(s, ox.NamedNode(ns.HOL + "cancelledAssembly"), node(ASSEMBLY, name), *where,
                    multi=True)  # fmt: skip
    return created


def _order_item(
    b: _Builder,
    order: ox.NamedNode,
    order_id: str,
    item: OrderItem,
    i: int,
    j: int,
    types: dict[str, AssemblyType],
    next_assembly: int,
) -> list[AssemblyInstance]:
    file = ORDERS_FILE
    s = node(ORDER_ITEM, f"{order_id}-{j}")
    b.at(s, file, "orders", i, "items", j)
    b.value(order, f("hasOrderItem"), s, file, "orders", i, "items", j, multi=True)
    b.add(s, RDF_TYPE, f("OrderItem"))
    b.value(s, f("sequenceIndex"), j, file, "orders", i, "items", j)
    at = node(ASSEMBLY_TYPE, item.assembly_type)
    b.value(s, f("assemblyType"), at, file, "orders", i, "items", j, "assembly_type")
    b.value(s, f("quantity"), item.quantity, file, "orders", i, "items", j, "quantity")
    b.extra(s, item.extra)
    created = []
    assembly_type = types.get(item.assembly_type)
    for k in range(max(item.quantity, 0)):
        instance = AssemblyInstance(f"AH-{next_assembly + k}", item.assembly_type, order_id)
        created.append(instance)
        _assembly(b, instance, order, at, assembly_type)
    return created


def _assembly(
    b: _Builder,
    instance: AssemblyInstance,
    order: ox.NamedNode,
    assembly_type: ox.NamedNode,
    spec: AssemblyType | None,
) -> None:
    """The individuals an ordered assembly derives: it, its sub-assembly, operations, parts."""
    a = node(ASSEMBLY, instance.id)
    b.typed(a, "Assembly", instance.id)
    b.add(a, f("ofAssemblyType"), assembly_type)
    b.add(a, f("forOrder"), order)
    sub = node(SUB_ASSEMBLY, instance.id)
    b.typed(sub, "SubAssembly", instance.id)
    b.add(sub, f("ofAssembly"), a)
    if spec is None:  # an unknown assembly type: SHACL reports it
        return
    for op in spec.operations:
        op_id = instance.operation_id(op.operation_type)
        o = node(OPERATION, op_id)
        b.typed(o, "Operation", op_id)
        b.add(o, f("ofOperationType"), node(OPERATION_TYPE, op.operation_type))
        b.add(o, f("ofAssembly"), a)
        for part in op.parts:
            part_id = f"{op_id}-{part}"
            p = node(PART, part_id)
            b.typed(p, "Part", part_id)
            b.add(p, f("ofPartType"), node(PART_TYPE, part))
            b.add(p, f("partOf"), a)
            b.add(o, f("usesPart"), p)


def _optimization(b: _Builder, orders: Orders) -> None:
    file = ORDERS_FILE
    opt = orders.optimization
    s = node(OPTIMIZATION, OPTIMIZATION_ID)
    b.at(s, file, "optimization")
    b.typed(s, "OptimizationSettings", OPTIMIZATION_ID)
    b.value(s, f("objective"), opt.objective, file, "optimization", "objective")
    b.value(s, f("timeLimitS"), float(opt.time_limit_s), file, "optimization", "time_limit_s")
    b.value(
        s,
        f("completionGraph"),
        bool(opt.completion_graph),
        file,
        "optimization",
        "completion_graph",
    )
    b.value(s, f("animation"), bool(opt.animation), file, "optimization", "animation")
    b.extra(s, opt.extra)
    if orders.extra:
        b.extra(node(INPUT_FILE, ORDERS_FILE), orders.extra)


# -- RDF -> JSON ---------------------------------------------------------------------


def triples_to_case(triples: Iterable[ox.Triple], *, name: str = "case") -> Case:
    """The case that a set of knowledge-graph triples describes."""
    scratch = ox.Store()
    scratch.extend(ox.Quad(t.subject, t.predicate, t.object, ox.DefaultGraph()) for t in triples)
    return read_graph(scratch.query, name)


def _rows(run: Any, name: str) -> list[dict[str, Any]]:
    solutions = run(query(f"knowledge/{name}.rq"))
    names = [v.value for v in solutions.variables]
    return [{n: _py(s[n]) for n in names} for s in solutions]


def _py(term: Any) -> Any:
    """A term as a Python value: a literal by its datatype, an IRI as its string."""
    if term is None:
        return None
    if isinstance(term, ox.Literal):
        dt = term.datatype.value
        if dt == ns.XSD + "integer":
            return int(term.value)
        if dt == ns.XSD + "double":
            return float(term.value)
        if dt == ns.XSD + "boolean":
            return term.value in ("true", "1")
        return term.value
    return term.value


def _extra(text: str | None) -> dict[str, Any]:
    return {} if text is None else json.loads(text)


def _dims(row: dict[str, Any]) -> tuple[float, float, float] | None:
    dims = (row["length"], row["width"], row["height"])
    return None if any(d is None for d in dims) else dims


def natural_key(text: str) -> tuple[tuple[int, int, str], ...]:
    """Sort key putting `rt1_2` before `rt1_10`."""
    return tuple(
        (0, int(part), "") if part.isdigit() else (1, 0, part.casefold())
        for part in re.split(r"(\d+)", text)
        if part
    )


def read_graph(run: Any, name: str) -> Case:
    """The case a graph describes, `run` answering its SELECT queries (`LookupError` when
    it holds none)."""
    sf_rows = _rows(run, "shop_floor")
    if not sf_rows:
        raise LookupError("the knowledge graph holds no shop floor: no case is loaded")
    sf = sf_rows[0]
    cells = [(r["row"], r["col"]) for r in _rows(run, "station_cells")]
    shop_floor = ShopFloor(
        id=sf["id"],
        rows=sf["rows"],
        cols=sf["cols"],
        cell_size_m=sf["cellSize"],
        resource_area=(sf["raRow"], sf["raCol"]),
        station_cells=tuple(sorted(cells)) if cells else None,
        extra=_extra(sf["extra"]),
    )

    part_types = [
        PartType(r["id"], r["name"], r["mass"], _dims(r), _extra(r["extra"]))
        for r in _rows(run, "part_types")
    ]

    parts: dict[str, list[str]] = defaultdict(list)
    for r in _rows(run, "operation_parts"):
        parts[r["operationType"]].append(r["partType"])
    ops: dict[str, list[tuple[int, OperationSpec]]] = defaultdict(list)
    for r in _rows(run, "operation_types"):
        spec = OperationSpec(
            r["operationType"],
            r["baseTime"],
            tuple(sorted(parts[r["operationType"]], key=natural_key)),
            _extra(r["extra"]),
        )
        ops[r["assemblyType"]].append((r["index"], spec))
    index = {spec.operation_type: k for specs in ops.values() for k, spec in specs}
    edges: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for r in _rows(run, "precedence"):
        edges[r["assemblyType"]].append((r["before"], r["after"]))
    assembly_types = [
        AssemblyType(
            id=r["id"],
            operations=tuple(spec for _, spec in sorted(ops[r["id"]], key=lambda x: x[0])),
            precedence=tuple(sorted(edges[r["id"]], key=lambda e: (index[e[0]], index[e[1]]))),
            family=r["family"],
            mass_kg=r["mass"],
            dimensions_m=_dims(r),
            extra=_extra(r["extra"]),
        )
        for r in _rows(run, "assembly_types")
    ]

    equipment_types = [
        EquipmentType(
            r["id"], KINDS_BY_IRI[r["kind"]], r["speed"], r["spareFor"], _extra(r["extra"])
        )
        for r in _rows(run, "equipment_types")
    ]

    reqs: dict[str, list[tuple[int, EquipmentRequirement]]] = defaultdict(list)
    for r in _rows(run, "station_equipment"):
        reqs[r["stationType"]].append(
            (r["index"], EquipmentRequirement(r["equipmentType"], r["count"], _extra(r["extra"])))
        )
    caps: dict[str, list[tuple[int, Capability]]] = defaultdict(list)
    for r in _rows(run, "station_capabilities"):
        caps[r["stationType"]].append(
            (r["index"], Capability(r["operationType"], r["processingTime"], _extra(r["extra"])))
        )
    station_types = [
        StationType(
            id=r["id"],
            setup_time_s=r["setupTime"],
            equipment=tuple(x for _, x in sorted(reqs[r["id"]], key=lambda x: x[0])),
            capabilities=tuple(x for _, x in sorted(caps[r["id"]], key=lambda x: x[0])),
            extra=_extra(r["extra"]),
        )
        for r in _rows(run, "station_types")
    ]

    units = [
        EquipmentUnit(
            r["id"],
            r["equipmentType"],
            (r["row"], r["col"]),
            _extra(r["extra"]),
            VdaIdentity(r["manufacturer"], r["serialNumber"]) if r["manufacturer"] else None,
        )
        for r in _rows(run, "equipment_units")
    ]

    items: dict[str, list[tuple[int, OrderItem]]] = defaultdict(list)
    for r in _rows(run, "order_items"):
        items[r["order"]].append(
            (r["index"], OrderItem(r["assemblyType"], r["quantity"], _extra(r["extra"])))
        )
    cancelled: dict[str, list[str]] = defaultdict(list)
    for r in _rows(run, "cancelled_assemblies"):
        cancelled[r["order"]].append(r["assembly"])
    order_rows = sorted(_rows(run, "orders"), key=lambda r: r["index"])
    orders = [
        CustomerOrder(
            id=r["id"],
            items=tuple(x for _, x in sorted(items[r["id"]], key=lambda x: x[0])),
            customer=r["customer"],
            earliest_start_s=r["earliestStart"],
            latest_finish_s=r["latestFinish"],
            priority=r["priority"],
            extra=_extra(r["extra"]),
            cancelled_assemblies=tuple(sorted(cancelled[r["id"]], key=natural_key)),
        )
        for r in order_rows
    ]
    opt_rows = _rows(run, "optimization")
    if opt_rows:
        o = opt_rows[0]
        optimization = OptimizationSettings(
            o["objective"], o["timeLimit"], o["completionGraph"], o["animation"], _extra(o["extra"])
        )
        file_extra = _extra(o["fileExtra"])
    else:
        optimization, file_extra = OptimizationSettings(), {}

    def by_id(xs: list[Any]) -> tuple[Any, ...]:
        return tuple(sorted(xs, key=lambda x: natural_key(x.id)))

    return Case(
        shop_floor=shop_floor,
        part_types=by_id(part_types),
        assembly_types=by_id(assembly_types),
        equipment_types=by_id(equipment_types),
        station_types=by_id(station_types),
        equipment=by_id(units),
        orders=Orders(tuple(orders), optimization, file_extra),
        name=name,
    )
