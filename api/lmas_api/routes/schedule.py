"""The schedule in force (planning.md's schedule JSON); loading a saved one (R46)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body

from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS

router = APIRouter(prefix="/schedule", tags=["schedule"], responses=PROBLEMS)


@router.get("")
def get_schedule(service: ServiceDep) -> dict[str, Any]:
    """The schedule in the plan graph."""
    return service.schedule().to_json()


@router.post("/load")
def load_schedule(
    service: ServiceDep, _auth: AuthDep, schedule: Annotated[dict[str, Any], Body()]
) -> dict[str, Any]:
    """Make a saved schedule the plan in force, once it passes the validity rules."""
    return service.load_schedule(schedule).to_json()
