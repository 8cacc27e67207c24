"""Holons: get_status, and the order holons' pause, unpause and replan services (R35)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response

from lmas_api.caching import NOT_MODIFIED, versioned_json
from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS, HolonDetail, HolonOut

router = APIRouter(prefix="/holons", tags=["holons"], responses=PROBLEMS)


@router.get("", response_model=list[HolonOut], responses=NOT_MODIFIED)
def list_holons(request: Request, service: ServiceDep, kind: str | None = None) -> Response:
    """Every holon (optionally of one kind, e.g. OrderHolon, StationHolon); `ETag` of the
    version, `304` for `If-None-Match` of it."""
    return versioned_json(
        request, service.live_version(), lambda: service.holons(kind), model=list[HolonOut]
    )


@router.get("/{holon_id}", response_model=HolonDetail)
def get_holon(holon_id: str, service: ServiceDep) -> dict[str, Any]:
    """One holon's status, its latest transitions, its whole history, its planned
    activities and the commands its state allows."""
    return service.holon(holon_id)


@router.post("/{holon_id}/pause", response_model=HolonOut)
def pause(holon_id: str, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Pause an order holon: its running operations are suspended, nothing new starts."""
    return service.holon_command(holon_id, "pause")


@router.post("/{holon_id}/unpause", response_model=HolonOut)
def unpause(holon_id: str, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Resume a paused order holon."""
    return service.holon_command(holon_id, "unpause")


@router.post("/{holon_id}/replan", response_model=HolonOut)
def replan(holon_id: str, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Put an order holon in IN_REPLAN: running operations finish, nothing new starts."""
    return service.holon_command(holon_id, "replan")
