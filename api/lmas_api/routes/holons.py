"""Holons: get_status, and the order holons' pause, unpause and replan services (R35)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS, HolonOut

router = APIRouter(prefix="/holons", tags=["holons"], responses=PROBLEMS)


@router.get("", response_model=list[HolonOut])
def list_holons(service: ServiceDep, kind: str | None = None) -> list[dict[str, Any]]:
    """Every holon (optionally of one kind, e.g. OrderHolon, StationHolon)."""
    return service.holons(kind)


@router.get("/{holon_id}", response_model=HolonOut)
def get_holon(holon_id: str, service: ServiceDep) -> dict[str, Any]:
    """One holon's status and its latest transitions."""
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
