"""What a push stream (`GET /events/stream`) sends one viewer, as a cursor over the live
state: the simulation's status on connect, then every state transition after the viewer's
last, and the status again whenever it changes (state, speed, or a new run: reset, or a
replay to an earlier time).

`changed` is cheap (attribute reads, no lock), for a stream to ask it often; `poll` reads the
store and is run in a worker thread. Every transition carries `committed_at`, the wall time
(`time.time()`) its write was applied to the store, so that a viewer on the same machine
sees how long the push took.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.live_cache import LiveCache
from lmas_kg.service.live_simulation import Simulation
from lmas_kg.service.views import MAX_EVENTS, Views

if TYPE_CHECKING:
    from lmas_kg.holons.transitions import TransitionWriter


@dataclass(frozen=True)
class FeedItem:
    """One event of the stream: `kind` is "status" or "transition"; `ident` the
    transition's sequence number (the event id a viewer resumes after), None for a status."""

    kind: str
    data: dict[str, Any]
    ident: int | None = None


class LiveFeed:
    """One viewer's cursor: what it has been sent so far."""

    def __init__(
        self,
        store: KnowledgeStore,
        simulation: Simulation,
        views: Views,
        live: LiveCache,
        after: int = 0,
    ) -> None:
        self._store = store
        self._simulation = simulation
        self._views = views
        self._live = live
        self._after = after
        self._token: str | None = None  # the live version last polled; None: not yet
        self._status: tuple[Any, ...] | None = None
        self._writer = self._current_writer()

    def changed(self) -> bool:
        """Whether the live state has moved since the last `poll` (always before the first)."""
        return self._token != self._live.version().token()

    def poll(self) -> list[FeedItem]:
        """What is new since the last poll, in the order to send it: on the first poll the
        status, then the transitions after the viewer's; afterwards the new transitions and
        the status when it changed (first, when a new run began: the viewer's transitions
        are then gone and it should read its views again)."""
        self._token = self._live.version().token()
        first = self._status is None
        writer = self._current_writer()
        new_run = writer is not self._writer
        self._writer = writer
        count = 0 if writer is None else writer.count
        if first or new_run:
            # a viewer that saw more than this run holds has seen another run
            self._after = min(self._after, count)
        items: list[FeedItem] = []
        status = self._status_event()
        key = (status.data["state"], status.data["speed"], status.data["error"])
        status_changed = new_run or key != self._status
        self._status = key
        if status_changed and (first or new_run):
            items.append(status)
        items += self._transitions(writer)
        if status_changed and not (first or new_run):
            items.append(status)
        return items

    def _current_writer(self) -> TransitionWriter | None:
        ex = self._simulation.execution
        return None if ex is None else ex.system.writer

    def _status_event(self) -> FeedItem:
        data = {
            **self._simulation.status(),
            "version": self._live.version().token(),
            "committed_at": self._store.changed_at,
        }
        return FeedItem("status", data)

    def _transitions(self, writer: TransitionWriter | None) -> list[FeedItem]:
        """Every transition after the last one sent, oldest first, with its commit time (the
        store's last change time when it was not written by this process's run, e.g. one
        replayed before a restart)."""
        items: list[FeedItem] = []
        while True:
            batch = self._views.events(after=self._after, limit=MAX_EVENTS)
            read_at = self._store.changed_at  # after the read: at or after every commit seen
            committed = {} if writer is None else writer.committed_at
            for event in batch:
                seq = int(event["sequence"])
                data = {**event, "committed_at": committed.get(seq, read_at)}
                items.append(FeedItem("transition", data, seq))
                self._after = seq
            if len(batch) < MAX_EVENTS:
                return items
