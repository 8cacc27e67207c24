"""Holons: get_status, and the operator services (R35, R37; thesis figures 36 and 45) of
order holons (pause, unpause, replan, update_schedule), station holons (pause, unpause,
resetup, replan, update_schedule) and equipment holons (abort)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Request, Response

from lmas_api.caching import NOT_MODIFIED, versioned_json
from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS, HolonCommandTable, HolonDetail, HolonOut

router = APIRouter(prefix="/holons", tags=["holons"], responses=PROBLEMS)


@router.get("", response_model=list[HolonOut], responses=NOT_MODIFIED)
def list_holons(request: Request, service: ServiceDep, kind: str | None = None) -> Response:
    """Every holon (optionally of one kind, e.g. OrderHolon, StationHolon); `ETag` of the
    version, `304` for `If-None-Match` of it."""
    return versioned_json(
        request, service.live_version(), lambda: service.holons(kind), model=list[HolonOut]
    )


@router.get("/commands", response_model=HolonCommandTable)
def command_table(service: ServiceDep) -> dict[str, dict[str, list[str]]]:
    """Holon class -> state -> the operator commands that state allows (the state model's
    guard; a holon's own `commands` in `GET /holons/{id}` are exactly those it accepts
    now, e.g. a station's unpause only after the operator's pause)."""
    return service.holon_command_table()


@router.get("/{holon_id}", response_model=HolonDetail)
def get_holon(holon_id: str, service: ServiceDep) -> dict[str, Any]:
    """One holon's status, its latest transitions, its whole history, its planned
    activities and the commands it accepts now."""
    return service.holon(holon_id)


#: every operator service some holon kind has, with what it does (one route each)
COMMANDS = {
    "pause": "Order holon: its running operations are suspended (station PAUSED), nothing "
    "new starts. Station holon: its running operation is suspended, nothing new starts.",
    "unpause": "Order or station holon: the reverse of pause (a station only after the "
    "operator's pause).",
    "resetup": "Station holon, in the operator's IN_REPLAN: it sets up again (IN_SETUP, its "
    "setup time), then IDLE.",
    "replan": "Order holon: IN_REPLAN, running operations finish, nothing new starts. "
    "Station holon, IDLE: IN_REPLAN, nothing new starts on it.",
    "update_schedule": "Order holon IN_REPLAN: PLANNED again. Station holon in the "
    "operator's IN_REPLAN: IDLE again. The holons read their part of the plan in force from "
    "the plan graph, so nothing is re-sent.",
    "abort": "Equipment holon IN_MOTION, SETUP or IN_PROCESS: a failure of the unit now, "
    "handled by the disruption layer with the default strategy (AUTO).",
}


def _command_route(name: str, doc: str) -> Callable[..., dict[str, Any]]:
    def command(holon_id: str, service: ServiceDep, _auth: AuthDep) -> dict[str, Any]:
        return service.holon_command(holon_id, name)

    command.__name__ = name
    command.__doc__ = (
        doc + " One guarded transition of the holon's state model: `409` "
        "`illegal-transition` when its state does not allow it now (with `state` and "
        "`allowed`), `409` `holon-command` when its kind has no such service."
    )
    return command


for _name, _doc in COMMANDS.items():
    router.post(f"/{{holon_id}}/{_name}", response_model=HolonOut)(_command_route(_name, _doc))
