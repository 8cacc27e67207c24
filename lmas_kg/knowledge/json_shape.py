"""First check of a case: the JSON shape of each of the seven files (docs/inputs.md).

Required fields, JSON types, the id pattern, ids unique within their file, cells as
`[row, col]` integers, equipment kinds from the allowed set, finite numbers, non-empty
lists where an empty one means nothing can be built, and the few checks within one file
that the RDF mapping needs to be faithful (operation types unique across assembly types,
precedence edges over the type's own operations, no repeated entry in a list that the
graph holds as a set). Everything that relates files to each other, and every range of
values, is the SHACL shapes' job (`shapes/`). All violations are reported at once.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from lmas_kg.knowledge.case import EQUIPMENT_KINDS
from lmas_kg.knowledge.violations import Violation, pointer

ID_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_.-]*$")
VDA_NAME = re.compile(r"[A-Za-z0-9_.:\-]+")  # a VDA 5050 topic level

Path = tuple[str | int, ...]

_TYPE_NAMES = {
    "object": "a JSON object",
    "list": "a list",
    "str": "a string",
    "int": "a whole number",
    "number": "a number",
    "bool": "true or false",
}


def parse_json(file: str, text: str | bytes) -> tuple[Any, list[Violation]]:
    """The parsed content of one file, or a violation naming the line and column."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            return None, [
                Violation(file, "/", "json-syntax", f"The file is not UTF-8 text ({exc.reason}).")
            ]
    try:
        return json.loads(text), []
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}"
        return None, [
            Violation(file, where, "json-syntax", f"The file is not valid JSON: {exc.msg}.")
        ]


def check_file(name: str, content: Any) -> list[Violation]:
    """The shape violations of one parsed file, `name` being one of `case.FILES`."""
    check = _Checker(name)
    _CHECKS[name](check, content)
    return check.violations


def missing_file(name: str) -> Violation:
    return Violation(name, "/", "file-missing", f"The case has no {name}; it is required.")


class _Checker:
    """Collects the violations of one file."""

    def __init__(self, file: str) -> None:
        self.file = file
        self.violations: list[Violation] = []

    def add(self, path: Path, rule: str, message: str) -> None:
        self.violations.append(Violation(self.file, pointer(*path), rule, message))

    # -- JSON types ------------------------------------------------------------

    def is_type(self, value: Any, kind: str, path: Path, what: str) -> bool:
        ok = {
            "object": isinstance(value, dict),
            "list": isinstance(value, list),
            "str": isinstance(value, str),
            "int": isinstance(value, int) and not isinstance(value, bool),
            "number": isinstance(value, int | float) and not isinstance(value, bool),
            "bool": isinstance(value, bool),
        }[kind]
        if not ok:
            self.add(path, "type", f"{what} must be {_TYPE_NAMES[kind]}, not {_describe(value)}.")
            return False
        if kind == "number" and not math.isfinite(value):
            self.add(path, "number-finite", f"{what} must be a finite number, not {value}.")
            return False
        return True

    def field(
        self, obj: dict[str, Any], key: str, kind: str, path: Path, what: str, *, required: bool
    ) -> bool:
        """Check `obj[key]`; True when present and of the right type."""
        if key not in obj:
            if required:
                self.add((*path, key), "required", f"{what} is missing the required field {key!r}.")
            return False
        if obj[key] is None and not required:
            return False
        return self.is_type(obj[key], kind, (*path, key), f"{key!r} of {what}")

    def identifier(self, obj: dict[str, Any], key: str, path: Path, what: str) -> str | None:
        if not self.field(obj, key, "str", path, what, required=True):
            return None
        value = str(obj[key])
        if not ID_PATTERN.match(value):
            self.add(
                (*path, key),
                "id-pattern",
                f"{key!r} of {what} is {value!r}; an id starts with a letter and has only "
                "letters, digits, '_', '.' and '-'.",
            )
            return None
        return value

    def cell(self, value: Any, path: Path, what: str) -> tuple[int, int] | None:
        if (
            isinstance(value, list)
            and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        ):
            return (value[0], value[1])
        self.add(path, "cell-shape", f"{what} must be a cell [row, col] of two whole numbers.")
        return None

    def dimensions(self, obj: dict[str, Any], path: Path, what: str) -> None:
        if obj.get("dimensions_m") is None:
            return
        value = obj["dimensions_m"]
        where = (*path, "dimensions_m")
        if not (isinstance(value, list) and len(value) == 3):
            self.add(
                where,
                "type",
                f"'dimensions_m' of {what} must be three numbers [length, width, height].",
            )
            return
        for i, v in enumerate(value):
            self.is_type(v, "number", (*where, i), f"dimension {i} of {what}")

    def nonempty(self, obj: dict[str, Any], key: str, path: Path, what: str, why: str) -> None:
        if isinstance(obj.get(key), list) and not obj[key]:
            self.add((*path, key), "list-nonempty", f"{what} lists no {key}; {why}.")

    def unique_ids(self, items: list[tuple[str, Path]], what: str) -> None:
        seen: dict[str, Path] = {}
        for ident, path in items:
            if ident in seen:
                self.add(
                    path,
                    "id-unique",
                    f"The {what} id {ident!r} is used twice in this file "
                    f"(first at {pointer(*seen[ident])}).",
                )
            else:
                seen[ident] = path

    def no_repeats(self, values: list[Any], path: Path, what: str) -> None:
        seen: set[str] = set()
        for i, value in enumerate(values):
            key = json.dumps(value)
            if key in seen:
                self.add((*path, i), "duplicate-entry", f"{what} lists {key} twice; list it once.")
            seen.add(key)

    def array_of_objects(self, content: Any, what: str) -> list[tuple[int, dict[str, Any]]]:
        if not self.is_type(content, "list", (), "The file"):
            return []
        out = []
        for i, item in enumerate(content):
            if self.is_type(item, "object", (i,), f"Entry {i} ({what})"):
                out.append((i, item))
        return out


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return f"the number {value}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return "a list"
    return "an object"


def _label(obj: dict[str, Any], fallback: str) -> str:
    ident = obj.get("id")
    return f"{fallback} {ident!r}" if isinstance(ident, str) else fallback


# -- the seven files ----------------------------------------------------------------


def _shop_floor(c: _Checker, content: Any) -> None:
    if not c.is_type(content, "object", (), "The file"):
        return
    what = "the shop floor"
    c.identifier(content, "id", (), what)
    c.field(content, "rows", "int", (), what, required=True)
    c.field(content, "cols", "int", (), what, required=True)
    c.field(content, "cell_size_m", "number", (), what, required=True)
    if "resource_area" in content:
        c.cell(content["resource_area"], ("resource_area",), "'resource_area'")
    else:
        c.add(
            ("resource_area",), "required", f"{what} is missing the required field 'resource_area'."
        )
    if c.field(content, "station_cells", "list", (), what, required=False):
        cells = content["station_cells"]
        if not cells:
            c.add(
                ("station_cells",),
                "list-nonempty",
                "'station_cells' is empty, so no station could ever be formed; list at least one "
                "cell or leave the field out to allow every cell but the resource area.",
            )
        ok = [
            cell
            for i, cell in enumerate(cells)
            if c.cell(cell, ("station_cells", i), f"station cell {i}")
        ]
        if len(ok) == len(cells):
            c.no_repeats(cells, ("station_cells",), "'station_cells'")


def _part_types(c: _Checker, content: Any) -> None:
    ids: list[tuple[str, Path]] = []
    for i, obj in c.array_of_objects(content, "a part type"):
        what = _label(obj, f"part type {i}")
        if (ident := c.identifier(obj, "id", (i,), what)) is not None:
            ids.append((ident, (i, "id")))
        c.field(obj, "name", "str", (i,), what, required=False)
        c.field(obj, "mass_kg", "number", (i,), what, required=False)
        c.dimensions(obj, (i,), what)
    c.unique_ids(ids, "part type")


def _assembly_types(c: _Checker, content: Any) -> None:
    ids: list[tuple[str, Path]] = []
    owner: dict[str, int] = {}
    for i, obj in c.array_of_objects(content, "an assembly type"):
        what = _label(obj, f"assembly type {i}")
        if (ident := c.identifier(obj, "id", (i,), what)) is not None:
            ids.append((ident, (i, "id")))
        c.field(obj, "family", "str", (i,), what, required=False)
        c.field(obj, "mass_kg", "number", (i,), what, required=False)
        c.dimensions(obj, (i,), what)
        own: set[str] = set()
        if c.field(obj, "operations", "list", (i,), what, required=True):
            c.nonempty(
                obj, "operations", (i,), what, "an assembly type needs at least one operation"
            )
            for j, op in enumerate(obj["operations"]):
                path = (i, "operations", j)
                op_what = f"operation {j} of {what}"
                if not c.is_type(op, "object", path, op_what):
                    continue
                op_type = c.identifier(op, "operation_type", path, op_what)
                c.field(op, "base_time_s", "number", path, op_what, required=True)
                if c.field(op, "parts", "list", path, op_what, required=False):
                    parts = op["parts"]
                    typed = [
                        c.is_type(p, "str", (*path, "parts", k), f"part {k} of {op_what}")
                        for k, p in enumerate(parts)
                    ]
                    if all(typed):
                        c.no_repeats(parts, (*path, "parts"), f"'parts' of {op_what}")
                if op_type is None:
                    continue
                if op_type in owner:
                    c.add(
                        (*path, "operation_type"),
                        "operation-type-unique",
                        f"Operation type {op_type!r} appears twice (also in assembly type entry "
                        f"{owner[op_type]}); operation types are unique across all assembly types.",
                    )
                else:
                    owner[op_type] = i
                own.add(op_type)
        if c.field(obj, "precedence", "list", (i,), what, required=False):
            edges = obj["precedence"]
            well_formed = True
            for k, edge in enumerate(edges):
                path = (i, "precedence", k)
                if not (
                    isinstance(edge, list)
                    and len(edge) == 2
                    and all(isinstance(e, str) for e in edge)
                ):
                    c.add(
                        path,
                        "type",
                        f"Precedence edge {k} of {what} must be a pair [before, after] of "
                        "operation types.",
                    )
                    well_formed = False
                    continue
                for end, op_type in zip(("before", "after"), edge, strict=True):
                    if op_type not in own:
                        c.add(
                            path,
                            "precedence-own-operations",
                            f"Precedence edge {edge} of {what} names {op_type!r} ({end}), which is "
                            "not one of this assembly type's operations.",
                        )
            if well_formed:
                c.no_repeats(edges, (i, "precedence"), f"The precedence of {what}")
    c.unique_ids(ids, "assembly type")


def _equipment_types(c: _Checker, content: Any) -> None:
    ids: list[tuple[str, Path]] = []
    for i, obj in c.array_of_objects(content, "an equipment type"):
        what = _label(obj, f"equipment type {i}")
        if (ident := c.identifier(obj, "id", (i,), what)) is not None:
            ids.append((ident, (i, "id")))
        if (
            c.field(obj, "kind", "str", (i,), what, required=True)
            and obj["kind"] not in EQUIPMENT_KINDS
        ):
            c.add(
                (i, "kind"),
                "kind-allowed",
                f"The kind {obj['kind']!r} of {what} is unknown; use one of "
                f"{', '.join(EQUIPMENT_KINDS)}.",
            )
        c.field(obj, "speed_m_s", "number", (i,), what, required=True)
        c.field(obj, "spare_for", "str", (i,), what, required=False)
    c.unique_ids(ids, "equipment type")


def _station_types(c: _Checker, content: Any) -> None:
    ids: list[tuple[str, Path]] = []
    for i, obj in c.array_of_objects(content, "a station type"):
        what = _label(obj, f"station type {i}")
        if (ident := c.identifier(obj, "id", (i,), what)) is not None:
            ids.append((ident, (i, "id")))
        c.field(obj, "setup_time_s", "number", (i,), what, required=True)
        if c.field(obj, "equipment", "list", (i,), what, required=True):
            c.nonempty(obj, "equipment", (i,), what, "a station is formed from equipment units")
            for j, req in enumerate(obj["equipment"]):
                path = (i, "equipment", j)
                req_what = f"equipment requirement {j} of {what}"
                if c.is_type(req, "object", path, req_what):
                    c.field(req, "equipment_type", "str", path, req_what, required=True)
                    c.field(req, "count", "int", path, req_what, required=True)
        if c.field(obj, "capabilities", "list", (i,), what, required=True):
            c.nonempty(obj, "capabilities", (i,), what, "a station type must offer an operation")
            for j, cap in enumerate(obj["capabilities"]):
                path = (i, "capabilities", j)
                cap_what = f"capability {j} of {what}"
                if c.is_type(cap, "object", path, cap_what):
                    c.field(cap, "operation_type", "str", path, cap_what, required=True)
                    c.field(cap, "processing_time_s", "number", path, cap_what, required=True)
    c.unique_ids(ids, "station type")


def _equipment_units(c: _Checker, content: Any) -> None:
    ids: list[tuple[str, Path]] = []
    for i, obj in c.array_of_objects(content, "an equipment unit"):
        what = _label(obj, f"equipment unit {i}")
        if (ident := c.identifier(obj, "id", (i,), what)) is not None:
            ids.append((ident, (i, "id")))
        c.field(obj, "equipment_type", "str", (i,), what, required=True)
        if "location" in obj:
            c.cell(obj["location"], (i, "location"), f"'location' of {what}")
        else:
            c.add((i, "location"), "required", f"{what} is missing the required field 'location'.")
        if c.field(obj, "vda5050", "object", (i,), what, required=False):
            _vda_identity(c, obj["vda5050"], (i, "vda5050"), f"'vda5050' of {what}")
    c.unique_ids(ids, "equipment unit")


def _vda_identity(c: _Checker, obj: dict[str, Any], path: Path, what: str) -> None:
    """Both names are topic levels, so only VDA 5050's characters (its section 6.3)."""
    for key in ("manufacturer", "serial_number"):
        if c.field(obj, key, "str", path, what, required=True) and not VDA_NAME.fullmatch(obj[key]):
            c.add(
                (*path, key),
                "vda5050-name",
                f"{key!r} of {what} is {obj[key]!r}; a VDA 5050 topic level has only "
                "letters, digits, '_', '.', ':' and '-'.",
            )


def _cancelled_assemblies(
    c: _Checker, obj: dict[str, Any], path: Path, what: str, own: range
) -> None:
    """`cancelled_assemblies` lists assemblies of this order (`AH-<n>`, n in `own`)."""
    if not c.field(obj, "cancelled_assemblies", "list", path, what, required=False):
        return
    names = {f"AH-{n}" for n in own}
    for k, name in enumerate(obj["cancelled_assemblies"]):
        if name not in names:
            c.add(
                (*path, "cancelled_assemblies", k),
                "cancelled-assembly-of-order",
                f"{name!r} in 'cancelled_assemblies' of {what} is not one of its assemblies "
                f"({', '.join(sorted(names)) or 'none'}).",
            )


def _customer_orders(c: _Checker, content: Any) -> None:
    if not c.is_type(content, "object", (), "The file"):
        return
    ids: list[tuple[str, Path]] = []
    numbered = 0  # assemblies numbered so far (AH-<n>, over the orders in file order)
    if c.field(content, "orders", "list", (), "the customer order file", required=True):
        for i, obj in enumerate(content["orders"]):
            path: Path = ("orders", i)
            if not c.is_type(obj, "object", path, f"Order {i}"):
                continue
            what = _label(obj, f"order {i}")
            if (ident := c.identifier(obj, "id", path, what)) is not None:
                ids.append((ident, (*path, "id")))
            c.field(obj, "customer", "str", path, what, required=False)
            c.field(obj, "earliest_start_s", "number", path, what, required=False)
            c.field(obj, "latest_finish_s", "number", path, what, required=False)
            c.field(obj, "priority", "int", path, what, required=False)
            first = numbered
            if c.field(obj, "items", "list", path, what, required=True):
                c.nonempty(obj, "items", path, what, "an order must ask for at least one assembly")
                for j, item in enumerate(obj["items"]):
                    ipath = (*path, "items", j)
                    item_what = f"item {j} of {what}"
                    if c.is_type(item, "object", ipath, item_what):
                        c.field(item, "assembly_type", "str", ipath, item_what, required=True)
                        if c.field(item, "quantity", "int", ipath, item_what, required=True):
                            numbered += max(item["quantity"], 0)
            _cancelled_assemblies(c, obj, path, what, range(first, numbered))
    if c.field(content, "optimization", "object", (), "the customer order file", required=False):
        opt = content["optimization"]
        path = ("optimization",)
        what = "the optimization settings"
        c.field(opt, "objective", "str", path, what, required=False)
        c.field(opt, "time_limit_s", "number", path, what, required=False)
        c.field(opt, "completion_graph", "bool", path, what, required=False)
        c.field(opt, "animation", "bool", path, what, required=False)
    c.unique_ids(ids, "order")


_CHECKS = {
    "shop_floor.json": _shop_floor,
    "part_type.json": _part_types,
    "assembly_type.json": _assembly_types,
    "assembly_equipment_type.json": _equipment_types,
    "station_type.json": _station_types,
    "assembly_equipment.json": _equipment_units,
    "customer_order.json": _customer_orders,
}
