"""Cases and orders into the knowledge graph, and the knowledge graph back out as files.

Nothing reaches the store unless everything passed validation: a rejected case or order
raises `InvalidInput` with every violation and leaves the store exactly as it was. What
is accepted is written in one transaction.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import re
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyoxigraph as ox

from lmas_kg.knowledge import json_shape, mapping
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import ORDERS_FILE, AssemblyInstance, Case, EquipmentUnit, Orders
from lmas_kg.knowledge.resources import query
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.validation import (
    ORDER_POINTER,
    check_added_orders,
    check_case,
    check_case_dir,
    prepare_added_orders,
)
from lmas_kg.knowledge.violations import InvalidInput, Violation

EQUIPMENT_FILE = "assembly_equipment.json"


def load_case(store: KnowledgeStore, case: Path | str | Mapping[str, Any] | Case) -> Case:
    """Validate a case (a folder, the seven files keyed by name, or a `Case`) and make it the
    content of the knowledge graph, replacing what was there, in one transaction."""
    if isinstance(case, Path | str):
        outcome = check_case_dir(case)
    elif isinstance(case, Case):
        outcome = check_case(case.to_json_files(), source=case.name)
    else:
        outcome = check_case(case)
    if not outcome.valid or outcome.case is None or outcome.mapped is None:
        raise InvalidInput(outcome.violations)
    store.replace_graph(ns.KNOWLEDGE_GRAPH, outcome.mapped.triples)
    return outcome.case


def read_case(store: KnowledgeStore, *, name: str = "case") -> Case:
    """The case the knowledge graph holds (`LookupError` when none is loaded).

    Memoised per store and `knowledge_version` (which moves on every write that may touch
    the knowledge graph): the service reads the case on every order, command and view while
    the execution writes elsewhere. A `Case` is immutable, so one object serves every
    caller."""
    key = (store.changes_id, store.knowledge_version, name)
    with _READ_LOCK:
        case = _READ.get(key)
        if case is not None:
            _READ.move_to_end(key)
            return case
    graph = ox.NamedNode(ns.KNOWLEDGE_GRAPH)
    case = mapping.read_graph(lambda q: store.raw_query(q, default_graph=graph), name)
    with _READ_LOCK:
        _READ[key] = case
        while len(_READ) > _READ_KEPT:
            _READ.popitem(last=False)
    return case


_READ: collections.OrderedDict[tuple[int, int, str], Case] = collections.OrderedDict()
_READ_KEPT = 8  # cases remembered (a test process loads many)
_READ_LOCK = threading.Lock()


def export_case(store: KnowledgeStore, out_dir: Path | str) -> Case:
    """Write the knowledge graph as the seven files of a case folder."""
    case = read_case(store)
    case.write(Path(out_dir))
    return case


def prepare_orders(store: KnowledgeStore) -> None:
    """Ready `submit_orders` for the stored case (read, and mapped without its orders, both
    memoised), so that its first order is accepted as fast as the next ones; nothing when
    no case is stored."""
    with contextlib.suppress(LookupError):
        prepare_added_orders(read_case(store))


def submit_orders(store: KnowledgeStore, customer_order: Any) -> list[AssemblyInstance]:
    """Add the orders of a customer_order.json content (parsed, or its text) to the stored
    case, with the assemblies they derive numbered after the stored ones, in one
    transaction. An `optimization` object in the content replaces the stored settings.
    Returns the new assemblies; raises `InvalidInput` (storing nothing) when an order is
    malformed, names what the stored case lacks, or reuses a stored order's id."""
    content = customer_order
    if isinstance(content, str | bytes):
        content, syntax = json_shape.parse_json(ORDERS_FILE, content)
        if syntax:
            raise InvalidInput(syntax)
    violations = json_shape.check_file(ORDERS_FILE, content)
    if violations:
        raise InvalidInput(violations)
    new = Orders.from_json(content)

    with store.write_lock:
        try:
            stored = read_case(store)
        except LookupError:
            raise InvalidInput(
                [Violation(ORDERS_FILE, "/", "case-loaded", "No case is loaded to take orders.")]
            ) from None
        n_stored = len(stored.orders.orders)
        known = {o.id for o in stored.orders.orders}
        violations = [
            Violation(
                ORDERS_FILE,
                f"/orders/{i}/id",
                "order-id-new",
                f"An order {order.id!r} is already stored; give the new order another id.",
            )
            for i, order in enumerate(new.orders)
            if order.id in known
        ]
        fresh = [i for i, order in enumerate(new.orders) if order.id not in known]
        replaces_settings = "optimization" in content
        merged = dataclasses.replace(
            stored,
            orders=Orders(
                stored.orders.orders + tuple(new.orders[i] for i in fresh),
                new.optimization if replaces_settings else stored.orders.optimization,
                stored.orders.extra | new.extra,
            ),
        )
        added = check_added_orders(merged, n_stored)  # the stored case is valid already
        violations += [_relative_to_new(v, n_stored, fresh) for v in added]
        if violations:
            raise InvalidInput(violations)

        next_order, next_assembly = _next_numbers(store)
        triples, created = mapping.orders_to_triples(
            merged, new.orders, first_order_index=next_order, first_assembly=next_assembly
        )
        graph = f"<{ns.KNOWLEDGE_GRAPH}>"
        parts = []
        if replaces_settings or new.extra:
            for subject in (
                mapping.node(mapping.OPTIMIZATION, mapping.OPTIMIZATION_ID),
                mapping.node(mapping.INPUT_FILE, ORDERS_FILE),
            ):
                parts.append(f"DELETE WHERE {{ GRAPH {graph} {{ {subject} ?p ?o }} }}")
            triples += mapping.optimization_triples(merged.orders)
        parts.append(f"INSERT DATA {{ GRAPH {graph} {{ {_ntriples(triples)} }} }}")
        store.update(" ;\n".join(parts))
    return created


def add_equipment_unit(store: KnowledgeStore, entry: Any) -> tuple[Case, EquipmentUnit]:
    """Add one unit, an assembly_equipment.json entry, to the stored case: checked as the
    file is (its JSON shape, then the SHACL shapes over the case with the unit appended),
    every violation told at the entry's own pointer (`/location`). Returns the case with
    the unit and the unit; raises `InvalidInput` (storing nothing) when it is malformed,
    names an unknown type or a cell off the floor, or reuses a stored unit's id."""
    violations = json_shape.check_file(EQUIPMENT_FILE, [entry])
    if violations:
        raise InvalidInput([_entry_relative(v, 0) for v in violations])
    unit = EquipmentUnit.from_json(entry)
    with store.write_lock:
        try:
            stored = read_case(store)
        except LookupError:
            raise InvalidInput(
                [Violation(EQUIPMENT_FILE, "/", "case-loaded", "No case is loaded to add to.")]
            ) from None
        if any(u.id == unit.id for u in stored.equipment):
            message = f"A unit {unit.id!r} is already stored; give the new unit another id."
            raise InvalidInput([Violation(EQUIPMENT_FILE, "/id", "id-unique", message)])
        merged = dataclasses.replace(stored, equipment=(*stored.equipment, unit))
        outcome = check_case(merged.to_json_files(), source=stored.name)
        if outcome.violations:
            n = len(stored.equipment)
            raise InvalidInput([_entry_relative(v, n) for v in outcome.violations])
        triples = mapping.equipment_unit_triples(stored, unit)
        graph = f"<{ns.KNOWLEDGE_GRAPH}>"
        store.update(f"INSERT DATA {{ GRAPH {graph} {{ {_ntriples(triples)} }} }}")
    return merged, unit


def _entry_relative(v: Violation, index: int) -> Violation:
    """A violation at `/<index>/...` of assembly_equipment.json told at the entry's own
    pointer (`/...`, `/` for the entry as a whole)."""
    prefix = f"/{index}"
    if v.file != EQUIPMENT_FILE or not (
        v.location == prefix or v.location.startswith(prefix + "/")
    ):
        return v
    return dataclasses.replace(v, location=v.location[len(prefix) :] or "/")


def _relative_to_new(v: Violation, n_stored: int, fresh: list[int]) -> Violation:
    """A merged-case violation told in terms of the submitted file's order positions
    (`fresh[k]` is the submitted position of the k-th order appended to the stored ones)."""
    match = ORDER_POINTER.match(v.location)
    if v.file != ORDERS_FILE or match is None or int(match.group(1)) < n_stored:
        return v
    where = f"/orders/{fresh[int(match.group(1)) - n_stored]}{match.group(2) or ''}"
    return dataclasses.replace(v, location=where)


def _knowledge_rows(store: KnowledgeStore, name: str) -> ox.QuerySolutions:
    """The answer of `queries/knowledge/<name>.rq` over the knowledge graph alone."""
    graph = ox.NamedNode(ns.KNOWLEDGE_GRAPH)
    solutions = store.raw_query(query(f"knowledge/{name}.rq"), default_graph=graph)
    if not isinstance(solutions, ox.QuerySolutions):
        raise TypeError(f"queries/knowledge/{name}.rq is not a SELECT")
    return solutions


def _next_numbers(store: KnowledgeStore) -> tuple[int, int]:
    """The next order position and the next assembly number `n` of `AH-<n>`."""
    positions = [int(s["index"].value) for s in _knowledge_rows(store, "orders")]
    numbers = []
    for s in _knowledge_rows(store, "assembly_numbers"):
        match = re.fullmatch(r"AH-(\d+)", s["id"].value)
        if match:
            numbers.append(int(match.group(1)))
    return max(positions, default=-1) + 1, max(numbers, default=-1) + 1


def _ntriples(triples: list[ox.Triple]) -> str:
    return " .\n".join(f"{t.subject} {t.predicate} {t.object}" for t in triples)
