"""Equipment changes in the graph (issue 14, item 6; R1 update_system_knowledge): a unit
added, a unit taken out for a maintenance window, a unit returned. Each is one
`hol:EquipmentChange` event beside the case in the knowledge graph (who, when, what), and
the maintenance windows in force are read back from these events alone, so that every
live re-plan (an order's, a cancellation's, an equipment change's) plans around them.

A window is what the last maintenance change of the unit says, ended early by a later
return (at the return's time; a return before the window began cancels it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.query_files import bound, dbl, integer, iri, local_id, render_query, text
from lmas_kg.knowledge.query_files import value as term_value
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.problem import PlanningState
from lmas_kg.service.jobs import timestamp

ADDED = "added"
MAINTENANCE = "maintenance"
RETURNED = "returned"


@dataclass(frozen=True)
class Window:
    """A unit's maintenance window, in simulated seconds."""

    from_s: float
    until_s: float

    def to_json(self) -> dict[str, float]:
        return {"from_s": self.from_s, "until_s": self.until_s}


def record_change(
    store: KnowledgeStore,
    kind: str,
    unit: str,
    at_s: float,
    *,
    requested_by: str,
    cause: str,
    window: Window | None = None,
) -> dict[str, Any]:
    """Record one equipment change (`queries/service/record_equipment_change.rq`); its view."""
    seq = len(changes(store)) + 1
    store.update(
        render_query(
            "service/record_equipment_change",
            change=iri(ns.instance_iri("equipment-change", str(seq))),
            seq=integer(seq),
            unit=iri(ns.instance_iri("equipment", unit)),
            kind=text(kind),
            t=dbl(at_s),
            by=text(requested_by),
            at=f'"{timestamp()}"^^xsd:dateTime',
            cause=text(cause),
            **{"from": "UNDEF" if window is None else dbl(window.from_s)},
            until="UNDEF" if window is None else dbl(window.until_s),
        )
    )
    return changes(store)[-1]


def changes(store: KnowledgeStore) -> list[dict[str, Any]]:
    """Every equipment change recorded, in the order they were made."""
    out = []
    for row in store.select(render_query("service/equipment_changes")):
        start, until = term_value(row.get("from")), term_value(row.get("until"))
        out.append(
            {
                "seq": int(bound(row, "seq")),
                "unit": local_id(bound(row, "unit")),
                "kind": bound(row, "kind"),
                "at_s": float(bound(row, "t")),
                "requested_by": bound(row, "by"),
                "recorded_at": bound(row, "at"),
                "cause": bound(row, "cause"),
                "window": None
                if start is None or until is None
                else Window(float(start), float(until)).to_json(),
            }
        )
    return out


def windows(store: KnowledgeStore) -> dict[str, Window]:
    """The maintenance window of each unit that has one (see the module doc)."""
    out: dict[str, Window] = {}
    for change in changes(store):
        unit = change["unit"]
        if change["kind"] == MAINTENANCE and change["window"] is not None:
            out[unit] = Window(**change["window"])
        elif change["kind"] == RETURNED and unit in out:
            w = out.pop(unit)
            if change["at_s"] > w.from_s:
                out[unit] = Window(w.from_s, min(w.until_s, change["at_s"]))
    return out


def withheld_units(store: KnowledgeStore, at_s: float) -> frozenset[str]:
    """The units a plan made at `at_s` gives no new work: those whose window has not ended.
    A window that begins later is planned around from now on as well (the planner knows a
    unit's free time, not a gap in its availability)."""
    return frozenset(u for u, w in windows(store).items() if w.until_s > at_s)


def initial_state(store: KnowledgeStore, case: Case) -> PlanningState | None:
    """The state a plan from scratch starts from when units have maintenance windows: each
    such unit free at its cell from `until_s` (None: no window)."""
    found = windows(store)
    if not found:
        return None
    where = {u.id: u.location for u in case.equipment}
    return PlanningState(
        unit_positions={u: (where[u], w.until_s) for u, w in found.items() if u in where}
    )
