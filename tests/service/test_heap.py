"""A server process settles its heap (`heap.settle`) once a case is loaded: later full
collections of the garbage collector walk only what came after, and no longer stall an
answer for a tenth of a second or more."""

from __future__ import annotations

import gc

from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.facade import Service


def _loaded(settle: bool) -> int:
    """The objects frozen once an example is loaded by a service that settles or not."""
    svc = Service(KnowledgeStore(), ServiceConfig(plan_time_limit_s=2.0, plan_threads=1,
                                                  settle_heap=settle))  # fmt: skip
    svc.start()
    try:
        gc.unfreeze()
        svc.load_example(svc.examples()[0])
        return gc.get_freeze_count()
    finally:
        svc.close()
        gc.unfreeze()  # the other tests' objects are collected as usual


def test_a_server_settles_its_heap_when_a_case_is_loaded():
    assert _loaded(settle=True) > 0


def test_a_library_user_keeps_the_collector_as_it_is():
    assert _loaded(settle=False) == 0
