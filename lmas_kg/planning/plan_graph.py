"""The schedule in the plan graph, and back: `lmas plan` and `GET /schedule` share this view.

Planned stations, transports and moves are individuals of the plan graph; operations are
the knowledge graph's own `flermo:Operation` individuals, given their planned station and
times in the plan graph. Writing replaces the plan graph in one transaction.
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.query_files import bound, number, value
from lmas_kg.knowledge.resources import query
from lmas_kg.knowledge.store import KnowledgeStore, Row
from lmas_kg.planning.schedule import (
    Cell,
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)

_RDF_TYPE = ox.NamedNode(ns.RDF + "type")
_IDENTIFIER = ox.NamedNode(ns.DCTERMS + "identifier")
_XSD_DOUBLE = ox.NamedNode(ns.XSD + "double")
_XSD_INTEGER = ox.NamedNode(ns.XSD + "integer")


def _f(name: str) -> ox.NamedNode:
    return ox.NamedNode(ns.FLERMO + name)


def _h(name: str) -> ox.NamedNode:
    return ox.NamedNode(ns.HOL + name)


def _node(kind: str, identifier: str) -> ox.NamedNode:
    return ox.NamedNode(ns.instance_iri(kind, identifier))


def _double(value: float) -> ox.Literal:
    return ox.Literal(repr(float(value)), datatype=_XSD_DOUBLE)


def _int(value: int) -> ox.Literal:
    return ox.Literal(str(int(value)), datatype=_XSD_INTEGER)


def _cell(cell: Cell) -> ox.NamedNode:
    """A grid cell: the knowledge graph holds every cell of the shop floor with its row and col."""
    return ox.NamedNode(ns.cell_iri(*cell))


def schedule_to_triples(schedule: Schedule) -> list[ox.Triple]:
    """The plan graph's content for `schedule`."""
    return list(_schedule_triples(schedule))


def _schedule_triples(schedule: Schedule) -> Iterator[ox.Triple]:
    sched = _node("schedule", "current")
    yield ox.Triple(sched, _RDF_TYPE, _h("Schedule"))
    yield ox.Triple(sched, _h("forCase"), ox.Literal(schedule.case))
    yield ox.Triple(sched, _h("status"), ox.Literal(schedule.status))
    yield ox.Triple(sched, _h("objective"), ox.Literal(schedule.objective))
    yield ox.Triple(sched, _h("solveTimeS"), _double(schedule.solve_time_s))
    for key, prop in (("name", "solverName"), ("version", "solverVersion")):
        if key in schedule.solver:
            yield ox.Triple(sched, _h(prop), ox.Literal(schedule.solver[key]))
    for prop, figure in (
        ("makespanS", schedule.makespan_s),
        ("lowerBoundS", schedule.lower_bound_s),
        ("gap", schedule.gap),
    ):
        if figure is not None:
            yield ox.Triple(sched, _h(prop), _double(figure))
    # the objective's figures and the per-order outcomes ride with the extra fields
    extra = schedule.objective_json() | schedule.extra
    if extra:
        yield ox.Triple(sched, _f("extraFields"), ox.Literal(json.dumps(extra)))
    yield from _station_triples(sched, schedule.stations)
    yield from _operation_triples(sched, schedule.operations)
    yield from _transport_triples(sched, schedule.transports)
    yield from _move_triples(sched, schedule.equipment_moves)


def _timeline_entry(
    sched: ox.NamedNode, resource: ox.NamedNode, activity: ox.NamedNode
) -> Iterator[ox.Triple]:
    timeline = ox.NamedNode(resource.value + "/timeline")
    yield ox.Triple(sched, _h("hasTimeline"), timeline)
    yield ox.Triple(timeline, _RDF_TYPE, _h("ResourceTimeline"))
    yield ox.Triple(timeline, _h("forResource"), resource)
    yield ox.Triple(timeline, _h("hasActivity"), activity)


def _station_triples(sched: ox.NamedNode, stations: list[PlannedStation]) -> Iterator[ox.Triple]:
    for i, s in enumerate(stations):
        node = _node("station", s.id)
        cell = _cell(s.cell)
        yield ox.Triple(sched, _h("includes"), node)
        yield ox.Triple(node, _RDF_TYPE, _f("Station"))
        yield ox.Triple(node, _IDENTIFIER, ox.Literal(s.id))
        yield ox.Triple(node, _f("sequenceIndex"), _int(i))
        yield ox.Triple(node, _f("ofStationType"), _node("station-type", s.station_type))
        yield ox.Triple(node, _f("atCell"), cell)
        yield ox.Triple(node, _f("setupStartS"), _double(s.setup_start_s))
        yield ox.Triple(node, _f("readyS"), _double(s.ready_s))
        yield ox.Triple(node, _f("dissolveS"), _double(s.dissolve_s))
        for unit in s.equipment:
            yield ox.Triple(node, _f("hasMember"), _node("equipment", unit))
        if s.extra:
            yield ox.Triple(node, _f("extraFields"), ox.Literal(json.dumps(s.extra)))


def _operation_triples(
    sched: ox.NamedNode, operations: list[PlannedOperation]
) -> Iterator[ox.Triple]:
    for i, o in enumerate(operations):
        node = _node("operation", o.id)
        station = _node("station", o.station)
        yield ox.Triple(sched, _h("includes"), node)
        yield ox.Triple(node, _f("assignedTo"), station)
        yield ox.Triple(node, _f("plannedStartS"), _double(o.start_s))
        yield ox.Triple(node, _f("plannedEndS"), _double(o.end_s))
        yield ox.Triple(node, _f("sequenceIndex"), _int(i))
        yield from _timeline_entry(sched, station, node)


def _transport_triples(
    sched: ox.NamedNode, transports: list[PlannedTransport]
) -> Iterator[ox.Triple]:
    for i, t in enumerate(transports):
        node = _node("transport", str(i))
        unit = _node("equipment", t.transporter)
        src, dst = _cell(t.from_cell), _cell(t.to_cell)
        yield ox.Triple(sched, _h("includes"), node)
        yield ox.Triple(node, _RDF_TYPE, _f("Transport"))
        yield ox.Triple(node, _f("carries"), _node("sub-assembly", t.assembly))
        yield ox.Triple(node, _f("byTransporter"), unit)
        yield ox.Triple(node, _f("fromCell"), src)
        yield ox.Triple(node, _f("toCell"), dst)
        yield ox.Triple(node, _f("startS"), _double(t.start_s))
        yield ox.Triple(node, _f("endS"), _double(t.end_s))
        yield ox.Triple(node, _f("sequenceIndex"), _int(i))
        yield from _timeline_entry(sched, unit, node)


def _move_triples(sched: ox.NamedNode, moves: list[PlannedMove]) -> Iterator[ox.Triple]:
    for i, m in enumerate(moves):
        node = _node("equipment-move", str(i))
        unit = _node("equipment", m.equipment)
        src, dst = _cell(m.from_cell), _cell(m.to_cell)
        yield ox.Triple(sched, _h("includes"), node)
        yield ox.Triple(node, _RDF_TYPE, _f("EquipmentMove"))
        yield ox.Triple(node, _f("movedEquipment"), unit)
        yield ox.Triple(node, _f("toStation"), _node("station", m.station))
        yield ox.Triple(node, _f("fromCell"), src)
        yield ox.Triple(node, _f("toCell"), dst)
        yield ox.Triple(node, _f("startS"), _double(m.start_s))
        yield ox.Triple(node, _f("endS"), _double(m.end_s))
        yield ox.Triple(node, _f("sequenceIndex"), _int(i))
        yield from _timeline_entry(sched, unit, node)


def store_schedule(store: KnowledgeStore, schedule: Schedule) -> None:
    """Make `schedule` the plan in force: the plan graph is replaced in one transaction."""
    store.replace_graph(ns.PLAN_GRAPH, schedule_to_triples(schedule))


def _optional(row: Row, name: str) -> float | None:
    """The number `?name` holds, None where the query left it unbound (OPTIONAL)."""
    text = value(row.get(name))
    return None if text is None else float(text)


def _cell_of(row: Row, prefix: str = "") -> Cell:
    r, c = (f"{prefix}Row", f"{prefix}Col") if prefix else ("row", "col")
    return (int(bound(row, r)), int(bound(row, c)))


def read_schedule(store: KnowledgeStore) -> Schedule | None:
    """The schedule in the plan graph, or None when nothing is planned."""
    header = store.select(query("planning/schedule_header.rq"))
    if not header:
        return None
    h = header[0]
    extra = value(h.get("extra"))
    schedule = Schedule(
        case=bound(h, "case"),
        status=bound(h, "status"),
        objective=bound(h, "objective"),
        makespan_s=_optional(h, "makespan"),
        lower_bound_s=_optional(h, "bound"),
        gap=_optional(h, "gap"),
        solve_time_s=number(h, "solveTime"),
        solver={
            key: found
            for key, var in (("name", "solverName"), ("version", "solverVersion"))
            if (found := value(h.get(var))) is not None
        },
        stations=[_station(r) for r in store.select(query("planning/planned_stations.rq"))],
        operations=[
            PlannedOperation(
                id=bound(r, "id"),
                assembly=bound(r, "assembly"),
                order=bound(r, "order"),
                operation_type=bound(r, "type"),
                station=bound(r, "station"),
                start_s=number(r, "start"),
                end_s=number(r, "end"),
            )
            for r in store.select(query("planning/planned_operations.rq"))
        ],
        transports=[
            PlannedTransport(
                assembly=bound(r, "assembly"),
                transporter=bound(r, "transporter"),
                from_cell=_cell_of(r, "from"),
                to_cell=_cell_of(r, "to"),
                start_s=number(r, "start"),
                end_s=number(r, "end"),
            )
            for r in store.select(query("planning/planned_transports.rq"))
        ],
        equipment_moves=[
            PlannedMove(
                equipment=bound(r, "equipment"),
                station=bound(r, "station"),
                from_cell=_cell_of(r, "from"),
                to_cell=_cell_of(r, "to"),
                start_s=number(r, "start"),
                end_s=number(r, "end"),
            )
            for r in store.select(query("planning/planned_moves.rq"))
        ],
        extra=json.loads(extra) if extra else {},
    )
    return schedule.with_objective_json(schedule.extra)


def _station(row: Row) -> PlannedStation:
    units = value(row.get("units")) or ""
    extra = value(row.get("extra"))
    return PlannedStation(
        id=bound(row, "id"),
        station_type=bound(row, "type"),
        cell=_cell_of(row),
        equipment=sorted(units.split()),
        setup_start_s=number(row, "setupStart"),
        ready_s=number(row, "ready"),
        dissolve_s=number(row, "dissolve"),
        extra=json.loads(extra) if extra else {},
    )
