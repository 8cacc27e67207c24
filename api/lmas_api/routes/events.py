"""The history: every state transition the holons wrote to the execution graph, read as a
list or pushed as it happens (server-sent events)."""

from __future__ import annotations

from collections.abc import AsyncIterable
from typing import Annotated, Any

from anyio import to_thread
from fastapi import APIRouter, Header, Query, Request
from fastapi.sse import EventSourceResponse, ServerSentEvent

from lmas_api.deps import ServiceDep
from lmas_api.live_watch import live_watch
from lmas_api.schemas import PROBLEMS, EventOut
from lmas_api.serving import closing_signal

router = APIRouter(prefix="/events", tags=["events"], responses=PROBLEMS)
IDLE_CHECK_S = 0.5  # how often an idle stream checks that its client is still there


@router.get("", response_model=list[EventOut], response_model_by_alias=True)
def list_events(
    service: ServiceDep,
    after: Annotated[int, Query(ge=0, description="only events after this sequence number")] = 0,
    limit: Annotated[int, Query(ge=1, le=10000)] = 200,
    holon: Annotated[str | None, Query(description="a holon id, e.g. OH-ORDER_1")] = None,
) -> list[dict[str, Any]]:
    """Transitions in order: holon, from, to, simulated time, cause."""
    return service.events(after=after, limit=limit, holon=holon)


@router.get("/stream", response_class=EventSourceResponse)
async def stream_events(
    request: Request,
    service: ServiceDep,
    after: Annotated[
        int, Query(ge=0, description="send the transitions after this sequence number")
    ] = 0,
    last_event_id: Annotated[
        int | None,
        Header(
            ge=0,
            description="the last event id received (a reconnecting EventSource "
            "sends it); takes precedence over `after`",
        ),
    ] = None,
) -> AsyncIterable[ServerSentEvent]:
    """Server-sent events: `status` on connect, then every transition after `after` (or
    `Last-Event-ID`) as `transition` (id: its sequence number; data: as `GET /events`, plus
    `committed_at`), then the new transitions and a `status` whenever the live state moves.
    A comment line every 15 s keeps the connection open."""
    feed = service.live_feed(after if last_event_id is None else last_event_id)
    closing = closing_signal(request.app)
    watch = live_watch(request.app, service.live_version, closing)
    while not closing.is_set() and not await request.is_disconnected():
        change = watch.next_change()  # before the look: a change after it wakes the wait
        if feed.changed():
            for item in await to_thread.run_sync(feed.poll):
                ident = None if item.ident is None else str(item.ident)
                yield ServerSentEvent(event=item.kind, data=item.data, id=ident)
        await watch.wait(change, IDLE_CHECK_S)
