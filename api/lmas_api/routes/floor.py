"""The shop-floor map: its model (`GET /floor`) and the script that draws it (`GET /floor.js`,
`window.FloorMap`); docs/execution.md, "The floor map"."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response

from lmas_api.caching import NOT_MODIFIED, versioned_json
from lmas_api.deps import ServiceDep
from lmas_api.schemas import PROBLEMS
from lmas_kg.reporting.floor_page import floor_script

router = APIRouter(tags=["floor"], responses=PROBLEMS)


@router.get("/floor", response_model=dict[str, Any], responses=NOT_MODIFIED)
def floor(request: Request, service: ServiceDep) -> Response:
    """Where every station, unit, transporter and sub-assembly is over time: the execution
    in force so far (its executed times; what is under way ends as the plan in force says),
    or the initial positions when nothing is executed; `ETag` of the version, `304` for
    `If-None-Match` of it."""
    return versioned_json(request, service.live_version(), service.floor, model=dict[str, Any])


@router.get("/floor.js", include_in_schema=False)
def floor_js() -> Response:
    """The map's script (plain JavaScript, no library)."""
    return Response(
        floor_script(),
        media_type="text/javascript; charset=utf-8",
        headers={"Cache-Control": "no-cache"},
    )
