"""The live views of the service (a real Service over an in-memory store, the tiny case and
its saved schedule): each built once per version of the live state, and the push stream's
cursor sending every transition once, in order."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import pytest

from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service import Service
from support.paths import TINY_SCHEDULE
from support.server import case_files


@pytest.fixture
def service() -> Iterator[Service]:
    svc = Service(KnowledgeStore())
    svc.put_knowledge(case_files(without_orders=False))
    svc.load_schedule(json.loads(TINY_SCHEDULE.read_text(encoding="utf-8")))
    try:
        yield svc
    finally:
        svc.close()


def test_a_view_is_built_once_per_version(service: Service):
    service.set_simulation_time(20.0)
    version = service.live_version()
    snapshot = service.snapshot()
    assert service.snapshot() is snapshot and service.live_version() == version
    assert service.holons() is service.holons()
    assert service.holons("OrderHolon") is service.holons("OrderHolon")
    orders = [h for h in service.holons() if h["kind"] == "OrderHolon"]
    assert service.holons("OrderHolon") == orders and orders
    assert service.orders() is service.orders()
    assert service.execution_record() is service.execution_record()
    assert snapshot["time_s"] == snapshot["simulation"]["time_s"] == 20.0

    service.set_simulation_time(60.0)  # the execution moves on
    assert service.live_version() != version
    moved = service.snapshot()
    assert moved is not snapshot and moved["time_s"] == 60.0
    assert moved["last_event"] > snapshot["last_event"]

    version = service.live_version()
    service.store.update(  # any write to the store is a new version
        'INSERT DATA { GRAPH <https://example.org/g> { <urn:a> <urn:b> "c" } }'
    )
    assert service.live_version() != version and service.snapshot() is not moved


def test_the_feed_sends_the_status_then_each_transition_once_in_order(service: Service):
    feed = service.live_feed(0)
    assert feed.changed()
    first = feed.poll()
    assert [i.kind for i in first] == ["status"] and first[0].data["state"] == "idle"
    assert first[0].data["version"] == service.live_version()
    assert not feed.changed() and feed.poll() == []

    service.set_simulation_time(30.0)  # a new run: the status comes first
    items = feed.poll()
    assert items[0].kind == "status" and items[0].data["state"] == "paused"
    sent = [i for i in items if i.kind == "transition"]
    assert [i.ident for i in sent] == list(range(1, len(sent) + 1)) and sent

    service.set_simulation_time(80.0)  # the same run goes on: only its new transitions
    more = feed.poll()
    assert more and all(i.kind == "transition" for i in more)
    assert [i.ident for i in more] == list(range(len(sent) + 1, len(sent) + len(more) + 1))
    assert [i.data for i in sent + more] == [
        {**e, "committed_at": i.data["committed_at"]}
        for e, i in zip(service.events(limit=10000), sent + more, strict=True)
    ]
    committed = [i.data["committed_at"] for i in sent + more]
    assert committed == sorted(committed) and committed[-1] <= time.time()

    resumed = service.live_feed(len(sent)).poll()  # another viewer, resuming
    assert resumed[0].kind == "status"
    assert [i.ident for i in resumed[1:]] == [i.ident for i in more]

    service.reset_simulation()
    after_reset = feed.poll()
    assert [i.kind for i in after_reset] == ["status"]
    assert after_reset[0].data["state"] == "idle" and after_reset[0].data["transitions"] == 0
