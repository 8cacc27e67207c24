"""Planning jobs with live progress: elapsed, incumbent, bound, gap (R33)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response

from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS, JobOut, PlanningHistory

router = APIRouter(prefix="/jobs", tags=["jobs"], responses=PROBLEMS)


@router.get("", response_model=list[JobOut])
def list_jobs(service: ServiceDep) -> list[dict[str, Any]]:
    """Every planning job, oldest first."""
    return [job.to_json() for job in service.jobs()]


@router.post("", status_code=202, response_model=JobOut)
def plan_now(service: ServiceDep, response: Response, _auth: AuthDep) -> dict[str, Any]:
    """Plan the orders the knowledge graph holds now (a background job)."""
    job = service.plan_now()
    response.headers["Location"] = f"/jobs/{job.id}"
    return job.to_json()


@router.get("/{job_id}", response_model=JobOut)
def get_job(job_id: str, service: ServiceDep) -> dict[str, Any]:
    """A job's status, live progress and result."""
    return service.job(job_id).to_json()


@router.get("/{job_id}/history", response_model=PlanningHistory)
def get_job_history(job_id: str, service: ServiceDep) -> dict[str, Any]:
    """A job's planning history: input, model figures, solution and progress curve."""
    return service.job_history(job_id)
