"""Planning jobs and the service's own records (JSON in the service graph), written in the
same transaction as what they describe."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.progress import Progress

SERVICE_GRAPH = ns.GRAPH + "service"
SVC = ns.BASE + "service#"
_RECORD = ox.NamedNode(SVC + "record")
_SERVICE_GRAPH = ox.NamedNode(SERVICE_GRAPH)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass
class Job:
    """A planning job: the orders it was created for, its status and live progress."""

    id: str
    orders: list[str]
    assemblies: list[str] = field(default_factory=list)
    status: str = "queued"  # queued | running | done | failed | superseded
    created_at: str = field(default_factory=_now)
    started_at: str | None = None
    finished_at: str | None = None
    progress: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    error: str | None = None
    notes: list[str] = field(default_factory=list)
    idempotency_key: str | None = None
    fingerprint: str | None = None

    @property
    def iri(self) -> str:
        return ns.instance_iri("job", self.id)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> Job:
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in obj.items() if k in known})


def _progress_json(p: Progress) -> dict[str, Any]:
    return {
        "elapsed_s": round(p.elapsed_s, 3),
        "incumbent_s": p.incumbent_s,
        "bound_s": p.bound_s,
        "gap": p.gap,
        "phase": p.phase,
        "solutions": p.solutions,
    }


def _record_update(subject: str, record: dict[str, Any], kind: str) -> str:
    """One SPARQL update replacing the JSON record of `subject` in the service graph."""
    s = f"<{subject}>"
    literal = ox.Literal(json.dumps(record, ensure_ascii=False, sort_keys=True))
    return (
        f"DELETE WHERE {{ GRAPH <{SERVICE_GRAPH}> {{ {s} <{SVC}record> ?r }} }} ;\n"
        f"INSERT DATA {{ GRAPH <{SERVICE_GRAPH}> {{ {s} a <{SVC}{kind}> ; "
        f"<{SVC}record> {literal} }} }}"
    )


class _AlsoWriting:
    """The store, with one more update appended to the next write request, so that both
    are applied in one transaction (the accepted orders and their job record; a new case,
    and the end of the old one's plan and execution)."""

    def __init__(self, store: KnowledgeStore, extra: str) -> None:
        self._target = store
        self._extra = extra
        self.written = False

    def __getattr__(self, name: str) -> Any:
        return getattr(self._target, name)

    def update(self, sparql: str) -> None:
        if not self.written:
            sparql = f"{sparql} ;\n{self._extra}"
            self.written = True
        self._target.update(sparql)

    def replace_graph(self, graph: str, triples: Any) -> None:
        body = " .\n".join(f"{t.subject} {t.predicate} {t.object}" for t in triples)
        self.update(
            f"DROP SILENT GRAPH <{graph}> ;\nINSERT DATA {{ GRAPH <{graph}> {{ {body} }} }}"
        )
