"""The broker holon's services, as one facade the REST API (or any other client) calls.

`Service` owns the process's one `KnowledgeStore` and offers what the thesis's broker,
HMS and user interface holons offer (R1, R22, R27-R29, R35, R41, R44-R48; docs/service.md),
each concern in a part of its own: the system knowledge (`system_knowledge`), orders and
their planning jobs (`orders`, `planning_queue`), the plan in force (`plans`), what is shown
(`views`: snapshot, holons, events, orders' status) and the execution under operator
control (`execution`: simulation, holon commands, disruptions, recovery). It knows nothing
of HTTP.

Crash safety: an accepted order and its planning job record are written in one
transaction, so a restarted service finds every accepted order with its job; a job that
was queued or running when the process died is planned again. The simulation's control
state is recorded on every command; on restart an execution found in the graph is replayed
(deterministically) up to its last committed transition and resumes as it was.
Injected failures (`inject_disruption`) are part of that control state: each request (unit,
absolute failure time or operation, strategy), the original plan and every decision of the
switch mechanism holon (strategy, spare delay, the re-plan put in force) are recorded, so the
replay re-arms the same failures and replays the same decisions instead of re-planning.
Not covered: a decision taken in the instant between an event's commit and the control
record's write (a crash there re-decides, and a re-plan may differ), and a reorganisation
that found no plan (the switch mechanism records no decision for it, so the decisions of
later failures would be replayed one failure early). A reset forgets the failures.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lmas_kg.knowledge.sparql_endpoint import SparqlEndpoint
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service import heap
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.devices import devices_for
from lmas_kg.service.equipment import Equipment
from lmas_kg.service.execution import ExecutionControl
from lmas_kg.service.floor_view import FloorView
from lmas_kg.service.jobs import Job, JobRegistry
from lmas_kg.service.live_cache import LiveCache
from lmas_kg.service.live_feed import LiveFeed
from lmas_kg.service.live_replan import REPLAN, LiveReplanner
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.order_changes import OrderChanges
from lmas_kg.service.order_changes import changes as order_changes
from lmas_kg.service.orders import Orders
from lmas_kg.service.planning_history import history_in_force, history_view
from lmas_kg.service.planning_queue import PlanningQueue
from lmas_kg.service.plans import Plans
from lmas_kg.service.records import save_simulation_state
from lmas_kg.service.system_knowledge import SystemKnowledge
from lmas_kg.service.views import Views


class Service:
    """The one facade: each method hands the request to the part of its concern."""

    def __init__(self, store: KnowledgeStore, config: ServiceConfig | None = None) -> None:
        self.store = store
        self.config = config or ServiceConfig()
        self.sparql = SparqlEndpoint(store, self.config.sparql)
        devices = devices_for(self.config.devices, self.config.mqtt_url, self.config.device_speed)
        on_change = functools.partial(save_simulation_state, store)
        self.simulation = Simulation(store, on_change, devices)
        self.simulation.disruption_options = {
            "replan_limit_s": min(10.0, self.config.plan_time_limit_s),
            "threads": self.config.plan_threads,
        }
        changes = threading.Lock()  # one change of the case, its orders or its plan at a time
        jobs = JobRegistry(store)
        self._knowledge = SystemKnowledge(store, self.config, self.simulation, changes)
        self._plans = Plans(store, self.simulation, self._knowledge, changes)
        live = LiveReplanner(self.simulation, charge_factor=self.config.live_charge_factor)
        self._planner = PlanningQueue(store, self.config, jobs, self._knowledge, self._plans, live)
        self._orders = Orders(store, jobs, self._planner, self._knowledge, changes)
        self._order_changes = OrderChanges(
            store, self.config, self.simulation, self._knowledge, self._planner, self._orders,
            changes,
        )  # fmt: skip
        self._equipment = Equipment(
            store,
            self.simulation,
            self._knowledge,
            self.config,
            changes,
            lambda: self._orders.plan_now(REPLAN),  # a changed factory: re-optimise
        )
        self._views = Views(store, self.simulation, jobs, self._knowledge)
        self._live = LiveCache(store, self.simulation)  # the views many viewers poll
        self._execution = ExecutionControl(store, self.config, self.simulation, self._views)
        self._floor = FloorView(
            self._knowledge, self._plans, self.simulation, self.execution_record
        )
        self._orders.recover()

    @classmethod
    def open(cls, path: Path | str | None, config: ServiceConfig | None = None) -> Service:
        return cls(KnowledgeStore(path), config)

    def start(self) -> None:
        """Resume what a previous process left running, then start the planning worker (a
        job the previous process left is then planned live into the resumed execution)."""
        self._execution.resume()
        self._orders.prepare()
        if self.config.settle_heap:
            heap.settle()
        self._planner.start()

    def close(self) -> None:
        self.simulation.close()
        self._planner.stop()
        self.store.flush()

    # -- knowledge (R1, R22: update_system_knowledge) ------------------------------------

    def put_knowledge(self, files: Mapping[str, Any]) -> dict[str, Any]:
        """Validate the seven files and make them the system knowledge (nothing is stored
        when any violation is found). The plan and the execution of the old case go."""
        return self._knowledge.put(files)

    def examples(self) -> list[str]:
        """The names of the shipped example cases."""
        return self._knowledge.examples()

    def load_example(self, name: str) -> dict[str, Any]:
        return self._knowledge.load_example(name)

    @staticmethod
    def benchmark_cases() -> list[str]:
        return SystemKnowledge.benchmark_cases()

    def generate_case(self, case_id: str, seed: int = 0) -> dict[str, Any]:
        """Generate benchmark case `case_id` (thesis tables 13/14) with `seed` and load it."""
        return self._knowledge.generate(case_id, seed)

    def get_knowledge(self) -> dict[str, Any]:
        """The seven files as the knowledge graph holds them (R22, read back)."""
        return self._knowledge.files()

    def knowledge_summary(self) -> dict[str, Any]:
        return self._knowledge.summary()

    # -- equipment changes (R1 update_system_knowledge, issue 14 item 6) -----------------

    def equipment(self) -> dict[str, Any]:
        """Every unit with its type, state, cell and maintenance window; every change."""
        return self._equipment.units()

    def add_equipment(self, entry: Any, *, requested_by: str) -> dict[str, Any]:
        """Add a unit (an assembly_equipment.json entry); re-planned live during a run."""
        return self._equipment.add(entry, requested_by=requested_by)

    def start_maintenance(self, unit_id: str, body: Any, *, requested_by: str) -> dict[str, Any]:
        """Take a unit out for a maintenance window (`from_s`, `until_s`)."""
        return self._equipment.maintenance(unit_id, body, requested_by=requested_by)

    def end_maintenance(self, unit_id: str, *, requested_by: str) -> dict[str, Any]:
        """End a unit's maintenance window now."""
        return self._equipment.end_maintenance(unit_id, requested_by=requested_by)

    # -- orders and planning jobs (R27-R29, R33) -----------------------------------------

    def submit_orders(
        self, content: Any, *, idempotency_key: str | None = None
    ) -> tuple[Job, bool]:
        """Validate and store the orders of a customer_order.json content and queue a
        planning job for them; (job, replayed)."""
        return self._orders.submit(content, idempotency_key=idempotency_key)

    def plan_now(self) -> Job:
        """Queue a planning job for the orders the knowledge graph holds (R29)."""
        return self._orders.plan_now()

    def job(self, job_id: str) -> Job:
        return self._orders.job(job_id)

    def jobs(self) -> list[Job]:
        return self._orders.jobs()

    def wait_for_job(self, job_id: str, timeout_s: float) -> Job:
        return self._orders.wait_for_job(job_id, timeout_s)

    def job_history(self, job_id: str) -> dict[str, Any]:
        """A planning job's history (R30-R32): input, model, solution, progress curve."""
        return history_view(self._orders.job(job_id))

    def planning_history(self) -> dict[str, Any]:
        """The history of the planning job whose plan is in force."""
        return history_in_force(self.store, self._orders.jobs())

    # -- the plan in force (R46) ---------------------------------------------------------

    def schedule(self) -> Schedule:
        return self._plans.schedule()

    def load_schedule(self, content: Any) -> Schedule:
        """Check a saved schedule against the case's validity rules, then make it the plan
        in force (nothing is stored when a rule is broken)."""
        return self._plans.load(content)

    # -- what is shown (R35, R48) --------------------------------------------------------

    def live_version(self) -> str:
        """An opaque token of the live state's version: equal tokens, equal snapshot,
        holons, orders and run record (live_cache.py)."""
        return self._live.version().token()

    def live_feed(self, after: int = 0) -> LiveFeed:
        """A push stream's cursor: the status, then the transitions after sequence `after`."""
        return LiveFeed(self.store, self.simulation, self._views, self._live, after)

    def snapshot(self) -> dict[str, Any]:
        """Every holon's state and data at one simulated instant (R48): at the execution's
        last event, built once per live version (the same object: do not change it)."""
        return self._live.view("snapshot", self._views.snapshot)

    def holons(self, kind: str | None = None) -> list[dict[str, Any]]:
        name = "holons" if kind is None else f"holons?kind={kind}"
        return self._live.view(name, lambda: self._views.holons(kind))

    def holon(self, holon_id: str) -> dict[str, Any]:
        """One holon's detail (history, schedule, commands), built once per live version."""
        return self._live.view(f"holon/{holon_id}", lambda: self._views.holon(holon_id))

    def events(
        self, *, after: int = 0, limit: int = 200, holon: str | None = None
    ) -> list[dict[str, Any]]:
        return self._views.events(after=after, limit=limit, holon=holon)

    def orders(self) -> list[dict[str, Any]]:
        return self._live.view("orders", self._views.orders)

    def order(self, order_id: str) -> dict[str, Any]:
        return self._views.order(order_id) | {"changes": order_changes(self.store, order_id)}

    def cancel_order(self, order_id: str, who: str = "api") -> dict[str, Any]:
        """Cancel an order (docs/execution.md, "Cancelling and changing orders"): its
        assemblies not begun leave the plan, the begun ones finish."""
        return self._order_changes.cancel(order_id, who)

    def update_order(self, order_id: str, fields: Any, who: str = "api") -> dict[str, Any]:
        """Set an order's priority and/or due date (`latest_finish_s`), then re-plan."""
        return self._order_changes.update(order_id, fields, who)

    # -- the execution (R35, R41; UC2) ---------------------------------------------------

    def holon_command(self, holon_id: str, command: str) -> dict[str, Any]:
        """An operator command on a holon (R35, R37; thesis figures 36 and 45): see
        `ExecutionControl.holon_command`."""
        return self._execution.holon_command(holon_id, command)

    def holon_command_table(self) -> dict[str, dict[str, list[str]]]:
        """Holon class -> state -> the operator commands that state allows (the guard's
        table, `hms.command_table`), for the operator page's rows."""
        from lmas_kg.holons import hms

        return hms.command_table(self.store)

    def simulation_status(self) -> dict[str, Any]:
        return self._execution.status()

    def start_simulation(self, speed: float | None = None, *, paced: bool = True) -> dict[str, Any]:
        return self._execution.start(speed, paced=paced)

    def pause_simulation(self) -> dict[str, Any]:
        return self._execution.pause()

    def reset_simulation(self) -> dict[str, Any]:
        return self._execution.reset()

    def set_simulation_time(self, time_s: float) -> dict[str, Any]:
        return self._execution.set_time(time_s)

    def execution_record(self) -> dict[str, Any]:
        """The run record so far (execution.md), built once per live version."""
        return self._live.view("record", self._execution.record)

    def floor(self) -> dict[str, Any]:
        """The shop-floor map's model (docs/execution.md, "The floor map"): of the execution
        in force so far, or of the plan alone; built once per live version."""
        return self._live.view("floor", self._floor.model)

    def inject_disruption(
        self, unit: str, at: float | str | None = None, strategy: str = "AUTO"
    ) -> dict[str, Any]:
        """Fail equipment unit `unit` (`at`: None for now, simulated seconds, or an
        operation id: at its end; `strategy`: LOCAL_FIX, REORGANIZATION or AUTO)."""
        return self._execution.inject_disruption(unit, at, strategy)

    def disruptions(self) -> list[dict[str, Any]]:
        return self._execution.disruptions()

    def disruption(self, ident: int) -> dict[str, Any]:
        return self._execution.disruption(ident)
