"""Equipment changes while the factory runs (issue 14, item 6): add a unit, take one out for
a maintenance window, return it; each recorded in the graph and re-planned live."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header

from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import (
    PROBLEMS,
    EquipmentChangeAccepted,
    EquipmentList,
    EquipmentUnitIn,
    MaintenanceRequest,
)

router = APIRouter(prefix="/equipment", tags=["equipment"], responses=PROBLEMS)

#: who asks for a change, as its record names them: the X-Operator header, else "api"
Operator = Annotated[str | None, Header(max_length=200)]


@router.get("", response_model=EquipmentList)
def list_equipment(service: ServiceDep) -> dict[str, Any]:
    """Every unit with its type, state, cell and maintenance window, and every change made."""
    return service.equipment()


@router.post("", response_model=EquipmentChangeAccepted, status_code=202)
def add_unit(
    body: EquipmentUnitIn, service: ServiceDep, _auth: AuthDep, x_operator: Operator = None
) -> dict[str, Any]:
    """Add a unit (an assembly_equipment.json entry, validated as the file is); during a
    run it is planned with live from the state (the answer names the planning job)."""
    entry = body.model_dump(exclude_unset=True)
    return service.add_equipment(entry, requested_by=x_operator or "api")


@router.post("/{unit_id}/maintenance", response_model=EquipmentChangeAccepted, status_code=202)
def start_maintenance(
    unit_id: str,
    body: MaintenanceRequest,
    service: ServiceDep,
    _auth: AuthDep,
    x_operator: Operator = None,
) -> dict[str, Any]:
    """Take a unit out for a window of simulated time (`from_s` omitted: now): it finishes
    what it is committed to, then takes no new work until `until_s`."""
    content = body.model_dump(exclude_unset=True)
    return service.start_maintenance(unit_id, content, requested_by=x_operator or "api")


@router.delete("/{unit_id}/maintenance", response_model=EquipmentChangeAccepted, status_code=202)
def end_maintenance(
    unit_id: str, service: ServiceDep, _auth: AuthDep, x_operator: Operator = None
) -> dict[str, Any]:
    """End a unit's maintenance window now: it is planned with again."""
    return service.end_maintenance(unit_id, requested_by=x_operator or "api")
