"""The planning history of the plan in force (R30-R32)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from lmas_api.deps import ServiceDep
from lmas_api.schemas import PROBLEMS, PlanningHistory

router = APIRouter(prefix="/planning", tags=["jobs"], responses=PROBLEMS)


@router.get("/history", response_model=PlanningHistory)
def get_planning_history(service: ServiceDep) -> dict[str, Any]:
    """The history of the planning job whose plan is in force; 404 when none is."""
    return service.planning_history()
