"""The broker holon's services, as one facade the REST API (or any other client) calls.

`Service` owns the process's one `KnowledgeStore` and offers what the thesis's broker,
HMS and user interface holons offer (R1, R22, R27-R29, R35, R41, R44-R48): put and get
the system knowledge, accept orders and plan them as a background job (through the
scheduler holon's entry point, `planning.scheduler.plan`), get and load a schedule
(checked by `planning.checker` before it is stored), the snapshot and holon services,
simulation control and the event history. It knows nothing of HTTP.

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

import contextlib
import dataclasses
import hashlib
import importlib.util
import json
import logging
import queue
import secrets
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any
from urllib.parse import unquote

from lmas_kg.knowledge import loading
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import FILES, Case
from lmas_kg.knowledge.sparql_endpoint import SparqlEndpoint
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput, Violation
from lmas_kg.planning.progress import Progress
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.errors import Conflict, NotFound, ServiceError
from lmas_kg.service.jobs import (
    _RECORD,
    SERVICE_GRAPH,
    Job,
    _AlsoWriting,
    _now,
    _progress_json,
    _record_update,
)
from lmas_kg.service.live_simulation import Simulation

log = logging.getLogger(__name__)


class Service:
    def __init__(self, store: KnowledgeStore, config: ServiceConfig | None = None) -> None:
        self.store = store
        self.config = config or ServiceConfig()
        self.sparql = SparqlEndpoint(store, self.config.sparql)
        self.simulation = Simulation(store, self._record_simulation)
        self.simulation.disruption_options = {
            "replan_limit_s": min(10.0, self.config.plan_time_limit_s),
            "threads": self.config.plan_threads,
        }
        self._jobs: dict[str, Job] = {}
        self._by_key: dict[str, str] = {}
        self._orders_lock = threading.Lock()
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._worker: threading.Thread | None = None
        self._generation = 0  # bumped by every new case: a job of an older case is superseded
        self._recover()

    @classmethod
    def open(cls, path: Path | str | None, config: ServiceConfig | None = None) -> Service:
        return cls(KnowledgeStore(path), config)

    def start(self) -> None:
        """Start the planning worker (and resume what a previous process left running)."""
        if self._worker is None:
            self._worker = threading.Thread(target=self._work, name="lmas-planner", daemon=True)
            self._worker.start()
        self._resume_simulation()

    def close(self) -> None:
        self.simulation._halt()
        if self._worker is not None:
            self._queue.put(None)
            self._worker.join(timeout=self.config.plan_time_limit_s + 5)
            self._worker = None
        self.store.flush()

    # -- knowledge (R1, R22: update_system_knowledge) ---------------------------------------

    def put_knowledge(self, files: Mapping[str, Any]) -> dict[str, Any]:
        """Validate the seven files and make them the system knowledge (nothing is stored
        when any violation is found). The plan and the execution of the old case go."""
        unknown = sorted(set(files) - set(FILES))
        if unknown:
            raise InvalidInput(
                Violation(name, "/", "known-file", f"{name!r} is not one of the seven files.")
                for name in unknown
            )
        return self._replace_case(lambda store: loading.load_case(store, dict(files)))

    def examples(self) -> list[str]:
        """The names of the shipped example cases."""
        folder = self.config.examples_dir
        if not folder.is_dir():
            return []
        return sorted(d.name for d in folder.iterdir() if all((d / f).is_file() for f in FILES))

    def load_example(self, name: str) -> dict[str, Any]:
        if name not in self.examples():
            raise NotFound("example", f"There is no example case {name!r}.")
        return self._replace_case(
            lambda store: loading.load_case(store, self.config.examples_dir / name)
        )

    @staticmethod
    def benchmark_cases() -> list[str]:
        from lmas_kg.generator.cases import CASE_IDS

        return list(CASE_IDS)

    def generate_case(self, case_id: str, seed: int = 0) -> dict[str, Any]:
        """Generate benchmark case `case_id` (thesis tables 13/14) with `seed` and load it."""
        from lmas_kg.generator.cases import benchmark_case
        from lmas_kg.generator.generate import generate
        from lmas_kg.generator.params import GeneratorError

        try:
            case = generate(benchmark_case(case_id).params(), seed, name=case_id)
        except GeneratorError as exc:
            raise InvalidInput(
                [Violation("generator", "/case", "benchmark-case", str(exc))]
            ) from None
        return self._replace_case(lambda store: loading.load_case(store, case))

    def _replace_case(self, load: Callable[[KnowledgeStore], Case]) -> dict[str, Any]:
        """Make the case `load` validates and stores the system knowledge. The old case's
        plan and execution go in the same transaction as the new case comes (a crash
        leaves one case or the other, never a new case with an old plan); an input that
        is rejected changes nothing, not even a running simulation."""
        sim = self.simulation
        ends = (
            f"DROP SILENT GRAPH <{ns.PLAN_GRAPH}> ;\nDROP SILENT GRAPH <{ns.EXECUTION_GRAPH}> ;\n"
            + _record_update(
                ns.instance_iri("simulation", "current"),
                {"state": "idle", "speed": None, "time_s": 0.0, "active": False},
                "SimulationControl",
            )
        )
        with self._orders_lock:
            was_running = sim.state == "running"
            sim._halt()  # held still while the input is checked
            proxy = _AlsoWriting(self.store, ends)
            try:
                case = load(proxy)  # type: ignore[arg-type]
            except BaseException:
                if was_running:
                    with sim.lock:
                        sim._launch()  # carry on as if nothing was asked
                raise
            if not proxy.written:
                self.store.update(ends)
            self._generation += 1
            sim.reset()
            return knowledge_summary(case)

    def get_knowledge(self) -> dict[str, Any]:
        """The seven files as the knowledge graph holds them (R22, read back)."""
        return self._case().to_json_files()

    def _case(self) -> Case:
        try:
            return loading.read_case(self.store)
        except LookupError:
            raise NotFound("no-case", "No case is loaded: PUT /knowledge first.") from None

    def knowledge_summary(self) -> dict[str, Any]:
        return knowledge_summary(self._case())

    # -- orders (R27-R29) -------------------------------------------------------------------

    def submit_orders(
        self, content: Any, *, idempotency_key: str | None = None
    ) -> tuple[Job, bool]:
        """Validate and store the orders of a customer_order.json content and queue a
        planning job for them; (job, replayed). With an idempotency key, a repeated request
        returns the first one's job and stores nothing again."""
        fingerprint = hashlib.sha256(
            json.dumps(content, sort_keys=True, ensure_ascii=False).encode()
        ).hexdigest()
        with self._orders_lock:
            if idempotency_key is not None and idempotency_key in self._by_key:
                job = self._jobs[self._by_key[idempotency_key]]
                if job.fingerprint != fingerprint:
                    raise Conflict(
                        "idempotency-key-reused",
                        "This Idempotency-Key was used for a different request.",
                    )
                return job, True
            ids = []
            if isinstance(content, dict) and isinstance(content.get("orders"), list):
                ids = [o.get("id") for o in content["orders"] if isinstance(o, dict)]
            job = Job(
                id=secrets.token_hex(8),
                orders=[i for i in ids if isinstance(i, str)],
                idempotency_key=idempotency_key,
                fingerprint=fingerprint,
            )
            proxy = _AlsoWriting(self.store, _record_update(job.iri, job.to_json(), "PlanningJob"))
            created = loading.submit_orders(proxy, content)  # type: ignore[arg-type]
            job.assemblies = [a.id for a in created]
            self._save_job(job)  # the record again, now with the assemblies it created
            self._jobs[job.id] = job
            if idempotency_key is not None:
                self._by_key[idempotency_key] = job.id
            self._queue.put(job.id)
            return job, False

    def plan_now(self) -> Job:
        """Queue a planning job for the orders the knowledge graph holds (R29)."""
        case = self._case()
        with self._orders_lock:
            job = Job(id=secrets.token_hex(8), orders=[o.id for o in case.orders.orders])
            self._save_job(job)
            self._jobs[job.id] = job
            self._queue.put(job.id)
            return job

    def orders(self) -> list[dict[str, Any]]:
        case = self._case()
        return [self._order_view(case, o.id) for o in case.orders.orders]

    def order(self, order_id: str) -> dict[str, Any]:
        case = self._case()
        if not any(o.id == order_id for o in case.orders.orders):
            raise NotFound("order", f"There is no order {order_id!r}.")
        return self._order_view(case, order_id)

    def _order_view(self, case: Case, order_id: str) -> dict[str, Any]:
        order = next(o for o in case.orders.orders if o.id == order_id)
        jobs = [j for j in self._jobs.values() if order_id in j.orders]
        job = max(jobs, key=lambda j: j.created_at, default=None)
        holon = None
        with self.simulation.exclusive() as ex:
            if ex is not None:
                holon = self._holon_views().get(ns.instance_iri("holon", f"OH-{order_id}"))
        if holon is not None and holon.get("state"):
            status = holon["state"]
        elif job is None:
            status = "accepted"
        else:
            status = {"queued": "accepted", "running": "planning", "done": "planned"}.get(
                job.status, job.status
            )
        return {
            "id": order.id,
            "status": status,
            "order": order.to_json(),
            "assemblies": [a.id for a in case.assemblies() if a.order == order_id],
            "job": None if job is None else job.id,
            "holon": None if holon is None else holon["id"],
        }

    # -- jobs (R33: progress) ----------------------------------------------------------------

    def job(self, job_id: str) -> Job:
        try:
            return self._jobs[job_id]
        except KeyError:
            raise NotFound("job", f"There is no job {job_id!r}.") from None

    def jobs(self) -> list[Job]:
        return sorted(self._jobs.values(), key=lambda j: j.created_at)

    def wait_for_job(self, job_id: str, timeout_s: float) -> Job:
        deadline = time.monotonic() + timeout_s
        job = self.job(job_id)
        while job.status in ("queued", "running") and time.monotonic() < deadline:
            time.sleep(0.05)
        return job

    def _save_job(self, job: Job) -> None:
        self.store.update(_record_update(job.iri, job.to_json(), "PlanningJob"))

    def _work(self) -> None:
        while True:
            job_id = self._queue.get()
            if job_id is None:
                return
            # every job queued meanwhile is planned by the same run: a plan covers all the
            # orders the graph holds, so a burst of N orders is planned once, not N times
            batch, stopping = [job_id], False
            while True:
                try:
                    more = self._queue.get_nowait()
                except queue.Empty:
                    break
                if more is None:
                    stopping = True  # closing: what is still queued is planned after a restart
                    break
                batch.append(more)
            if stopping:
                return
            jobs = [self._jobs.get(i) for i in dict.fromkeys(batch)]
            jobs = [j for j in jobs if j is not None and j.status in ("queued", "running")]
            if not jobs:
                continue
            try:
                self._plan_jobs(jobs)
            except Exception as exc:  # the worker must survive a failing plan
                log.exception("planning jobs %s failed", ", ".join(j.id for j in jobs))
                for job in jobs:
                    job.status, job.error, job.finished_at = "failed", str(exc), _now()
                with contextlib.suppress(Exception):
                    self._save_jobs(jobs)

    def _save_jobs(self, jobs: list[Job]) -> None:
        """The records of `jobs`, in one transaction."""
        self.store.update(
            " ;\n".join(_record_update(j.iri, j.to_json(), "PlanningJob") for j in jobs)
        )

    def _plan_jobs(self, jobs: list[Job]) -> None:
        from lmas_kg.planning.plan_graph import store_schedule
        from lmas_kg.planning.scheduler import plan

        generation = self._generation
        started = _now()
        for job in jobs:
            job.status, job.started_at = "running", started
            if job is not jobs[0]:
                job.notes.append(f"planned together with job {jobs[0].id}")
        self._save_jobs(jobs)
        case = loading.read_case(self.store)
        limit = min(case.orders.optimization.time_limit_s, self.config.plan_time_limit_s)

        def progress(p: Progress) -> None:
            now = _progress_json(p)
            for job in jobs:
                job.progress = now

        schedule = plan(case, time_limit_s=limit, threads=self.config.plan_threads,
                        progress=progress)  # fmt: skip
        result = {
            "status": schedule.status,
            "makespan_s": schedule.makespan_s,
            "lower_bound_s": schedule.lower_bound_s,
            "gap": schedule.gap,
            "solve_time_s": schedule.solve_time_s,
            "reasons": schedule.extra.get("reasons"),
        }
        finished = _now()
        if generation != self._generation:
            status, error = "superseded", None
            note = "a new case was loaded while planning; the plan was not stored"
        elif schedule.operations:
            with self._orders_lock:
                self.simulation.reset()
                store_schedule(self.store, schedule)  # R44: the plan in force for all holons
            status, error, note = "done", None, None
        else:
            status, error, note = "failed", f"no schedule: {schedule.status}", None
        for job in jobs:
            job.result, job.finished_at = dict(result), finished
            job.status, job.error = status, error
            if note:
                job.notes.append(note)
        self._save_jobs(jobs)

    # -- schedule (R46) ---------------------------------------------------------------------

    def schedule(self) -> Schedule:
        from lmas_kg.planning.plan_graph import read_schedule

        schedule = read_schedule(self.store)
        if schedule is None:
            raise NotFound("no-schedule", "There is no schedule yet: submit an order or load one.")
        return schedule

    def load_schedule(self, content: Any) -> Schedule:
        """Check a saved schedule against the case's validity rules, then make it the plan
        in force (nothing is stored when a rule is broken)."""
        from lmas_kg.planning.checker import check_schedule
        from lmas_kg.planning.plan_graph import store_schedule

        file = "schedule.json"
        if not isinstance(content, dict):
            raise InvalidInput(
                [Violation(file, "/", "schedule-object", "A schedule is an object.")]
            )
        try:
            schedule = Schedule.from_json(content)
        except (TypeError, KeyError, ValueError, AttributeError) as exc:
            raise InvalidInput([Violation(file, "/", "schedule-shape", str(exc))]) from None
        case = self._case()
        try:
            found = check_schedule(case, schedule)
        except (TypeError, KeyError, ValueError, AttributeError) as exc:
            raise InvalidInput([Violation(file, "/", "schedule-shape", str(exc))]) from None
        if found:
            raise InvalidInput(Violation(file, v.subject, v.rule, v.message) for v in found)
        with self._orders_lock:
            self.simulation.reset()
            store_schedule(self.store, schedule)
        return self.schedule()

    # -- snapshot and holons (R35, R48) ---------------------------------------------------------

    def _holon_views(self) -> dict[str, dict[str, Any]]:
        from lmas_kg.holons import hms

        return {iri: dataclasses.asdict(v) for iri, v in hms.snapshot(self.store).items()}

    def snapshot(self) -> dict[str, Any]:
        """Every holon's state and data at one simulated instant (R48)."""
        with self.simulation.exclusive():
            holons = list(self._holon_views().values())
            status = self.simulation.status()
            last = self._events(after=0, limit=1, newest=True)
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
        view = self._find_holon(holon_id)
        view["events"] = self._events(after=0, limit=20, holon=view["holon"], newest=True)
        return view

    def _find_holon(self, holon_id: str) -> dict[str, Any]:
        for view in self._holon_views().values():
            if view["id"] == holon_id:
                return view
        raise NotFound("holon", f"There is no holon {holon_id!r} (start the simulation first).")

    def holon_command(self, holon_id: str, command: str) -> dict[str, Any]:
        """pause, unpause or replan an order holon (R35; thesis figure 45)."""
        from lmas_kg.holons import hms
        from lmas_kg.holons.transitions import IllegalTransition

        actions = {"pause": hms.pause, "unpause": hms.unpause, "replan": hms.replan}
        if command not in actions:
            raise NotFound("command", f"There is no holon command {command!r}.")
        with self.simulation.exclusive() as ex:
            view = self._find_holon(holon_id)
            if view["kind"] != "OrderHolon" or not view["controls"]:
                raise Conflict(
                    "holon-command",
                    f"{holon_id} is a {view['kind']}: pause, unpause and replan are services "
                    "of order holons.",
                )
            if ex is None or not ex.configured:
                raise Conflict("simulation-not-started", "Start the simulation first.")
            order_id = unquote(view["controls"].rsplit("/", 1)[-1])
            try:
                actions[command](ex.system, order_id)
            except (IllegalTransition, KeyError) as exc:
                raise Conflict("illegal-transition", str(exc)) from None
            return self._find_holon(holon_id)

    # -- simulation (R41) -----------------------------------------------------------------------

    def simulation_status(self) -> dict[str, Any]:
        return self.simulation.status()

    def start_simulation(self, speed: float | None = None, *, paced: bool = True) -> dict:
        self.simulation.start(speed or self.config.default_speed if paced else None)
        return self.simulation.status()

    def pause_simulation(self) -> dict[str, Any]:
        self.simulation.pause()
        return self.simulation.status()

    def reset_simulation(self) -> dict[str, Any]:
        self.simulation.reset()
        return self.simulation.status()

    def set_simulation_time(self, time_s: float) -> dict[str, Any]:
        if time_s < 0:
            raise InvalidInput([Violation("request", "/time_s", "time-nonnegative",
                                          "The simulated time cannot be negative.")])  # fmt: skip
        self.simulation.set_time(time_s)
        return self.simulation.status()

    def execution_record(self) -> dict[str, Any]:
        """The run record so far (execution.md): planned vs executed per operation (with
        failures: the disruptions, and the executed schedule as re-planned or fixed)."""
        from lmas_kg.simulation.record import build_record

        with self.simulation.exclusive() as ex:
            if ex is None or self.simulation.plan is None:
                raise NotFound("no-execution", "Nothing is being executed.")
            if ex.disruptions is not None:
                from lmas_kg.disruption.record import build_disruption_record

                record = build_disruption_record(ex, ex.disruptions).to_json()
                views = self.simulation.disruption_views()
                handled = {v["injected"]: v for v in views if v["status"] != "armed"}
                record["disruptions"] = [
                    handled.get(d.get("injected"), d) for d in record["disruptions"]
                ]
            else:
                record = build_record(ex, self.simulation.plan).to_json()
            record["simulation"] = self.simulation.status()
            return record

    # -- disruptions (UC2: failure injection, the switch mechanism holon) ------------------------

    def inject_disruption(
        self, unit: str, at: float | str | None = None, strategy: str = "AUTO"
    ) -> dict[str, Any]:
        """Fail equipment unit `unit` of the execution of the plan in force (`at`: None for
        now, simulated seconds, or an operation id: at its end; `strategy`: LOCAL_FIX,
        REORGANIZATION or AUTO). The failure is recorded with the simulation's control
        state, with the switch mechanism's decisions as they are taken, so a restart
        replays the same run. Returns the disruption's record (its status says whether it
        is handled yet)."""
        if not self.disruptions_available():
            raise Conflict("no-disruptions", "The disruption layer is not installed.")
        return self.simulation.inject(unit, at, strategy)

    def disruptions(self) -> list[dict[str, Any]]:
        return self.simulation.disruption_views()

    def disruption(self, ident: int) -> dict[str, Any]:
        return self.simulation.disruption_view(ident)

    def _record_simulation(self, state: dict[str, Any]) -> None:
        self.store.update(_record_update(ns.instance_iri("simulation", "current"), state,
                                         "SimulationControl"))  # fmt: skip

    def _resume_simulation(self) -> None:
        """Replay the execution a previous process left (deterministic) up to its last
        committed time, and carry on as it was (running at its speed, paused, finished).

        The replay rewrites the execution graph from the start, so the time it replays to
        is recorded first: a crash during the replay leaves a shorter graph, and the next
        start still replays up to the original time."""
        record = self._read_record(ns.instance_iri("simulation", "current"))
        if not record or not record.get("active"):
            return
        last = self._events(after=0, limit=1, newest=True)
        target = max([float(record.get("time_s") or 0.0)] + [float(e["time_s"]) for e in last])
        sim = self.simulation
        try:
            self._record_simulation({**record, "time_s": target})
            with sim.lock:
                sim.speed = record.get("speed")
                sim.state = "running" if record.get("state") == "running" else "paused"
                if record.get("disruptions"):
                    sim.restore_disruptions(record["disruptions"])
            sim.set_time(target)  # running: it goes on from there at once
        except (ServiceError, LookupError) as exc:
            log.warning("the previous simulation cannot be resumed: %s", exc)
            with sim.lock:
                sim.state, sim.speed = "idle", None

    # -- events ---------------------------------------------------------------------------------

    def events(
        self, *, after: int = 0, limit: int = 200, holon: str | None = None
    ) -> list[dict[str, Any]]:
        holon_iri = None
        if holon is not None:
            holon_iri = self._find_holon(holon)["holon"]
        return self._events(after=after, limit=limit, holon=holon_iri)

    def _events(
        self, *, after: int, limit: int, holon: str | None = None, newest: bool = False
    ) -> list[dict[str, Any]]:
        from lmas_kg.holons.transitions import state_name

        filters = f"FILTER(?seq > {int(after)})"
        if holon is not None:
            filters += f" FILTER(?holon = <{holon}>)"
        order = "DESC(?seq)" if newest else "?seq"
        rows = self.store.select(
            f"""SELECT ?seq ?holon ?id ?from ?to ?t ?cause WHERE {{
              GRAPH <{ns.EXECUTION_GRAPH}> {{
                ?e a hol:StateTransitionEvent ; hol:sequenceNumber ?seq ; hol:ofHolon ?holon ;
                   hol:toState ?to ; hol:atTimeS ?t .
                OPTIONAL {{ ?e hol:fromState ?from }} OPTIONAL {{ ?e hol:cause ?cause }}
                OPTIONAL {{ ?holon dcterms:identifier ?id }}
                {filters}
              }} }} ORDER BY {order} LIMIT {max(1, min(int(limit), 10000))}"""
        )
        out = []
        for r in rows:
            out.append(
                {
                    "sequence": int(r["seq"].value),
                    "time_s": float(r["t"].value),
                    "holon": None if r["id"] is None else r["id"].value,
                    "from": None if r["from"] is None else state_name(r["from"].value),
                    "to": state_name(r["to"].value),
                    "cause": None if r["cause"] is None else r["cause"].value,
                }
            )
        return out

    # -- capabilities ---------------------------------------------------------------------------

    @staticmethod
    def disruptions_available() -> bool:
        return importlib.util.find_spec("lmas_kg.disruption") is not None

    # -- recovery -------------------------------------------------------------------------------

    def _read_record(self, subject: str) -> dict[str, Any] | None:
        quads = list(self.store.quads(SERVICE_GRAPH))
        for q in quads:
            if q.subject.value == subject and q.predicate == _RECORD:
                return json.loads(q.object.value)
        return None

    def _recover(self) -> None:
        """Jobs from the service graph; a job a previous process left unfinished is queued."""
        for q in self.store.quads(SERVICE_GRAPH):
            if q.predicate != _RECORD or "/job/" not in q.subject.value:
                continue
            job = Job.from_json(json.loads(q.object.value))
            if job.orders and not job.assemblies and job.fingerprint:
                # the process died between storing the orders (with this record) and
                # recording the assemblies they created: read those from the graph
                job.assemblies = self._assemblies_of(job.orders)
            if job.status in ("queued", "running"):
                job.notes.append(f"{_now()}: interrupted by a restart; planned again")
                job.status, job.progress = "queued", None
                self._queue.put(job.id)
            self._jobs[job.id] = job
            if job.idempotency_key:
                self._by_key[job.idempotency_key] = job.id

    def _assemblies_of(self, order_ids: list[str]) -> list[str]:
        wanted = set(order_ids)
        rows = self.store.select(
            f"""SELECT ?order ?assembly WHERE {{ GRAPH <{ns.KNOWLEDGE_GRAPH}> {{
              ?a a flermo:Assembly ; flermo:forOrder ?o ; dcterms:identifier ?assembly .
              ?o dcterms:identifier ?order }} }}"""
        )
        found = [r["assembly"].value for r in rows if r["order"].value in wanted]
        return sorted(found, key=lambda a: (len(a), a))


def knowledge_summary(case: Case) -> dict[str, Any]:
    return {
        "case": case.name,
        "shop_floor": case.shop_floor.id,
        "part_types": len(case.part_types),
        "assembly_types": [a.id for a in case.assembly_types],
        "equipment_types": len(case.equipment_types),
        "station_types": len(case.station_types),
        "equipment_units": len(case.equipment),
        "orders": [o.id for o in case.orders.orders],
        "assemblies": len(case.assemblies()),
    }
