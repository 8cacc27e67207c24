"""The service's own records: JSON documents in the service graph (a planning job, the
simulation's control state), so that a restarted service finds them in the store. An accepted
order's job record is written in the same transaction as the order; the control state and a
job's later status are written after what they describe (the facade's docstring says what a
crash between the two loses)."""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from typing import Any

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.service.queries import render

SERVICE_GRAPH = ns.GRAPH + "service"
SERVICE = ns.BASE + "service#"  # the service's vocabulary: its record classes, `record`
RECORD = SERVICE + "record"
SIMULATION_CONTROL = ns.instance_iri("simulation", "current")
#: the control state of a simulation that is not there (a new case has no execution yet)
IDLE_SIMULATION: dict[str, Any] = {"state": "idle", "speed": None, "time_s": 0.0, "active": False}


def record_update(subject: str, record: Mapping[str, Any], kind: str) -> str:
    """One SPARQL update replacing the JSON record of `subject` (of class `kind`, e.g.
    `PlanningJob`) in the service graph."""
    text = json.dumps(record, ensure_ascii=False, sort_keys=True)
    return render(
        "replace_record",
        subject=ox.NamedNode(subject),
        kind=ox.NamedNode(SERVICE + kind),
        record=ox.Literal(text),
    )


def read_record(store: KnowledgeStore, subject: str) -> dict[str, Any] | None:
    """The JSON record of `subject`, or None when there is none."""
    for term in store.objects(subject, RECORD, SERVICE_GRAPH):
        if isinstance(term, ox.Literal):
            record: dict[str, Any] = json.loads(term.value)
            return record
    return None


def job_records(store: KnowledgeStore) -> Iterator[dict[str, Any]]:
    """The record of every planning job in the service graph."""
    for row in store.select(render("job_records")):
        term = row["record"]
        if term is not None:
            yield json.loads(term.value)


def simulation_update(state: Mapping[str, Any]) -> str:
    """The SPARQL update recording the simulation's control state `state`."""
    return record_update(SIMULATION_CONTROL, state, "SimulationControl")


def save_simulation_state(store: KnowledgeStore, state: Mapping[str, Any]) -> None:
    """Record the simulation's control state (on every command: a restart resumes it)."""
    store.update(simulation_update(state))


def load_simulation_state(store: KnowledgeStore) -> dict[str, Any] | None:
    """The simulation's control state as last recorded, or None."""
    return read_record(store, SIMULATION_CONTROL)
