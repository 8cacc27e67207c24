"""Planning jobs: what a job was made for, its status, live progress and result, and the
jobs of a process by id and by idempotency key, each recorded in the service graph."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.records import record_update


def timestamp() -> str:
    """Now, in ISO 8601 UTC to the millisecond (a job's times and notes)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass
class Job:
    """A planning job: the orders it was created for, its status and live progress."""

    id: str
    orders: list[str]
    assemblies: list[str] = field(default_factory=list)
    status: str = "queued"  # queued | running | done | failed | superseded
    created_at: str = field(default_factory=timestamp)
    started_at: str | None = None
    finished_at: str | None = None
    progress: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    error: str | None = None
    notes: list[str] = field(default_factory=list)
    idempotency_key: str | None = None
    fingerprint: str | None = None
    #: what it planned, the model, the solution and the progress curve (planning_history.py)
    history: dict[str, Any] | None = None
    #: the live mode it needs whatever the orders ask (`replan` for a changed factory or
    #: priority: `insert` and `append` keep the running plan as it is)
    mode: str | None = None

    @property
    def iri(self) -> str:
        return ns.instance_iri("job", self.id)

    @property
    def pending(self) -> bool:
        """Whether the job is still to be planned (queued, or interrupted while running)."""
        return self.status in ("queued", "running")

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> Job:
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in obj.items() if k in known})


def job_update(job: Job) -> str:
    """The SPARQL update recording `job` as it is now."""
    return record_update(job.iri, job.to_json(), "PlanningJob")


class JobRegistry:
    """The planning jobs of this process, by id and by idempotency key."""

    def __init__(self, store: KnowledgeStore) -> None:
        self._store = store
        self._by_id: dict[str, Job] = {}
        self._by_key: dict[str, str] = {}

    def add(self, job: Job) -> None:
        self._by_id[job.id] = job
        if job.idempotency_key is not None:
            self._by_key[job.idempotency_key] = job.id

    def get(self, job_id: str) -> Job | None:
        return self._by_id.get(job_id)

    def with_key(self, idempotency_key: str) -> Job | None:
        """The job of the request that came with `idempotency_key` first."""
        job_id = self._by_key.get(idempotency_key)
        return None if job_id is None else self._by_id[job_id]

    def all(self) -> list[Job]:
        """Every job, oldest first."""
        return sorted(self._by_id.values(), key=lambda j: j.created_at)

    def latest_for(self, order_id: str) -> Job | None:
        """The newest job made for order `order_id`."""
        jobs = [j for j in self._by_id.values() if order_id in j.orders]
        return max(jobs, key=lambda j: j.created_at, default=None)

    def save(self, jobs: Iterable[Job]) -> None:
        """Record `jobs` as they are now, in one transaction."""
        self._store.update(" ;\n".join(job_update(j) for j in jobs))
