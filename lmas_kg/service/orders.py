"""Customer orders (R27-R29): accepted with their planning job in one transaction, planned
in the background; the jobs a previous process left, found again on a restart."""

from __future__ import annotations

import hashlib
import json
import secrets
import threading
import time
from typing import Any

from lmas_kg.knowledge import loading
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.errors import Conflict, NotFound
from lmas_kg.service.jobs import Job, JobRegistry, job_update, timestamp
from lmas_kg.service.live_replan import check_live_mode
from lmas_kg.service.planning_queue import PlanningQueue
from lmas_kg.service.queries import render
from lmas_kg.service.records import job_records
from lmas_kg.service.system_knowledge import SystemKnowledge


class Orders:
    def __init__(
        self,
        store: KnowledgeStore,
        jobs: JobRegistry,
        planner: PlanningQueue,
        knowledge: SystemKnowledge,
        changes: threading.Lock,
    ) -> None:
        self._store = store
        self._jobs = jobs
        self._planner = planner
        self._knowledge = knowledge
        self._changes = changes

    def submit(self, content: Any, *, idempotency_key: str | None = None) -> tuple[Job, bool]:
        """Validate and store the orders of a customer_order.json content and queue a
        planning job for them; (job, replayed). With an idempotency key, a repeated request
        returns the first one's job and stores nothing again."""
        check_live_mode(content)
        fingerprint = hashlib.sha256(
            json.dumps(content, sort_keys=True, ensure_ascii=False).encode()
        ).hexdigest()
        with self._changes:
            if idempotency_key is not None:
                first = self._jobs.with_key(idempotency_key)
                if first is not None:
                    if first.fingerprint != fingerprint:
                        raise Conflict(
                            "idempotency-key-reused",
                            "This Idempotency-Key was used for a different request.",
                        )
                    return first, True
            job = Job(
                id=secrets.token_hex(8),
                orders=_order_ids(content),
                idempotency_key=idempotency_key,
                fingerprint=fingerprint,
            )
            # the orders and their job's record in one transaction: a restarted service
            # finds every accepted order with its job. `write_lock` is held until the unit
            # is applied: what submit_orders reads (the stored orders, the next numbers)
            # cannot change before its writes land.
            with self._store.write_lock, self._store.transaction() as unit:
                created = loading.submit_orders(unit, content)
                job.assemblies = [a.id for a in created]
                unit.update(job_update(job))
            self._accept(job)
            return job, False

    def prepare(self) -> None:
        """Ready the check of an order for the case stored (a restart's first order is
        then answered as fast as the next ones)."""
        loading.prepare_orders(self._store)

    def plan_now(self, mode: str | None = None) -> Job:
        """Queue a planning job for the orders the knowledge graph holds (R29); `mode`: the
        live mode it needs (default the orders')."""
        case = self._knowledge.case()
        with self._changes:
            orders = [o.id for o in case.orders.orders]
            job = Job(id=secrets.token_hex(8), orders=orders, mode=mode)
            self._jobs.save([job])
            self._accept(job)
            return job

    def job(self, job_id: str) -> Job:
        job = self._jobs.get(job_id)
        if job is None:
            raise NotFound("job", f"There is no job {job_id!r}.")
        return job

    def jobs(self) -> list[Job]:
        return self._jobs.all()

    def wait_for_job(self, job_id: str, timeout_s: float) -> Job:
        deadline = time.monotonic() + timeout_s
        job = self.job(job_id)
        while job.pending and time.monotonic() < deadline:
            time.sleep(0.05)
        return job

    def recover(self) -> None:
        """The jobs of the service graph; a job a previous process left unfinished is
        queued again."""
        for record in job_records(self._store):
            job = Job.from_json(record)
            if job.orders and not job.assemblies and job.fingerprint:
                # an older version recorded the assemblies in a second write: the process
                # died between the two; read them from the graph
                job.assemblies = self._assemblies_of(job.orders)
            if job.pending:
                job.notes.append(f"{timestamp()}: interrupted by a restart; planned again")
                job.status, job.progress = "queued", None
                self._planner.put(job.id)
            self._jobs.add(job)

    def _accept(self, job: Job) -> None:
        self._jobs.add(job)
        self._planner.put(job.id)

    def _assemblies_of(self, order_ids: list[str]) -> list[str]:
        wanted = set(order_ids)
        found = []
        for row in self._store.select(render("order_assemblies")):
            order, assembly = row["order"], row["assembly"]
            if order is not None and assembly is not None and order.value in wanted:
                found.append(assembly.value)
        return sorted(found, key=lambda a: (len(a), a))


def _order_ids(content: Any) -> list[str]:
    """The ids of the orders of a customer_order.json content, as far as it has any."""
    if not (isinstance(content, dict) and isinstance(content.get("orders"), list)):
        return []
    ids = [o.get("id") for o in content["orders"] if isinstance(o, dict)]
    return [i for i in ids if isinstance(i, str)]
