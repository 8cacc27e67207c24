"""Errors as problem details (RFC 9457), every violation listed (file, location, rule,
message), and the request size limit."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from lmas_kg.knowledge.violations import InvalidInput
from lmas_kg.service import Conflict, NotFound, ServiceError
from lmas_kg.sparql_endpoint import ProtocolError

PROBLEM = "application/problem+json"
TYPE_BASE = "https://w3id.org/lmas-kg/problems/"

_TITLES = {
    400: "Bad request",
    401: "Unauthorised",
    403: "Forbidden",
    404: "Not found",
    405: "Method not allowed",
    406: "Not acceptable",
    409: "Conflict",
    413: "Request too large",
    415: "Unsupported media type",
    422: "The input was rejected",
    503: "Service unavailable",
}


def problem(
    status: int,
    rule: str,
    detail: str,
    *,
    violations: list[dict[str, str]] | None = None,
    instance: str | None = None,
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    body: dict[str, Any] = {
        "type": TYPE_BASE + rule,
        "title": _TITLES.get(status, "Error"),
        "status": status,
        "detail": detail,
    }
    if instance:
        body["instance"] = instance
    body["violations"] = violations or []
    return JSONResponse(body, status_code=status, media_type=PROBLEM, headers=headers)


def _invalid_input(request: Request, exc: InvalidInput) -> JSONResponse:
    violations = [
        {"file": v.file, "location": v.location, "rule": v.rule, "message": v.message}
        for v in exc.violations
    ]
    n = len(violations)
    return problem(
        422,
        "invalid-input",
        f"The input was rejected with {n} violation{'s' if n != 1 else ''}; nothing was stored.",
        violations=violations,
        instance=request.url.path,
    )


def _pointer(loc: tuple[Any, ...]) -> str:
    parts = [str(p).replace("~", "~0").replace("/", "~1") for p in loc[1:]]
    return "/" + "/".join(parts) if parts else "/"


def _request_invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
    violations = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        where = str(loc[0]) if loc else "request"
        violations.append(
            {
                "file": "request " + where,
                "location": _pointer(loc),
                "rule": str(err.get("type", "invalid")),
                "message": str(err.get("msg", "invalid")),
            }
        )
    return problem(
        422,
        "invalid-request",
        "The request does not have the expected form; nothing was stored.",
        violations=violations,
        instance=request.url.path,
    )


def _service_error(request: Request, exc: ServiceError) -> JSONResponse:
    status = 404 if isinstance(exc, NotFound) else 409 if isinstance(exc, Conflict) else 400
    return problem(status, exc.rule, exc.message, instance=request.url.path)


def _protocol_error(request: Request, exc: ProtocolError) -> JSONResponse:
    return problem(exc.status, exc.rule, exc.detail, instance=request.url.path,
                   headers=exc.headers)  # fmt: skip


def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    rule = {401: "unauthorised", 404: "not-found", 405: "method-not-allowed"}.get(
        exc.status_code, "http-error"
    )
    return problem(exc.status_code, rule, str(exc.detail), instance=request.url.path,
                   headers=getattr(exc, "headers", None))  # fmt: skip


def install(app: FastAPI) -> None:
    app.add_exception_handler(InvalidInput, _invalid_input)
    app.add_exception_handler(RequestValidationError, _request_invalid)
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(ProtocolError, _protocol_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)


class BodySizeLimit:
    """Refuse request bodies over `max_bytes` with 413, whether announced by
    Content-Length or streamed in chunks."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    too_big = int(value) > self.max_bytes
                except ValueError:
                    too_big = False
                if too_big:
                    await self._refuse(scope, receive, send)
                    return
        received = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise _TooLarge
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _TooLarge:
            if not started:
                await self._refuse(scope, receive, send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        response = problem(
            413,
            "request-too-large",
            f"The request body is larger than the server's limit of {self.max_bytes} bytes.",
        )
        await response(scope, receive, send)


class _TooLarge(Exception):
    pass
