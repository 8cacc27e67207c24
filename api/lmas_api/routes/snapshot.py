"""The HMS holon's system snapshot: every holon's state and data (R48)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from lmas_api.deps import ServiceDep
from lmas_api.schemas import Snapshot

router = APIRouter(prefix="/snapshot", tags=["snapshot"])


@router.get("", response_model=Snapshot)
def get_snapshot(service: ServiceDep) -> dict[str, Any]:
    """Every holon at one simulated instant, with the simulation's status."""
    return service.snapshot()
