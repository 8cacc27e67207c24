"""Customer orders: validated, stored, planned as a background job (R27-R29)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Request, Response

from lmas_api.caching import NOT_MODIFIED, versioned_json
from lmas_api.deps import AuthDep, ServiceDep
from lmas_api.schemas import PROBLEMS, CustomerOrders, OrderAccepted, OrderChanged, OrderOut

router = APIRouter(prefix="/orders", tags=["orders"], responses=PROBLEMS)


@router.post("", status_code=202, response_model=OrderAccepted)
def submit_orders(
    body: CustomerOrders,
    service: ServiceDep,
    response: Response,
    _auth: AuthDep,
    idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
) -> dict[str, Any]:
    """Accept orders (a customer_order.json content) and plan them in the background."""
    job, replayed = service.submit_orders(
        body.model_dump(exclude_unset=True), idempotency_key=idempotency_key
    )
    response.headers["Location"] = f"/jobs/{job.id}"
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"
    return {
        "job": job.to_json(),
        "orders": job.orders,
        "assemblies": job.assemblies,
        "replayed": replayed,
    }


@router.get("", response_model=list[OrderOut], responses=NOT_MODIFIED)
def list_orders(request: Request, service: ServiceDep) -> Response:
    """Every order the knowledge graph holds, with its status; `ETag` of the version, `304`
    for `If-None-Match` of it."""
    return versioned_json(request, service.live_version(), service.orders, model=list[OrderOut])


@router.get("/{order_id}", response_model=OrderOut)
def get_order(order_id: str, service: ServiceDep) -> dict[str, Any]:
    """One order: its content, assemblies, planning job and status."""
    return service.order(order_id)


@router.delete("/{order_id}", response_model=OrderChanged)
def cancel_order(
    order_id: str,
    service: ServiceDep,
    _auth: AuthDep,
    x_operator: Annotated[str | None, Header(max_length=200)] = None,
) -> dict[str, Any]:
    """Cancel an order: its assemblies not begun leave the plan (re-planned live during a
    run), the begun ones finish; recorded with who (`X-Operator`, else "api") and when."""
    return service.cancel_order(order_id, who=x_operator or "api")


@router.patch("/{order_id}", response_model=OrderChanged)
def update_order(
    order_id: str,
    body: dict[str, Any],
    service: ServiceDep,
    _auth: AuthDep,
    x_operator: Annotated[str | None, Header(max_length=200)] = None,
) -> dict[str, Any]:
    """Set an order's `priority` and/or `latest_finish_s`, then re-plan (a planning job);
    recorded with who (`X-Operator`, else "api") and when."""
    return service.update_order(order_id, body, who=x_operator or "api")
