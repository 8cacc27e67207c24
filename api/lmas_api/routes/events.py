"""The history: every state transition the holons wrote to the execution graph."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query

from lmas_api.deps import ServiceDep
from lmas_api.schemas import PROBLEMS, EventOut

router = APIRouter(prefix="/events", tags=["events"], responses=PROBLEMS)


@router.get("", response_model=list[EventOut], response_model_by_alias=True)
def list_events(
    service: ServiceDep,
    after: Annotated[int, Query(ge=0, description="only events after this sequence number")] = 0,
    limit: Annotated[int, Query(ge=1, le=10000)] = 200,
    holon: Annotated[str | None, Query(description="a holon id, e.g. OH-ORDER_1")] = None,
) -> list[dict[str, Any]]:
    """Transitions in order: holon, from, to, simulated time, cause."""
    return service.events(after=after, limit=limit, holon=holon)
