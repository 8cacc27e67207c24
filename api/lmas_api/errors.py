"""Errors as problem details (RFC 9457), every violation listed (file, location, rule,
message); the request size limit and the JSON body guard (UTF-8, nesting depth, no
NaN/Infinity) in front of the app."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from typing import Any, TypeVar

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from lmas_api.sparql_protocol import ProtocolError
from lmas_kg.knowledge.violations import InvalidInput
from lmas_kg.service import Conflict, NotFound, ServiceError

E = TypeVar("E", bound=Exception)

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
    500: "Internal error",
    502: "Bad gateway",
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
    fields: dict[str, Any] | None = None,
) -> JSONResponse:
    body: dict[str, Any] = {
        "type": TYPE_BASE + rule,
        "title": _TITLES.get(status, "Error"),
        "status": status,
        "detail": detail,
        **(fields or {}),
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
    return problem(status, exc.rule, exc.message, instance=request.url.path, fields=exc.fields)


def _protocol_error(request: Request, exc: ProtocolError) -> JSONResponse:
    return problem(exc.status, exc.rule, exc.detail, instance=request.url.path,
                   headers=exc.headers)  # fmt: skip


_HTTP_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}


def _allowed_methods(request: Request) -> str:
    """Every method the API documents for the request's path (the router's own 405 names
    only those of the first route whose path matched)."""
    table = getattr(request.app.state, "allow_table", None)
    if table is None:
        table = []
        for path, operations in request.app.openapi().get("paths", {}).items():
            pattern = re.sub(r"\\\{[^}]*\\\}", "[^/]+", re.escape(path))
            methods = {m.upper() for m in operations if m in _HTTP_METHODS}
            table.append((re.compile(f"^{pattern}$"), methods))
        request.app.state.allow_table = table
    path = request.scope.get("path", "")
    return ", ".join(sorted(set().union(*(m for r, m in table if r.match(path)))))


def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    rule = {401: "unauthorised", 404: "not-found", 405: "method-not-allowed"}.get(
        exc.status_code, "http-error"
    )
    headers = dict(getattr(exc, "headers", None) or {})
    violations = None
    if exc.status_code == 405:
        headers["Allow"] = _allowed_methods(request) or headers.get("Allow", "")
    if exc.status_code == 400 and "parsing the body" in str(exc.detail):
        rule = "body-unreadable"
        message = "The body could not be read as the content type it names."
        violations = [{"file": "request body", "location": "/", "rule": rule, "message": message}]
    return problem(exc.status_code, rule, str(exc.detail), instance=request.url.path,
                   headers=headers or None, violations=violations)  # fmt: skip


def install(app: FastAPI) -> None:
    _handle(app, InvalidInput, _invalid_input)
    _handle(app, RequestValidationError, _request_invalid)
    _handle(app, ServiceError, _service_error)
    _handle(app, ProtocolError, _protocol_error)
    _handle(app, StarletteHTTPException, _http_error)


def _handle(app: FastAPI, kind: type[E], handler: Callable[[Request, E], JSONResponse]) -> None:
    """Answer exceptions of `kind` with `handler` (typed for `kind`: Starlette's handlers
    take any exception)."""

    def handle(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, kind)  # Starlette calls it for `kind` only
        return handler(request, exc)

    app.add_exception_handler(kind, handle)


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


# -- the JSON body guard ---------------------------------------------------------------------

_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_NOT_A_NUMBER = re.compile(r"(?<![\w.])(?:NaN|-?Infinity)(?![\w.])")
_EMPTY_PAIR = re.compile(rb"\[\]|\{\}")
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


def json_body_violations(body: bytes, max_depth: int) -> list[dict[str, str]]:
    """What makes a JSON request body unacceptable before it is even parsed: not UTF-8,
    nested deeper than `max_depth` (a parser's or a serialiser's recursion would blow up on
    it, now or when the stored content is read back), or NaN/Infinity, which are not JSON.
    Syntax errors are left to the parser, which says where they are."""

    def violation(rule: str, message: str) -> list[dict[str, str]]:
        return [{"file": "request body", "location": "/", "rule": rule, "message": message}]

    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        return violation("utf-8", f"The body is not UTF-8 (byte {exc.start} is not).")
    bare = _STRING.sub('""', text)  # strings can hold anything
    if _NOT_A_NUMBER.search(bare):
        return violation("json-number", "NaN and Infinity are not JSON numbers.")
    if bare.count("[") + bare.count("{") <= max_depth:
        return []
    brackets = bare.encode("utf-8").translate(None, _NOT_BRACKETS)
    for _ in range(max_depth):  # each round empties the innermost level of every nest
        brackets = _EMPTY_PAIR.sub(b"", brackets)
        if not brackets:
            return []
    try:  # something is left: too deep, or not JSON at all (then the parser says where)
        json.loads(text)
    except RecursionError:
        pass
    except ValueError:
        return []
    return violation("json-depth", f"The body nests deeper than {max_depth} levels.")


class JsonBodyGuard:
    """Check a JSON request body (`json_body_violations`) before the app parses it: 422
    with the violation, nothing read further. The body is replayed to the app unchanged."""

    def __init__(self, app: ASGIApp, max_depth: int = 64) -> None:
        self.app = app
        self.max_depth = max_depth

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        content_type = b""
        for name, value in scope.get("headers", ()):
            if name == b"content-type":
                content_type = value.split(b";", 1)[0].strip().lower()
        if not (content_type == b"application/json" or content_type.endswith(b"+json")):
            await self.app(scope, receive, send)
            return
        chunks: list[bytes] = []
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                await self.app(scope, _replay([message], receive), send)
                return
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        violations = json_body_violations(body, self.max_depth) if body else []
        if violations:
            response = problem(
                422,
                "invalid-request",
                "The request body is not acceptable JSON; nothing was stored.",
                violations=violations,
                instance=scope.get("path"),
            )
            await response(scope, receive, send)
            return
        replayed = {"type": "http.request", "body": body, "more_body": False}
        await self.app(scope, _replay([replayed], receive), send)


def _replay(messages: list[Message], receive: Receive) -> Receive:
    pending = list(messages)

    async def replay() -> Message:
        if pending:
            return pending.pop(0)
        return await receive()

    return replay
