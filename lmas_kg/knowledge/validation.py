"""Is a case fit to enter the knowledge graph? JSON shape first, then the SHACL shapes.

`validate_files` and `validate_case_dir` answer with every violation at once (an empty
list means valid). The JSON shape of each file is checked first (`json_shape`); when any
file is malformed the SHACL stage is skipped, since the case cannot be mapped to RDF.
Otherwise the case is mapped (`mapping.map_case`) and pyshacl runs the shapes of
`shapes/` over the mapped case plus Holontology's class membership (its `rdf:type` and
`rdfs:subClassOf` triples, loaded once), without inference. The data graph is an
in-memory Oxigraph store, which pyshacl supports natively: it evaluates the core
constraints itself and hands each SPARQL-based constraint, with `$this` pre-bound, to
Oxigraph. Each SHACL result is told back as a file, a JSON pointer, the shape's rule id
(its `dcterms:identifier`) and its message.
"""

from __future__ import annotations

import json
import re
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache, lru_cache
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import pyoxigraph as ox
import pyshacl
import rdflib
from rdflib.namespace import DCTERMS, RDF, RDFS, SH

from lmas_kg.knowledge import json_shape, mapping
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import FILES, ORDERS_FILE, Case
from lmas_kg.knowledge.mapping import MappedCase, map_case
from lmas_kg.knowledge.query_files import compact
from lmas_kg.knowledge.resources import knowledge_dir
from lmas_kg.knowledge.violations import Violation

#: Rules whose violation belongs to a file as a whole rather than to the focus node.
_RULE_FILES = {"transporter-present": "assembly_equipment.json"}

ORDER_POINTER = re.compile(r"^/orders/(\d+)(/.*)?$")  # an order's place in customer_order.json
_ID_IRI = re.compile(re.escape(ns.ID) + r"([a-z-]+)/([^\s,;:)\]]+)")


@dataclass
class Outcome:
    """What validation found: the violations, and for a valid case the case and its triples."""

    violations: list[Violation]
    case: Case | None = None
    mapped: MappedCase | None = field(default=None, repr=False)

    @property
    def valid(self) -> bool:
        return not self.violations


def validate_files(files: Mapping[str, Any], *, source: str = "case") -> list[Violation]:
    """Every violation of a case given as its seven files (parsed JSON or raw text/bytes),
    keyed by file name; `source` names the case."""
    return check_case(files, source=source).violations


def validate_case_dir(path: Path | str) -> list[Violation]:
    """Every violation of the case in a folder (a missing folder or file is one too)."""
    return check_case_dir(path).violations


def check_case_dir(path: Path | str) -> Outcome:
    folder = Path(path)
    if not folder.is_dir():
        return Outcome(
            [Violation(str(folder), "/", "case-folder-missing", f"There is no folder {folder}.")]
        )
    files: dict[str, Any] = {}
    unreadable: list[Violation] = []
    for name in FILES:
        file = folder / name
        if not file.is_file():
            continue
        try:
            files[name] = file.read_bytes()
        except OSError as exc:
            unreadable.append(
                Violation(name, "/", "file-unreadable", f"The file cannot be read: {exc}.")
            )
    outcome = check_case(files, source=folder.name)
    if unreadable:  # reported instead of "missing"
        names = {v.file for v in unreadable}
        outcome.violations = unreadable + [
            v for v in outcome.violations if not (v.rule == "file-missing" and v.file in names)
        ]
        outcome.case = outcome.mapped = None
    return outcome


def check_case(files: Mapping[str, Any], *, source: str = "case") -> Outcome:
    """Validate a case: shape of each file, then (when all are well-formed) SHACL."""
    parsed: dict[str, Any] = {}
    violations: list[Violation] = []
    for name in FILES:
        if name not in files:
            violations.append(json_shape.missing_file(name))
            continue
        content = files[name]
        if isinstance(content, str | bytes):
            content, syntax = json_shape.parse_json(name, content)
            if syntax:
                violations.extend(syntax)
                continue
        violations.extend(json_shape.check_file(name, content))
        parsed[name] = content
    if violations:
        return Outcome(violations)
    case = Case.from_json_files(parsed, name=source)
    mapped = map_case(case)
    violations = shacl_violations(mapped)
    return Outcome(violations, case if not violations else None, mapped)


def check_added_orders(merged: Case, n_stored: int) -> list[Violation]:
    """The violations of `merged` (a stored, valid case with orders appended after its
    first `n_stored`) that the appended orders can cause, with the pointers
    `check_case(merged)` would give; each appended order already passed its JSON shape.

    Only what orders can break is checked: the shapes of `order_shapes_graph` over the
    case with just the appended orders (the rest of the case maps to the same triples as
    when it was stored, memoised per content). The stored orders passed these shapes when
    they were stored, and no shape relates one order to another: ids are unique by
    `submit_orders`'s own check."""
    base, data = _mapped_without_orders(merged)
    added, _ = mapping.map_orders(merged, merged.orders.orders[n_stored:], n_stored)
    located = mapping.MappedCase(
        base.triples + added.triples,
        {**base.locations, **_shifted(added.locations, n_stored)},
        base.cell_references,
    )
    with _BASE_LOCK:  # the memoised store holds the appended orders while the shapes run
        quads = [ox.Quad(t.subject, t.predicate, t.object) for t in added.triples]
        quads = [q for q in quads if q not in data]
        data.extend(quads)
        try:
            return _run_shapes(order_shapes_graph(), located, data)
        finally:
            for q in quads:
                data.remove(q)


def _shifted(
    locations: dict[tuple[str, ...], tuple[str, str]], n: int
) -> dict[tuple[str, ...], tuple[str, str]]:
    """`/orders/<i>...` pointers as `/orders/<n + i>...` (the appended orders' places)."""
    out = {}
    for key, (file, where) in locations.items():
        match = ORDER_POINTER.match(where)
        if file == ORDERS_FILE and match is not None:
            where = f"/orders/{int(match.group(1)) + n}{match.group(2) or ''}"
        out[key] = (file, where)
    return out


def prepare_added_orders(case: Case) -> None:
    """Map `case` without its orders ahead of its first added order, which
    `check_added_orders` then finds memoised (on h9 the mapping and its store take about
    0.1 s, which the first order paid)."""
    _mapped_without_orders(case)


def _mapped_without_orders(case: Case) -> tuple[mapping.MappedCase, ox.Store]:
    files = case.to_json_files()
    orders = {**files[ORDERS_FILE], "orders": []}
    # keys in the order `to_json_files` writes them, the same for every read of one content
    # (sorted, the key took more than twice as long: 4 ms of an order's answer on h9)
    key = json.dumps({**files, ORDERS_FILE: orders}, separators=(",", ":"), check_circular=False)
    return _map_without_orders(key)


@lru_cache(maxsize=4)
def _map_without_orders(key: str) -> tuple[mapping.MappedCase, ox.Store]:
    """The mapped case of `key` (the JSON of a case's files without its orders) and its
    data store for the shapes."""
    files = json.loads(key)
    mapped = mapping.map_case(Case.from_json_files(files, name="case"))
    return mapped, data_store(mapped.triples)


_BASE_LOCK = threading.Lock()


# -- SHACL ---------------------------------------------------------------------------


@cache
def ontology_graph() -> rdflib.Graph:
    """Holontology as an rdflib graph, parsed once per process."""
    graph = rdflib.Graph()
    folder = knowledge_dir("holontology")
    for file in sorted(folder.glob("*.ttl")):
        graph.parse(file, format="turtle")
    return graph


_MEMBERSHIP = (ox.NamedNode(str(RDF.type)), ox.NamedNode(str(RDFS.subClassOf)))


@cache
def class_membership() -> tuple[ox.Triple, ...]:
    """The part of Holontology the shapes need, parsed once per process: its `rdf:type`
    and `rdfs:subClassOf` triples, which decide SHACL class membership (`sh:class`,
    `sh:targetClass`), e.g. that `flermo:TransporterKind` is a `flermo:EquipmentKind`.
    No shape reads any other ontology triple."""
    triples: list[ox.Triple] = []
    for file in sorted(knowledge_dir("holontology").glob("*.ttl")):
        for quad in ox.parse(
            path=file, format=ox.RdfFormat.TURTLE, base_iri=file.as_uri(), rename_blank_nodes=True
        ):
            if quad.predicate in _MEMBERSHIP:
                triples.append(ox.Triple(quad.subject, quad.predicate, quad.object))
    return tuple(triples)


@cache
def shapes_graph() -> rdflib.Graph:
    """The SHACL shapes of `shapes/`, parsed once per process, their SPARQL made compact
    (one line): pyshacl checks a query's text before each run with expressions whose time
    grows with its lines times its length (7 ms of an order's 20 on h9, multi-line)."""
    graph = rdflib.Graph()
    for file in sorted(knowledge_dir("shapes").glob("*.ttl")):
        graph.parse(file, format="turtle")
    for predicate in (SH.select, SH.ask):
        for node, text in list(graph.subject_objects(predicate)):
            graph.set((node, predicate, rdflib.Literal(compact(str(text)))))
    return graph


def _to_rdflib(term: ox.NamedNode | ox.BlankNode | ox.Literal) -> rdflib.term.Node:
    if isinstance(term, ox.NamedNode):
        return rdflib.URIRef(term.value)
    if isinstance(term, ox.BlankNode):
        return rdflib.BNode(term.value)
    if term.language:
        return rdflib.Literal(term.value, lang=term.language)
    return rdflib.Literal(term.value, datatype=rdflib.URIRef(term.datatype.value))


def data_store(triples: list[ox.Triple]) -> ox.Store:
    """An in-memory Oxigraph store of `triples` plus Holontology's class membership.

    pyshacl validates an Oxigraph store in place: SPARQL-based constraints run in
    Oxigraph (rdflib's engine took seconds on the largest cases), so no rdflib copy of
    the data is built.
    """
    store = ox.Store()
    store.extend(ox.Quad(t.subject, t.predicate, t.object) for t in triples)
    store.extend(ox.Quad(t.subject, t.predicate, t.object) for t in class_membership())
    return store


@cache
def order_shapes_graph() -> rdflib.Graph:
    """The shapes adding an order can break: those aimed at orders, order items or the
    optimization settings (with only those targets), and those whose SPARQL asks whether
    anything is ordered (`transporter-present`); with everything they refer to (their
    constraints, property shapes, prefix declarations)."""
    shapes = shapes_graph()
    ordered = {rdflib.URIRef(ns.FLERMO + c) for c in _ORDER_CLASSES}
    asking = {_owner(shapes, q) for q in shapes.objects(None, SH.select) if _ORDER_ITEM in str(q)}

    def aimed_at_orders(shape: rdflib.term.Node, target: rdflib.term.Node, aim: object) -> bool:
        return shape in asking or (target == SH.targetClass and aim in ordered)

    kept = {s for t in _TARGETS for s, _, aim in shapes.triples((None, t, None))
            if aimed_at_orders(s, t, aim)}  # fmt: skip
    graph = rdflib.Graph()
    todo, seen = list(kept), set()
    while todo:
        node = todo.pop()
        if node in seen:
            continue
        seen.add(node)
        for s, p, o in shapes.triples((node, None, None)):
            if p in _TARGETS and not aimed_at_orders(s, p, o):
                continue
            graph.add((s, p, o))
            if (o, None, None) in shapes:
                todo.append(o)
    return graph


_TARGETS = (SH.targetClass, SH.targetSubjectsOf, SH.targetObjectsOf, SH.targetNode)


_ORDER_CLASSES = ("CustomerOrder", "OrderItem", "OptimizationSettings")
_ORDER_ITEM = "flermo:OrderItem"


def _owner(shapes: rdflib.Graph, select: rdflib.term.Node) -> rdflib.term.Node | None:
    """The node shape a `sh:select` belongs to (through its `sh:sparql` constraint)."""
    constraint = shapes.value(None, SH.select, select)
    return shapes.value(None, SH.sparql, constraint)


def shacl_violations(mapped: MappedCase) -> list[Violation]:
    """Run the shapes over a mapped case and tell each result in terms of the files."""
    return _run_shapes(shapes_graph(), mapped)


def _run_shapes(
    shapes: rdflib.Graph, mapped: MappedCase, data: ox.Store | None = None
) -> list[Violation]:
    """The shapes over `data` (default: a store of the mapped case), told as violations."""
    conforms, report, _ = pyshacl.validate(
        data if data is not None else data_store(mapped.triples),  # type: ignore[arg-type]  # pyshacl takes Oxigraph, untyped
        shacl_graph=shapes,
        inference="none",
        inplace=True,
        abort_on_first=False,
        allow_warnings=True,
        meta_shacl=False,
        advanced=False,
        js=False,
    )
    if isinstance(report, Exception):  # a shape pyshacl cannot run (ValidationFailure)
        raise report
    if conforms:
        return []
    out: set[Violation] = set()
    for result in report.subjects(RDF.type, SH.ValidationResult):
        out.update(_violations_of(report, result, shapes, mapped))
    order = {name: i for i, name in enumerate(FILES)}
    return sorted(
        out,
        key=lambda v: (order.get(v.file, len(order)), _pointer_key(v.location), v.rule, v.message),
    )


def _pointer_key(location: str) -> tuple[tuple[int, int, str], ...]:
    return tuple(
        (0, int(tok), "") if tok.isdigit() else (1, 0, tok) for tok in location.split("/") if tok
    )


def _violations_of(
    report: rdflib.Graph, result: rdflib.term.Node, shapes: rdflib.Graph, mapped: MappedCase
) -> list[Violation]:
    focus = report.value(result, SH.focusNode)
    path = report.value(result, SH.resultPath)
    value = report.value(result, SH.value)
    shape = report.value(result, SH.sourceShape)
    rule = str(shapes.value(shape, DCTERMS.identifier) or "shacl")
    message = str(report.value(result, SH.resultMessage) or "The input breaks a rule.")
    message = _readable(message, focus, value)
    focus_iri = str(focus)
    path_iri = str(path) if isinstance(path, rdflib.URIRef) else None
    value_text = None if value is None else str(value)

    if rule in _RULE_FILES:
        return [Violation(_RULE_FILES[rule], "/", rule, message)]
    if focus_iri in mapped.cell_references and path_iri is None:
        return [
            Violation(file, where, rule, message)
            for file, where in mapped.cell_references[focus_iri]
        ]
    located = mapped.locate(focus_iri, path_iri, value_text)
    if located is None:
        return [
            Violation("knowledge graph", _readable(f"<{focus_iri}>", focus, None), rule, message)
        ]
    return [Violation(located[0], located[1], rule, message)]


def _readable(message: str, focus: Any, value: Any) -> str:
    """Fill in `{$this}` / `{?value}` and write instance IRIs as the ids of the files."""
    if focus is not None:
        message = message.replace("{$this}", str(focus))
    if value is not None:
        message = message.replace("{?value}", str(value))

    def show(match: re.Match[str]) -> str:
        kind, ident = match.group(1), unquote(match.group(2))
        if kind == "cell":
            row, _, col = ident.rpartition("_")
            return f"[{row}, {col}]"
        return repr(ident)

    return _ID_IRI.sub(show, message).replace("<'", "'").replace("'>", "'")
