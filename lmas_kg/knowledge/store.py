"""The one Oxigraph store of a process: the ontology, the knowledge, plans and execution history.

Each kind of content lives in its own named graph (`lmas_kg.knowledge.namespaces`). Everything that
belongs together is written in one transaction: one `extend` or one SPARQL update request,
which Oxigraph applies whole or not at all.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.resources import ontology_file

ONTOLOGY_FILES = ("flermo.ttl", "hollonto.ttl", "holontology.ttl")

Row = dict[str, ox.NamedNode | ox.BlankNode | ox.Literal | None]


class StoreError(RuntimeError):
    """The store could not be opened or written."""


class KnowledgeStore:
    """The single owner of an Oxigraph store: in memory (`path=None`) or on disk at `path`.

    Writes are serialised by a lock so a multi-threaded server never interleaves two
    transactions of its own; reads run on Oxigraph's snapshots and need no lock.
    """

    def __init__(self, path: Path | str | None = None, *, load_ontology: bool = True) -> None:
        self.path = None if path is None else Path(path)
        try:
            if self.path is None:
                self._store = ox.Store()
            else:
                self.path.mkdir(parents=True, exist_ok=True)
                self._store = ox.Store(str(self.path))
        except OSError as exc:
            raise StoreError(f"cannot open the store at {self.path}: {exc}") from exc
        self.write_lock = threading.RLock()
        if load_ontology:
            self.load_ontology()

    # -- reading ---------------------------------------------------------------

    def select(self, query: str, *, union: bool = True) -> list[Row]:
        """Run a SELECT; each row maps variable names to terms (None where unbound)."""
        solutions = self._store.query(
            ns.SPARQL_PREFIXES + "\n" + query, use_default_graph_as_union=union
        )
        names = [v.value for v in solutions.variables]
        return [{n: s[n] for n in names} for s in solutions]

    def ask(self, query: str, *, union: bool = True) -> bool:
        return bool(
            self._store.query(ns.SPARQL_PREFIXES + "\n" + query, use_default_graph_as_union=union)
        )

    def construct(self, query: str, *, union: bool = True) -> list[ox.Triple]:
        return list(
            self._store.query(ns.SPARQL_PREFIXES + "\n" + query, use_default_graph_as_union=union)
        )

    def raw_query(self, query: str, **options: object) -> object:
        """A query exactly as given (no prefixes added), for the SPARQL endpoint."""
        return self._store.query(query, **options)

    def quads(self, graph: str | None = None) -> Iterator[ox.Quad]:
        g = None if graph is None else ox.NamedNode(graph)
        return self._store.quads_for_pattern(None, None, None, g)

    def objects(self, subject: str, predicate: str, graph: str) -> list[ox.Term]:
        """The objects of `subject predicate ?o` in one graph: a pattern lookup, no query parse."""
        quads = self._store.quads_for_pattern(
            ox.NamedNode(subject), ox.NamedNode(predicate), None, ox.NamedNode(graph)
        )
        return [q.object for q in quads]

    def graph_size(self, graph: str) -> int:
        return sum(1 for _ in self.quads(graph))

    def __len__(self) -> int:
        return len(self._store)

    def has_graph(self, graph: str) -> bool:
        return next(iter(self.quads(graph)), None) is not None

    def dump_graph(self, graph: str, fmt: ox.RdfFormat = ox.RdfFormat.TURTLE) -> bytes:
        return self._store.dump(format=fmt, from_graph=ox.NamedNode(graph))

    # -- writing ---------------------------------------------------------------

    def update(self, sparql: str) -> None:
        """One SPARQL update request, applied as one transaction."""
        with self.write_lock:
            self._store.update(ns.SPARQL_PREFIXES + "\n" + sparql)

    def add_quads(self, quads: Iterable[ox.Quad]) -> None:
        """Add quads in one transaction."""
        with self.write_lock:
            self._store.extend(list(quads))

    def replace_graph(self, graph: str, triples: Iterable[ox.Triple]) -> None:
        """Replace the content of a named graph by `triples`, in one transaction."""
        body = " .\n".join(f"{t.subject} {t.predicate} {t.object}" for t in triples)
        sparql = f"DROP SILENT GRAPH <{graph}> ;\nINSERT DATA {{ GRAPH <{graph}> {{ {body} }} }}"
        with self.write_lock:
            self._store.update(sparql)

    def clear_graph(self, graph: str) -> None:
        self.update(f"DROP SILENT GRAPH <{graph}>")

    def flush(self) -> None:
        if self.path is not None:
            self._store.flush()

    # -- the ontology ----------------------------------------------------------

    def load_ontology(self) -> None:
        """(Re)load Holontology into its named graph, replacing what was there."""
        triples: list[ox.Triple] = []
        for name in ONTOLOGY_FILES:
            path = ontology_file(name)
            triples.extend(
                ox.parse(path=str(path), format=ox.RdfFormat.TURTLE, rename_blank_nodes=True)
            )
        self.replace_graph(ns.ONTOLOGY_GRAPH, triples)
