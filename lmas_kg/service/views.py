"""What the service shows (R35, R48): the snapshot, the holons, the event history and the
orders with their status, each read at one simulated instant."""

from __future__ import annotations

import dataclasses
from typing import Any

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.errors import NotFound
from lmas_kg.service.holon_detail import holon_detail
from lmas_kg.service.jobs import JobRegistry
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.order_progress import orders_progress
from lmas_kg.service.queries import render
from lmas_kg.service.system_knowledge import SystemKnowledge

MAX_EVENTS = 10000  # the most events one read returns
#: an order's status from its planning job's, until its order holons have a state
_ORDER_STATUS = {"queued": "accepted", "running": "planning", "done": "planned"}


class Views:
    def __init__(
        self,
        store: KnowledgeStore,
        simulation: Simulation,
        jobs: JobRegistry,
        knowledge: SystemKnowledge,
    ) -> None:
        self._store = store
        self._simulation = simulation
        self._jobs = jobs
        self._knowledge = knowledge

    # -- snapshot and holons -------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """Every holon's state and data at one simulated instant (R48)."""
        with self._simulation.exclusive():
            holons = list(self._holon_views().values())
            status = self._simulation.status(at_event=True)
            last = self.latest_events(limit=1)
        return {
            "time_s": status["time_s"],
            "simulation": status,
            "last_event": last[0]["sequence"] if last else 0,
            "holons": holons,
        }

    def holons(self, kind: str | None = None) -> list[dict[str, Any]]:
        views = list(self._holon_views().values())
        return [v for v in views if kind is None or v["kind"] == kind]

    def holon(self, holon_id: str) -> dict[str, Any]:
        """One holon's status, with its latest transitions, its whole history, its part of
        the plan in force and the commands its state allows (holon_detail.py)."""
        with self._simulation.exclusive() as ex:
            view = self.find_holon(holon_id)
            view["events"] = self.latest_events(limit=20, holon=view["holon"])
            system = ex.system if ex is not None and ex.configured else None
            view.update(holon_detail(self._store, view, system))
        return view

    def find_holon(self, holon_id: str) -> dict[str, Any]:
        for view in self._holon_views().values():
            if view["id"] == holon_id:
                return view
        raise NotFound("holon", f"There is no holon {holon_id!r} (start the simulation first).")

    def _holon_views(self) -> dict[str, dict[str, Any]]:
        from lmas_kg.holons import hms

        return {iri: dataclasses.asdict(v) for iri, v in hms.snapshot(self._store).items()}

    # -- events --------------------------------------------------------------------------

    def events(
        self, *, after: int = 0, limit: int = 200, holon: str | None = None
    ) -> list[dict[str, Any]]:
        """The transitions after sequence number `after`, oldest first (of holon `holon`,
        an id such as OH-ORDER_1-AH-0, only)."""
        holon_iri = None if holon is None else self.find_holon(holon)["holon"]
        return self._events("events", after, limit, holon_iri)

    def latest_events(self, *, limit: int, holon: str | None = None) -> list[dict[str, Any]]:
        """The newest `limit` transitions, newest first (of the holon IRI `holon` only)."""
        return self._events("latest_events", 0, limit, holon)

    def _events(self, name: str, after: int, limit: int, holon: str | None) -> list[dict[str, Any]]:
        from lmas_kg.holons.transitions import state_name
        from lmas_kg.knowledge.query_files import bound, value

        terms: dict[str, ox.NamedNode | ox.Literal] = {"after": ox.Literal(int(after))}
        if holon is not None:
            terms["holon"] = ox.NamedNode(holon)
        rows = self._store.select(
            f"{render(name, **terms)}\nLIMIT {max(1, min(int(limit), MAX_EVENTS))}"
        )
        return [
            {
                "sequence": int(bound(r, "seq")),
                "time_s": float(bound(r, "t")),
                "holon": value(r["id"]),
                "from": None if r["from"] is None else state_name(r["from"].value),
                "to": state_name(bound(r, "to")),
                "cause": value(r["cause"]),
            }
            for r in rows
        ]

    # -- orders --------------------------------------------------------------------------

    def orders(self) -> list[dict[str, Any]]:
        case = self._knowledge.case()
        progress = orders_progress(self._store, self._simulation, case)
        holons = self._order_holon_views()
        return [self._order_view(case, o.id, progress[o.id], holons) for o in case.orders.orders]

    def order(self, order_id: str) -> dict[str, Any]:
        case = self._knowledge.case()
        if not any(o.id == order_id for o in case.orders.orders):
            raise NotFound("order", f"There is no order {order_id!r}.")
        progress = orders_progress(self._store, self._simulation, case)
        holons = self._order_holon_views()
        return self._order_view(case, order_id, progress[order_id], holons)

    def _order_holon_views(self) -> dict[str, dict[str, Any]]:
        """The order holons by the IRI of the assembly each controls (none before an
        execution runs)."""
        with self._simulation.exclusive() as ex:
            if ex is None:
                return {}
            views = self._holon_views().values()
        return {v["controls"]: v for v in views if v["kind"] == "OrderHolon" and v["controls"]}

    def _order_view(
        self,
        case: Case,
        order_id: str,
        progress: dict[str, Any],
        order_holons: dict[str, dict[str, Any]],
    ) -> dict[str, Any]:
        """An order with its status and its `progress` (order_progress.py). The status is
        derived from its order holons' states once they have one (one holon per assembly;
        `hms.order_state`: DONE when all are, IN_PROCESS when any is, ...), else its
        planning job's; `holons` names those holons."""
        from lmas_kg.holons import hms

        order = next(o for o in case.orders.orders if o.id == order_id)
        job = self._jobs.latest_for(order_id)
        assemblies = [a.id for a in case.assemblies() if a.order == order_id]
        every = [*assemblies, *order.cancelled_assemblies]  # a cancelled one's holon: CANCELLED
        routes = [order_holons.get(ns.instance_iri("assembly", a)) for a in every]
        holons = [h for h in routes if h is not None]
        state = hms.order_state(h["state"] for h in holons)
        if state is not None:
            status = state
        elif order.cancelled_assemblies and not assemblies:
            status = "CANCELLED"
        elif job is None:
            status = "accepted"
        else:
            status = _ORDER_STATUS.get(job.status, job.status)
        return {
            "id": order.id,
            "status": status,
            "order": order.to_json(),
            "assemblies": assemblies,
            "job": None if job is None else job.id,
            "holons": [h["id"] for h in holons],
            "progress": progress,
        }
