"""One holon in detail (GET /holons/{id}): every transition it made, its part of the plan in
force, and the commands its current state allows."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any
from urllib.parse import quote, unquote

import pyoxigraph as ox

from lmas_kg.knowledge.query_files import bound, local_id, value
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.queries import render

if TYPE_CHECKING:
    from lmas_kg.holons.context import HolonSystem

Activity = dict[str, Any]


def holon_detail(
    store: KnowledgeStore, view: dict[str, Any], system: HolonSystem | None
) -> dict[str, Any]:
    """`history`, `schedule` and `commands` of the holon `view` (a snapshot entry);
    `system`: the execution's holons when they can take commands now."""
    from lmas_kg.planning.plan_graph import read_schedule

    return {
        "history": holon_history(store, view["holon"]),
        "schedule": holon_schedule(view, read_schedule(store)),
        "commands": [] if system is None else holon_commands(system, view),
    }


def holon_history(store: KnowledgeStore, holon: str) -> list[dict[str, Any]]:
    """Every state transition of holon `holon` (an IRI), oldest first: one query bound to
    the holon."""
    from lmas_kg.holons.transitions import state_name

    rows = store.select(render("holon_history", holon=ox.NamedNode(holon)))
    return [
        {
            "sequence": int(bound(r, "seq")),
            "time_s": float(bound(r, "t")),
            "from": None if r["from"] is None else state_name(r["from"].value),
            "to": state_name(bound(r, "to")),
            "cause": value(r["cause"]),
        }
        for r in rows
    ]


def holon_commands(system: HolonSystem, view: dict[str, Any]) -> list[dict[str, str]]:
    """The commands the holon accepts now, each with the request that gives it; decided by
    the same guard the command meets (`hms.holon_allows`)."""
    from lmas_kg.holons import hms

    kind = hms.KIND_OF_CLASS.get(view["kind"])
    if kind is None or not view["controls"]:
        return []
    path = f"/holons/{quote(view['id'], safe='')}"
    return [
        {"name": name, "method": "POST", "path": f"{path}/{name}"}
        for name in hms.holon_allows(system, kind, view["holon"], view["state"])
    ]


def holon_schedule(view: dict[str, Any], plan: Schedule | None) -> list[Activity]:
    """The planned activities of the holon's controlled thing in `plan`, by start: an
    order holon's assembly's operations (its route); a station's setup window and
    operations; an equipment unit's moves, the operations of the stations it is planned
    into and (a transporter) its transports; a sub-assembly's operations and transports.
    Other holons have none."""
    activities = _ACTIVITIES.get(view["kind"])
    if plan is None or activities is None or not view["controls"]:
        return []
    thing = unquote(local_id(view["controls"]))
    return sorted(activities(plan, thing), key=lambda a: (a["start_s"], a["end_s"], a["kind"]))


def _activity(
    kind: str, ident: str | None, station: str | None, start: float, end: float
) -> Activity:
    return {"kind": kind, "id": ident, "station": station, "start_s": start, "end_s": end}


def _order(plan: Schedule, assembly: str) -> Iterator[Activity]:
    """An order holon controls one assembly: its route's operations."""
    for o in plan.operations:
        if o.assembly == assembly:
            yield _activity("operation", o.id, o.station, o.start_s, o.end_s)


def _station(plan: Schedule, station: str) -> Iterator[Activity]:
    for s in plan.stations:
        if s.id == station:
            yield _activity("setup", None, s.id, s.setup_start_s, s.ready_s)
    for o in plan.operations:
        if o.station == station:
            yield _activity("operation", o.id, o.station, o.start_s, o.end_s)


def _equipment(plan: Schedule, unit: str) -> Iterator[Activity]:
    for m in plan.equipment_moves:
        if m.equipment == unit:
            yield _activity("move", None, m.station, m.start_s, m.end_s)
    stations = {s.id for s in plan.stations if unit in s.equipment}
    for o in plan.operations:
        if o.station in stations:
            yield _activity("operation", o.id, o.station, o.start_s, o.end_s)
    for t in plan.transports:
        if t.transporter == unit:
            yield _activity("transport", None, None, t.start_s, t.end_s)


def _sub_assembly(plan: Schedule, assembly: str) -> Iterator[Activity]:
    """A sub-assembly is named as its assembly (knowledge/mapping.py)."""
    for o in plan.operations:
        if o.assembly == assembly:
            yield _activity("operation", o.id, o.station, o.start_s, o.end_s)
    for t in plan.transports:
        if t.assembly == assembly:
            yield _activity("transport", None, None, t.start_s, t.end_s)


_ACTIVITIES: dict[str, Callable[[Schedule, str], Iterator[Activity]]] = {
    "OrderHolon": _order,
    "StationHolon": _station,
    "AssemblyEquipmentHolon": _equipment,
    "SubAssemblyHolon": _sub_assembly,
}
