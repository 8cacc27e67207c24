"""Fixtures shared by the whole suite: a fresh in-memory store, and the tiny case with its
schedule ready to execute. Paths and the real-server helpers are in `tests/support/`."""

from __future__ import annotations

import pytest

from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution
from support.paths import TINY, TINY_SCHEDULE


@pytest.fixture
def store() -> KnowledgeStore:
    """An in-memory Oxigraph store holding Holontology and nothing else."""
    return KnowledgeStore()


@pytest.fixture
def tiny_execution(store: KnowledgeStore) -> Execution:
    """The tiny case loaded, its schedule in the plan graph, the execution not started."""
    case = load_case(store, TINY)
    store_schedule(store, Schedule.read(TINY_SCHEDULE))
    return Execution(store, case)
