"""Cancelling and changing customer orders, before or while the plan runs (issue 14, item 3).

A cancel removes the order's assemblies that have not begun (no operation started, no
transport of them begun) from the case and the plan; an assembly already begun is finished,
its remaining operations planned as before, so that a cancel never leaves material
mid-route. The removed assemblies stay in the case as the order's `cancelled_assemblies`
(their numbers kept), their order holons end CANCELLED. An update sets an order's priority
or due date. Each change is one `hol:OrderChange` event beside the case in the knowledge
graph (who, when, what); the re-plan goes through the live re-plan of `live_replan.py`.

The functions here are shared by the service (`OrderChanges`, under its locks) and
`lmas run --cancel` (`run_case.py`, whose execution stands while it plans).
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from lmas_kg.holons import hms
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.transitions import state_name
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case, CustomerOrder
from lmas_kg.knowledge.query_files import (
    bound,
    dbl,
    integer,
    iri,
    iris,
    local_id,
    render_query,
    text,
)
from lmas_kg.knowledge.query_files import value as term_value
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.validation import check_case
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.errors import Conflict, NotFound
from lmas_kg.service.jobs import timestamp
from lmas_kg.service.live_replan import (
    REPLAN,
    LiveOutcome,
    capture,
    commit,
    solve,
    stability_weight,
    standing_charge_s,
)
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.orders import Orders
from lmas_kg.service.planning_queue import PlanningQueue
from lmas_kg.service.system_knowledge import SystemKnowledge

if TYPE_CHECKING:
    from lmas_kg.simulation.engine import Execution

CANCEL = "cancel"
UPDATE = "update"
API = "api"  # who changed an order when the request names no operator
CLI = "cli"
#: a cancel re-plans in `replan` mode whatever the live mode: `insert` and `append` keep
#: the running plan as it is, and it still has the removed assemblies' work
CANCEL_MODE = REPLAN
#: the fields an update may set, and the JSON type each takes
UPDATABLE = {"priority": "an integer", "latest_finish_s": "a number"}


@dataclass(frozen=True)
class Cancel:
    """What cancelling an order does: the assemblies it removes and those it keeps."""

    order: str
    removed: tuple[str, ...]
    kept: tuple[str, ...]

    def note(self) -> str:
        if not self.kept:
            return f"{self.order} cancelled: its assemblies leave the plan."
        if not self.removed:
            return (
                f"{self.order} cancelled, but every assembly of it had begun: nothing was "
                f"removed; {', '.join(self.kept)} finish."
            )
        return (
            f"{self.order} cancelled: {', '.join(self.removed)} leave the plan; "
            f"{', '.join(self.kept)} had begun and finish."
        )


def find_order(case: Case, order_id: str) -> CustomerOrder:
    order = next((o for o in case.orders.orders if o.id == order_id), None)
    if order is None:
        raise NotFound("order", f"There is no order {order_id!r}.")
    return order


def begun_assemblies(system: HolonSystem) -> set[str]:
    """The ids of the assemblies an operation or a transport of which has begun."""
    local = system.local
    begun = {local.ops[a].assembly for a in system.started if a in local.ops}
    begun |= {local.transports[a].assembly for a in system.started if a in local.transports}
    return {local_id(b) for b in begun}


def order_state(system: HolonSystem | None, order_id: str) -> str | None:
    """The order's state from its order holons (`hms.order_state`; None: no holons)."""
    if system is None:
        return None
    states = [system.writer.current.get(h) for h in hms.order_holons(system, order_id)]
    return hms.order_state(None if s is None else state_name(s) for s in states)


def check_changeable(
    store: KnowledgeStore, case: Case, order_id: str, system: HolonSystem | None
) -> None:
    """`NotFound` for an unknown order, `Conflict` naming the state of one cancelled or
    done (`system`: the execution's holons, if any): nothing is left to change."""
    find_order(case, order_id)
    if any(c["kind"] == CANCEL for c in changes(store, order_id)):
        raise Conflict(
            "order-cancelled",
            f"Order {order_id!r} is already cancelled (state CANCELLED).",
            fields={"state": "CANCELLED"},
        )
    if order_state(system, order_id) == "DONE":
        raise Conflict(
            "order-done",
            f"Order {order_id!r} is done (state DONE): every assembly of it is assembled, "
            "there is nothing left to change.",
            fields={"state": "DONE"},
        )


def plan_cancel(
    store: KnowledgeStore, case: Case, order_id: str, system: HolonSystem | None
) -> Cancel:
    """What cancelling `order_id` does now (`system`: the execution's holons, if any);
    refused as `check_changeable` says."""
    check_changeable(store, case, order_id, system)
    begun = begun_assemblies(system) if system is not None else set()
    own = [a.id for a in case.assemblies() if a.order == order_id]
    return Cancel(
        order_id,
        tuple(a for a in own if a not in begun),
        tuple(a for a in own if a in begun),
    )


def cancelled_case(case: Case, cancel: Cancel) -> Case:
    """`case` with the assemblies `cancel` removes marked cancelled on their order."""
    orders = tuple(
        dataclasses.replace(o, cancelled_assemblies=(*o.cancelled_assemblies, *cancel.removed))
        if o.id == cancel.order
        else o
        for o in case.orders.orders
    )
    return dataclasses.replace(case, orders=dataclasses.replace(case.orders, orders=orders))


def in_plan(system: HolonSystem | None, assemblies: tuple[str, ...]) -> bool:
    """Whether the plan in force of the execution has work for one of `assemblies`."""
    if system is None:
        return False
    planned = system.local.assembly_ops
    return any(ns.instance_iri("assembly", a) in planned for a in assemblies)


def record(
    store: KnowledgeStore,
    order_id: str,
    kind: str,
    who: str,
    detail: Mapping[str, Any],
    *,
    at_s: float | None,
    cancel: Cancel | None = None,
    update: str = "",
) -> dict[str, Any]:
    """Record one order change (with `update`, a further SPARQL update applied with it,
    in one transaction); its view."""
    seq = len(changes(store)) + 1
    removed = cancel.removed if cancel else ()
    kept = cancel.kept if cancel else ()
    text_of = render_query(
        "service/record_order_change",
        change=iri(ns.instance_iri("order-change", str(seq))),
        seq=integer(seq),
        order=iri(ns.instance_iri("order", order_id)),
        kind=text(kind),
        by=text(who),
        at=f'"{timestamp()}"^^xsd:dateTime',
        t="UNDEF" if at_s is None else dbl(at_s),
        detail=text(json.dumps(dict(detail), sort_keys=True)),
        removed=iris(ns.instance_iri("assembly", a) for a in removed),
        kept=iris(ns.instance_iri("assembly", a) for a in kept),
    )
    store.update(f"{update} ;\n{text_of}" if update else text_of)
    return changes(store, order_id)[-1]


def record_cancel(
    store: KnowledgeStore, cancel: Cancel, who: str, at_s: float | None
) -> dict[str, Any]:
    """Record `cancel` (its assemblies removed marked cancelled on the order); its view."""
    detail = {"removed": list(cancel.removed), "kept": list(cancel.kept)}
    return record(store, cancel.order, CANCEL, who, detail, at_s=at_s, cancel=cancel)


def changes(store: KnowledgeStore, order_id: str | None = None) -> list[dict[str, Any]]:
    """Every order change recorded (of `order_id` only, when given), in the order made."""
    out = []
    for row in store.select(render_query("service/order_changes")):
        if order_id is not None and bound(row, "order") != order_id:
            continue
        t = term_value(row.get("t"))
        out.append(
            {
                "seq": int(bound(row, "seq")),
                "order": bound(row, "order"),
                "kind": bound(row, "kind"),
                "who": bound(row, "by"),
                "recorded_at": bound(row, "at"),
                "at_s": None if t is None else float(t),
                "change": json.loads(bound(row, "detail")),
            }
        )
    return out


def close_cancelled(system: HolonSystem, order_id: str, who: str) -> list[str]:
    """The order holons of `order_id` with no work left in the plan in force (their
    assembly was removed) go CANCELLED; their IRIs."""
    closed = []
    for holon in hms.order_holons(system, order_id):
        if holon in system.local.assembly_of_holon:
            continue
        state = system.writer.current.get(holon)
        if state is not None and state_name(state) in ("CANCELLED", "DONE"):
            continue
        system.fire(holon, "order", "CANCELLED", f"cancel(): {who}, order {order_id} cancelled")
        closed.append(holon)
    return closed


def cancel_while_standing(
    ex: Execution,
    store: KnowledgeStore,
    order_id: str,
    who: str,
    replan: Callable[[Case], LiveOutcome],
) -> tuple[Cancel, dict[str, Any] | None]:
    """Cancel `order_id` in an execution that stands meanwhile (`lmas run --cancel`):
    decided, recorded, re-planned by `replan(case)` (a `LiveOutcome`) when the plan in force
    has work of a removed assembly, the holons closed; (the cancel, the re-plan's JSON)."""
    from lmas_kg.knowledge.loading import read_case

    case = dataclasses.replace(read_case(store), name=ex.case.name)
    cancel = plan_cancel(store, case, order_id, ex.system)
    record_cancel(store, cancel, who, ex.now)
    outcome = None
    if in_plan(ex.system, cancel.removed):
        result = replan(cancelled_case(case, cancel))
        if result.plan is None:
            raise Conflict("no-plan", f"no plan without {', '.join(cancel.removed)} was found")
        outcome = result.to_json()
    close_cancelled(ex.system, order_id, who)
    return cancel, outcome


def checked_update(case: Case, order_id: str, fields: Any) -> tuple[dict[str, Any], str]:
    """The change an update asks for (field -> [old, new]) and its SPARQL update;
    `InvalidInput` naming the field (unknown, wrong type, a due date before the order's
    release) and nothing stored."""
    order = find_order(case, order_id)
    source = f"order {order_id}"
    if not isinstance(fields, dict) or not fields:
        known = ", ".join(UPDATABLE)
        message = f"An order update is a JSON object with one or more of {known}."
        raise InvalidInput([Violation(source, "/", "order-update", message)])
    bad = []
    for name, given in fields.items():
        if name not in UPDATABLE:
            known = ", ".join(UPDATABLE)
            message = f"{name!r} cannot be changed; an update sets {known}."
            bad.append(Violation(source, f"/{name}", "updatable-field", message))
        elif not _of_type(name, given):
            message = f"{name!r} is {UPDATABLE[name]}, not {json.dumps(given)}."
            bad.append(Violation(source, f"/{name}", "field-type", message))
    due = fields.get("latest_finish_s")
    if not bad and due is not None and due < order.earliest_start_s:
        message = (
            f"'latest_finish_s' ({due:g} s) is before the order's release "
            f"(earliest_start_s {order.earliest_start_s:g} s)."
        )
        bad.append(Violation(source, "/latest_finish_s", "due-after-release", message))
    if bad:
        raise InvalidInput(bad)
    changed = dataclasses.replace(
        order,
        priority=fields.get("priority", order.priority),
        latest_finish_s=float(due) if due is not None else order.latest_finish_s,
    )
    merged = dataclasses.replace(
        case,
        orders=dataclasses.replace(
            case.orders,
            orders=tuple(changed if o.id == order_id else o for o in case.orders.orders),
        ),
    )
    outcome = check_case(merged.to_json_files(), source=case.name)
    if not outcome.valid:
        raise InvalidInput(outcome.violations)
    detail = {name: [getattr(order, name), getattr(changed, name)] for name in fields}
    update = render_query(
        "service/update_order",
        order=iri(ns.instance_iri("order", order_id)),
        priority="UNDEF" if "priority" not in fields else integer(int(fields["priority"])),
        latestFinish="UNDEF" if due is None else dbl(float(due)),
    )
    return detail, update


def _of_type(name: str, given: Any) -> bool:
    if isinstance(given, bool):
        return False
    if name == "priority":
        return isinstance(given, int)
    return isinstance(given, int | float) and math.isfinite(given)


class OrderChanges:
    """The service's order changes. A change waits for the planning job being planned (one
    plan at a time, `PlanningQueue.exclusive`) and holds the case (`changes`); a cancel
    during a run holds the run still from the decision to the new plan in force, so that
    what is removed is exactly what had not begun."""

    def __init__(
        self,
        store: KnowledgeStore,
        config: ServiceConfig,
        simulation: Simulation,
        knowledge: SystemKnowledge,
        planner: PlanningQueue,
        orders: Orders,
        changes: threading.Lock,
    ) -> None:
        self._store = store
        self._config = config
        self._simulation = simulation
        self._knowledge = knowledge
        self._planner = planner
        self._orders = orders
        self._changes = changes

    def cancel(self, order_id: str, who: str = API) -> dict[str, Any]:
        """Cancel `order_id` (see the module doc); the change, what it did and, when the
        plan was re-planned, the live re-plan or the planning job."""
        sim = self._simulation
        with self._planner.exclusive(), self._changes, sim.held():
            with sim.lock:
                ex = sim.execution
                system = ex.system if ex is not None and ex.configured else None
                case = self._knowledge.case()
                cancel = plan_cancel(self._store, case, order_id, system)
                live = ex if ex is not None and system is not None and not ex.finished else None
                replanned = live is not None and in_plan(system, cancel.removed)
                if not replanned:
                    at_s = None if live is None else live.now
                    change = record_cancel(self._store, cancel, who, at_s)
                    if system is not None:
                        close_cancelled(system, order_id, who)
            outcome = None
            if live is not None and replanned:
                outcome = self._replan_held(live, cancelled_case(case, cancel), cancel, who)
                change = changes(self._store, order_id)[-1]
        job = None
        if live is None and cancel.removed and self._plan_in_force():
            job = self._orders.plan_now().to_json()  # the plan follows the case
        return {"order": order_id, "change": change, "removed": list(cancel.removed),
                "kept": list(cancel.kept), "note": cancel.note(), "live": outcome,
                "job": job}  # fmt: skip

    def update(self, order_id: str, fields: Any, who: str = API) -> dict[str, Any]:
        """Set an order's priority and/or due date (`latest_finish_s`), then re-plan (a
        planning job: live into the running execution, else from scratch)."""
        sim = self._simulation
        with self._planner.exclusive(), self._changes:
            case = self._knowledge.case()
            with sim.exclusive() as ex:
                system = ex.system if ex is not None and ex.configured else None
                check_changeable(self._store, case, order_id, system)
                now = ex.now if ex is not None and system is not None and not ex.finished else None
            detail, update = checked_update(case, order_id, fields)
            change = record(self._store, order_id, UPDATE, who, detail, at_s=now, update=update)
        replanned = self._plan_in_force() or now is not None
        job = self._orders.plan_now(REPLAN) if replanned else None  # priorities matter to all
        return {"order": order_id, "change": change, "job": None if job is None else job.to_json()}

    def _plan_in_force(self) -> bool:
        from lmas_kg.planning.plan_graph import read_schedule

        return read_schedule(self._store) is not None

    def _replan_held(self, ex: Execution, case: Case, cancel: Cancel, who: str) -> dict[str, Any]:
        """Plan `case` from now while the run stands (`held` by the caller), then, under the
        lock, record the cancel and put the plan in force, charged as the planning queue's
        standing attempt is; `Conflict` (nothing changed) when no plan is found."""
        sim, config = self._simulation, self._config
        limit = min(case.orders.optimization.time_limit_s, config.live_time_limit_s)
        with sim.lock:
            weight = stability_weight(case.orders.optimization.extra)
            running, speed = sim.state == "running", sim.speed
            ahead = standing_charge_s(running, speed, config.live_charge_factor, limit)
            taken = capture(ex, case, CANCEL_MODE, ex.now + ahead, weight)
        raw, wall = solve(case, taken, time_limit_s=limit, threads=config.plan_threads)
        with sim.lock:
            if sim.execution is not ex or id(ex.system) != taken.system_id or not raw.operations:
                raise Conflict(
                    "no-plan",
                    f"No plan without the assemblies of {cancel.order} was found "
                    f"({raw.status}); nothing was changed.",
                )
            charge = standing_charge_s(running, speed, config.live_charge_factor, wall)
            record_cancel(self._store, cancel, who, ex.now)
            outcome = commit(ex, case, taken, raw, wall_s=wall, charge_s=charge)
            close_cancelled(ex.system, cancel.order, who)
            if outcome.plan is not None:
                sim.plan_replaced(outcome.plan)
                if sim.state == "finished":
                    sim.start(sim.speed)
            return outcome.to_json()
