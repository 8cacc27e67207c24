"""Versioned JSON reads: an `ETag` of the live state's version, `304 Not Modified` for a
client that has that version already, and each version's body encoded once for every client.

    @router.get("", response_model=Snapshot, responses=NOT_MODIFIED)
    def get_snapshot(request: Request, service: ServiceDep) -> Response:
        return versioned_json(request, service.live_version(), service.snapshot, model=Snapshot)

Pass the version read before the view is built: the view is then never older than the
version it is sent with (at worst newer, which costs one more full answer).
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from fastapi import Request, Response
from pydantic import TypeAdapter

#: the 304 answer, for a route's `responses=` (the OpenAPI documentation)
NOT_MODIFIED: dict[int | str, dict[str, Any]] = {
    304: {
        "description": "Not Modified: the `If-None-Match` ETag names the current version "
        "(no body; `ETag` and `Cache-Control: no-cache` as with 200)"
    }
}
MAX_BODIES = 64  # encoded bodies kept, one per path and query (the newest)


def versioned_json(
    request: Request,
    version: str,
    build: Callable[[], Any],
    *,
    model: Any = None,
) -> Response:
    """The JSON answer of a view at `version`: `304` without a body when the request's
    `If-None-Match` names it, else `build()`'s value validated and serialised as FastAPI
    does for a `response_model` (`model`, by alias; None: the value as it is), encoded once
    per (path and query, version). Both carry `ETag: "<version>"` and
    `Cache-Control: no-cache` (a browser asks again every time, with the ETag)."""
    etag = f'"{version}"'
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if _names(request.headers.get("if-none-match"), etag):
        return Response(status_code=304, headers=headers)
    key = request.url.path + ("?" + request.url.query if request.url.query else "")
    body = _bodies(request).encoded(key, version, lambda: _encode(build(), model))
    return Response(body, media_type="application/json", headers=headers)


def _names(if_none_match: str | None, etag: str) -> bool:
    """Whether an If-None-Match header names `etag` (weak comparison, RFC 9110 13.1.2)."""
    if not if_none_match:
        return False
    tags = [t.strip().removeprefix("W/") for t in if_none_match.split(",")]
    return "*" in tags or etag in tags


@functools.cache
def _adapter(model: Any) -> TypeAdapter[Any]:
    return TypeAdapter(Any if model is None else model)


def _encode(value: Any, model: Any) -> bytes:
    adapter = _adapter(model)
    return adapter.dump_json(adapter.validate_python(value), by_alias=True)


class _Bodies:
    """The newest encoded body per key, with the version it encodes; one encoder per key at
    a time, so that the clients that ask meanwhile wait for its bytes instead of encoding
    the same view again."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._entries: OrderedDict[str, _Body] = OrderedDict()

    def encoded(self, key: str, version: str, encode: Callable[[], bytes]) -> bytes:
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                entry = self._entries[key] = _Body()
                while len(self._entries) > MAX_BODIES:
                    self._entries.popitem(last=False)
            self._entries.move_to_end(key)
        return entry.at(version, encode)


class _Body:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._version: str | None = None
        self._bytes = b""

    def at(self, version: str, encode: Callable[[], bytes]) -> bytes:
        with self._lock:
            if self._version != version:
                self._bytes = encode()
                self._version = version
            return self._bytes


_MAKING = threading.Lock()


def _bodies(request: Request) -> _Bodies:
    """The app's body cache (one per app: a process may run several, as the tests do)."""
    state = request.app.state
    with _MAKING:
        bodies: _Bodies | None = getattr(state, "versioned_bodies", None)
        if bodies is None:
            bodies = state.versioned_bodies = _Bodies()
        return bodies
