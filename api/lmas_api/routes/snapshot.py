"""The HMS holon's system snapshot: every holon's state and data (R48)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from lmas_api.caching import NOT_MODIFIED, versioned_json
from lmas_api.deps import ServiceDep
from lmas_api.schemas import Snapshot

router = APIRouter(prefix="/snapshot", tags=["snapshot"])


@router.get("", response_model=Snapshot, responses=NOT_MODIFIED)
def get_snapshot(request: Request, service: ServiceDep) -> Response:
    """Every holon at one simulated instant (the execution's last event), with the
    simulation's status; `ETag` of the version, `304` for `If-None-Match` of it."""
    return versioned_json(request, service.live_version(), service.snapshot, model=Snapshot)
