"""The service tests' fixture: a service on an in-memory store, planning within 2 s on one
thread."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.config import ServiceConfig
from lmas_kg.service.facade import Service


@pytest.fixture
def service() -> Iterator[Service]:
    svc = Service(KnowledgeStore(), ServiceConfig(plan_time_limit_s=2.0, plan_threads=1))
    svc.start()
    try:
        yield svc
    finally:
        svc.close()
