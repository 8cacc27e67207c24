"""The planning job queue (R29, R33): one worker thread plans the queued jobs through the
scheduler holon's entry point (`planning.scheduler.plan`), with live progress, and puts the
plan in force. While an execution runs, the jobs are planned live from its state and the
plan put in force inside it (`live_replan.py`); otherwise from scratch, and the execution of
the old plan goes."""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from typing import Any

from lmas_kg.knowledge import loading
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.progress import Progress
from lmas_kg.service import heap
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.equipment_changes import initial_state
from lmas_kg.service.jobs import Job, JobRegistry, timestamp
from lmas_kg.service.live_replan import (
    LiveOutcome,
    LiveReplanner,
    live_mode,
    stability_weight,
)
from lmas_kg.service.planning_history import PlanningRecord, solution
from lmas_kg.service.plans import Plans
from lmas_kg.service.system_knowledge import SystemKnowledge

log = logging.getLogger(__name__)
BURST_QUIET_S = 0.25  # a job queued within this of the last one joins its batch...
BURST_MAX_S = 1.5  # ...for at most this long after the first (the latency it costs)


class PlanningQueue:
    def __init__(
        self,
        store: KnowledgeStore,
        config: ServiceConfig,
        jobs: JobRegistry,
        knowledge: SystemKnowledge,
        plans: Plans,
        live: LiveReplanner | None = None,
    ) -> None:
        self._store = store
        self._config = config
        self._jobs = jobs
        self._knowledge = knowledge
        self._plans = plans
        self._live = live
        self._queue: queue.Queue[str | None] = queue.Queue()  # job ids; None: stop
        self._worker: threading.Thread | None = None
        self._planning = threading.Lock()  # held while a batch is planned (`exclusive`)
        self._settled = False  # the heap, after the first plan (heap.settle)

    def exclusive(self) -> threading.Lock:
        """Held, no batch is being planned: an order change waits for the one planning
        (whose plan it must see) and keeps the next from reading the case meanwhile."""
        return self._planning

    def put(self, job_id: str) -> None:
        """Queue job `job_id` (planned once the worker runs)."""
        self._queue.put(job_id)

    def start(self) -> None:
        if self._worker is None:
            self._worker = threading.Thread(target=self._work, name="lmas-planner", daemon=True)
            self._worker.start()

    def stop(self) -> None:
        """Stop the worker after the job it is planning; what is still queued is planned
        after a restart (the jobs' records say so)."""
        if self._worker is not None:
            self._queue.put(None)
            self._worker.join(timeout=self._config.plan_time_limit_s + 5)
            self._worker = None

    def _work(self) -> None:
        while True:
            batch = self._next_batch()
            if batch is None:
                return
            jobs = [job for job in map(self._jobs.get, batch) if job is not None and job.pending]
            if not jobs:
                continue
            try:
                with self._planning:
                    self._plan(jobs)
            except Exception as exc:  # the worker must survive a failing plan
                log.exception("planning jobs %s failed", ", ".join(j.id for j in jobs))
                finished = timestamp()
                for job in jobs:
                    job.status, job.error, job.finished_at = "failed", str(exc), finished
                with contextlib.suppress(Exception):
                    self._jobs.save(jobs)

    def _next_batch(self) -> list[str] | None:
        """The next job and every job queued until the queue has been quiet for
        `BURST_QUIET_S` (at most `BURST_MAX_S` after the first), each once, or None when
        stopping.

        They are planned by the same run: a plan covers all the orders the graph holds, so
        a burst of N orders (posted one after another) is planned once, not N times."""
        job_id = self._queue.get()
        if job_id is None:
            return None
        batch = [job_id]
        until = time.monotonic() + BURST_MAX_S
        while True:
            wait = min(BURST_QUIET_S, until - time.monotonic())
            try:
                more = self._queue.get(timeout=wait) if wait > 0 else self._queue.get_nowait()
            except queue.Empty:
                return list(dict.fromkeys(batch))
            if more is None:
                return None  # closing: what is still queued is planned after a restart
            batch.append(more)

    def _plan(self, jobs: list[Job]) -> None:
        from lmas_kg.planning.scheduler import plan

        generation = self._knowledge.generation
        started = timestamp()
        for job in jobs:
            job.status, job.started_at = "running", started
            if job is not jobs[0]:
                job.notes.append(f"planned together with job {jobs[0].id}")
        self._jobs.save(jobs)
        case = loading.read_case(self._store)
        limit = min(case.orders.optimization.time_limit_s, self._config.plan_time_limit_s)
        record = PlanningRecord(case, time_limit_s=limit, threads=self._config.plan_threads)
        for job in jobs:
            job.history = record.to_json()

        def progress(p: Progress) -> None:
            now = _progress_view(p)
            history = record.to_json() if record.progress(p) else None
            for job in jobs:
                job.progress = now
                if history is not None:
                    job.history = history

        live: LiveOutcome | None = None
        if self._live is not None:
            live = self._live.plan(
                case,
                mode=next((j.mode for j in jobs if j.mode), None)
                or live_mode(case.orders.optimization.extra, self._config.live_mode),
                time_limit_s=min(limit, self._config.live_time_limit_s),
                threads=self._config.plan_threads,
                progress=progress,
                still_current=lambda: generation == self._knowledge.generation,
                stability_weight_s=stability_weight(case.orders.optimization.extra),
            )
        if live is not None:
            schedule = live.raw
        else:
            schedule = plan(case, time_limit_s=limit, threads=self._config.plan_threads,
                            state=initial_state(self._store, case), progress=progress)  # fmt: skip
        result: dict[str, Any] = solution(schedule) | {"reasons": schedule.extra.get("reasons")}
        if live is not None:  # planned into the running execution, already in force
            result |= {"live": live.to_json(), "churn": live.churn}
            if live.plan is not None:
                result["makespan_s"] = live.plan.makespan_s
        record.finish(schedule)
        if self._config.settle_heap and not self._settled:  # before the job shows done
            heap.settle()
            self._settled = True
        history = record.to_json()
        finished = timestamp()
        note = None
        if generation != self._knowledge.generation:
            status, error = "superseded", None
            note = "a new case was loaded while planning; the plan was not stored"
        elif live is not None:
            status, error = ("done", None) if live.plan is not None else (
                "failed", f"no schedule: {schedule.status}")  # fmt: skip
        elif schedule.operations:
            self._plans.put_in_force(schedule)  # R44: the plan in force for all holons
            status, error = "done", None
        else:
            status, error = "failed", f"no schedule: {schedule.status}"
        for job in jobs:
            job.result, job.finished_at, job.history = dict(result), finished, history
            job.status, job.error = status, error
            if note:
                job.notes.append(note)
        self._jobs.save(jobs)


def _progress_view(p: Progress) -> dict[str, Any]:
    """A job's live progress as its JSON shows it."""
    return {
        "elapsed_s": round(p.elapsed_s, 3),
        "incumbent_s": p.incumbent_s,
        "bound_s": p.bound_s,
        "gap": p.gap,
        "phase": p.phase,
        "solutions": p.solutions,
        "incumbent_by": p.incumbent_by,
        "bound_by": p.bound_by,
    }
