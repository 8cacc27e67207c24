"""The SPARQL 1.1 Protocol endpoint (`lmas_api.sparql_protocol` speaks the protocol,
`lmas_kg.knowledge.sparql_endpoint` runs the queries)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from starlette.concurrency import run_in_threadpool

from lmas_api import sparql_protocol
from lmas_api.deps import AuthorisedDep, ServiceDep
from lmas_api.schemas import problems
from lmas_api.sparql_protocol import parse_request
from lmas_kg.service import Service

router = APIRouter(prefix="/sparql", tags=["sparql"])

_BODY = {
    "requestBody": {
        "required": False,
        "content": {
            "application/sparql-query": {"schema": {"type": "string"}},
            "application/sparql-update": {"schema": {"type": "string"}},
            "application/x-www-form-urlencoded": {
                "schema": {
                    "type": "object",
                    "properties": {"query": {"type": "string"}, "update": {"type": "string"}},
                }
            },
        },
    }
}
_RESULTS = {
    200: {
        "description": "Results (SELECT/ASK) or a graph (CONSTRUCT/DESCRIBE)",
        "content": {
            m: {}
            for m in (
                "application/sparql-results+json",
                "application/sparql-results+xml",
                "text/csv",
                "text/tab-separated-values",
                "text/turtle",
                "application/n-triples",
                "application/ld+json",
                "application/rdf+xml",
            )
        },
    },
    # 400 syntax or protocol, 401/403 an update without the token or not enabled, SERVICE
    # or LOAD refused, 406 no acceptable format, 413 body too large, 415 content type,
    # 422 result cap, 502 a federated endpoint failed (SERVICE, when enabled), 503 timeout
    # or too many queries at once
    **problems(400, 401, 403, 406, 413, 415, 422, 502, 503),
}


async def _answer(request: Request, service: Service, authorised: bool) -> Response:
    body = await request.body()
    parsed = parse_request(
        request.method,
        request.query_params.multi_items(),
        request.headers.get("content-type"),
        body,
        request.headers.get("accept"),
    )
    endpoint_url = str(request.url.replace(query=""))
    answer = await run_in_threadpool(
        sparql_protocol.answer,
        service.sparql,
        parsed,
        authorised=authorised,
        endpoint_url=endpoint_url,
    )
    return Response(answer.body, status_code=answer.status, media_type=answer.media_type,
                    headers={**answer.headers, "Vary": "Accept"})  # fmt: skip


@router.get("", responses=_RESULTS)
async def sparql_get(
    request: Request,
    service: ServiceDep,
    authorised: AuthorisedDep,
    query: Annotated[str | None, Query(description="a SPARQL query")] = None,
    default_graph_uri: Annotated[list[str] | None, Query(alias="default-graph-uri")] = None,
    named_graph_uri: Annotated[list[str] | None, Query(alias="named-graph-uri")] = None,
) -> Response:
    """Query by GET; without a query, the service description (Turtle)."""
    return await _answer(request, service, authorised)


@router.post("", responses=_RESULTS, openapi_extra=_BODY)
async def sparql_post(request: Request, service: ServiceDep, authorised: AuthorisedDep) -> Response:
    """Query or update by POST (direct or form); updates are refused unless enabled."""
    return await _answer(request, service, authorised)
