"""Disruptions (UC2): inject a failure of an equipment unit into the running execution; the
switch mechanism holon handles it (LOCAL_FIX, REORGANIZATION or AUTO)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response

from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS, DisruptionOut, DisruptionRequest

router = APIRouter(prefix="/disruptions", tags=["disruptions"], responses=PROBLEMS)


@router.get("", response_model=list[DisruptionOut])
def list_disruptions(service: ServiceDep) -> list[dict[str, Any]]:
    """Every failure injected into the current execution, with how it was handled."""
    return service.disruptions()


@router.post("", response_model=DisruptionOut, status_code=202)
def inject(
    body: DisruptionRequest, service: ServiceDep, _auth: AuthDep, response: Response
) -> dict[str, Any]:
    """Fail an equipment unit now, at a simulated time, or at the end of an operation. The
    answer is the disruption's record: handled at once when the simulation is paused and
    the failure due, otherwise as the simulation gets there (see GET /disruptions/{id})."""
    record = service.inject_disruption(body.unit, body.at, body.strategy)
    response.headers["Location"] = f"/disruptions/{record['id']}"
    return record


@router.get("/{disruption_id}", response_model=DisruptionOut)
def get_disruption(disruption_id: int, service: ServiceDep) -> dict[str, Any]:
    """One injected failure and how it was handled."""
    return service.disruption(disruption_id)
