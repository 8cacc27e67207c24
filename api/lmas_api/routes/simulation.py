"""Simulation control: start, pause, reset, set the time (R41); paced or as fast as possible."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Request, Response

from lmas_api.caching import NOT_MODIFIED, versioned_json
from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS, SimulationStart, SimulationStatus, SimulationTime

router = APIRouter(prefix="/simulation", tags=["simulation"], responses=PROBLEMS)


@router.get("", response_model=SimulationStatus)
def status(service: ServiceDep) -> dict[str, Any]:
    """The simulation's state and simulated time."""
    return service.simulation_status()


@router.get("/record", response_model=dict[str, Any], responses=NOT_MODIFIED)
def record(request: Request, service: ServiceDep) -> Response:
    """The run record so far (execution.md): planned vs executed, drift; `ETag` of the
    version, `304` for `If-None-Match` of it."""
    return versioned_json(
        request, service.live_version(), service.execution_record, model=dict[str, Any]
    )


@router.post("/start", response_model=SimulationStatus)
def start(
    service: ServiceDep,
    _auth: AuthDep,
    body: Annotated[SimulationStart | None, Body()] = None,
) -> dict[str, Any]:
    """Start or resume executing the plan in force."""
    body = body or SimulationStart()
    return service.start_simulation(body.speed, paced=body.paced)


@router.post("/pause", response_model=SimulationStatus)
def pause(service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Pause the simulated clock."""
    return service.pause_simulation()


@router.post("/reset", response_model=SimulationStatus)
def reset(service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Forget the execution: the execution graph is emptied (R47)."""
    return service.reset_simulation()


@router.put("/time", response_model=SimulationStatus)
def set_time(body: SimulationTime, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
    """Jump to a simulated time (forward runs up to it; backward replays from the start)."""
    return service.set_simulation_time(body.time_s)
