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
from typing import Any

from lmas_kg.knowledge import loading
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.progress import Progress
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.jobs import Job, JobRegistry, timestamp
from lmas_kg.service.live_replan import LiveOutcome, LiveReplanner, live_mode
from lmas_kg.service.planning_history import PlanningRecord, solution
from lmas_kg.service.plans import Plans
from lmas_kg.service.system_knowledge import SystemKnowledge

log = logging.getLogger(__name__)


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
                self._plan(jobs)
            except Exception as exc:  # the worker must survive a failing plan
                log.exception("planning jobs %s failed", ", ".join(j.id for j in jobs))
                finished = timestamp()
                for job in jobs:
                    job.status, job.error, job.finished_at = "failed", str(exc), finished
                with contextlib.suppress(Exception):
                    self._jobs.save(jobs)

    def _next_batch(self) -> list[str] | None:
        """The next job and every job queued meanwhile (each once), or None when stopping.

        They are planned by the same run: a plan covers all the orders the graph holds, so
        a burst of N orders is planned once, not N times."""
        job_id = self._queue.get()
        if job_id is None:
            return None
        batch = [job_id]
        while True:
            try:
                more = self._queue.get_nowait()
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
                mode=live_mode(case.orders.optimization.extra, self._config.live_mode),
                time_limit_s=limit,
                threads=self._config.plan_threads,
                progress=progress,
                still_current=lambda: generation == self._knowledge.generation,
            )
        if live is not None:
            schedule = live.raw
        else:
            schedule = plan(case, time_limit_s=limit, threads=self._config.plan_threads,
                            progress=progress)  # fmt: skip
        result: dict[str, Any] = solution(schedule) | {"reasons": schedule.extra.get("reasons")}
        if live is not None:  # planned into the running execution, already in force
            result |= {"live": live.to_json(), "churn": live.churn}
            if live.plan is not None:
                result["makespan_s"] = live.plan.makespan_s
        record.finish(schedule)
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
    }
