"""The one Oxigraph store of a process: the ontology, the knowledge, plans and execution history.

Each kind of content lives in its own named graph (`lmas_kg.knowledge.namespaces`). Everything that
belongs together is written in one transaction: one `extend` or one SPARQL update request,
which Oxigraph applies whole or not at all; `KnowledgeStore.transaction` makes one request
of several writes.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import re
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.resources import ontology_file

ONTOLOGY_FILES = ("flermo.ttl", "hollonto.ttl", "holontology.ttl")

Row = dict[str, ox.NamedNode | ox.BlankNode | ox.Literal | None]
Object = ox.NamedNode | ox.BlankNode | ox.Literal | ox.Triple


_DECLARES = re.compile(r"\s*(PREFIX|BASE)\b", re.IGNORECASE)
# a write naming its graphs otherwise than by IRI, or all of them: it may touch any graph
_ANY_GRAPH = re.compile(r"\bGRAPH(?!\s*<)|\b(ALL|DEFAULT|NAMED|WITH|USING|LOAD)\b", re.IGNORECASE)
_KNOWLEDGE = f"<{ns.KNOWLEDGE_GRAPH}>"
_IRI = re.compile(r"<[^<>\s]*>")
_STRING_OR_COMMENT = re.compile(r'"(?:[^"\\]|\\.)*"|\'(?:[^\'\\]|\\.)*\'|#[^\n]*')
_WHERE = re.compile(r"\b(DELETE\s+)?WHERE\s*\{", re.IGNORECASE)
_BRACE = re.compile(r"[{}]")


def _may_touch_knowledge(sparql: str) -> bool:
    """Whether an update may write the knowledge graph: what it writes names it, or names
    its graphs in a way not read here. What it only reads does not count (its `WHERE`
    patterns): e.g. the holons of new orders, written to the execution graph from a pattern
    that reads the knowledge graph. One writing only other graphs named by IRI, or none (the
    default graph), cannot."""
    # the knowledge graph as a variable (a graph named otherwise), every other IRI `<>`;
    # then no strings and comments, whose text is no SPARQL (IRIs go first: `#` in them)
    text = _IRI.sub("<>", sparql.replace(_KNOWLEDGE, "?knowledge"))
    text = _STRING_OR_COMMENT.sub("", text)
    if "WHERE" in text.upper():  # (a faster test than _WHERE's)
        written = _without_patterns(text)
        if written is None:
            return True
        text = written
    return bool(_ANY_GRAPH.search(text))


def _without_patterns(text: str) -> str | None:
    """An update (without strings and comments) without the patterns it only reads: each
    `WHERE { ... }` but `DELETE WHERE`'s, the quads it deletes; None when a pattern's braces
    do not close."""
    kept, pos = [], 0
    while (m := _WHERE.search(text, pos)) is not None:
        if m.group(1):  # DELETE WHERE: its pattern is what it writes
            kept.append(text[pos : m.end()])
            pos = m.end()
            continue
        end = _block_end(text, m.end() - 1)
        if end is None:
            return None
        kept.append(text[pos : m.start()])
        pos = end
    kept.append(text[pos:])
    return "".join(kept)


def _block_end(text: str, opening: int) -> int | None:
    """The index after the brace closing the one at `opening` (None if none does)."""
    depth = 0
    for m in _BRACE.finditer(text, opening):
        depth += 1 if m.group(0) == "{" else -1
        if depth == 0:
            return m.end()
    return None


class StoreError(RuntimeError):
    """The store could not be opened or written."""


class _Changes:
    """How often and when the store was last written, shared by a store and its units of work
    (`KnowledgeStore.transaction` copies the store), with a condition to wait on."""

    _ids = itertools.count(1)

    def __init__(self) -> None:
        # unique for the process's life (an `id()` is reused once its object is gone: a new
        # store would then find what was memoised for an old one)
        self.id = next(_Changes._ids)
        self.version = 0
        self.knowledge_version = 0
        self.changed_at = time.time()
        # its own lock, not `write_lock`: a waiter must not queue behind a long write
        self.condition = threading.Condition(threading.Lock())

    def note(self, knowledge: bool = True) -> None:
        with self.condition:
            self.version += 1
            self.knowledge_version += knowledge
            self.changed_at = time.time()
            self.condition.notify_all()


class KnowledgeStore:
    """The single owner of an Oxigraph store: in memory (`path=None`) or on disk at `path`.

    Writes are serialised by a lock so a multi-threaded server never interleaves two
    transactions of its own; reads run on Oxigraph's snapshots and need no lock.

    `version` counts the writes applied to the store (each `update`, `add_quads`,
    `replace_graph`, `clear_graph`, and a unit of work once, when it is applied; a write
    whose pattern matched nothing counts too, a failed one does not), `changed_at` is the
    wall time (`time.time()`) of the last: a view computed at one version holds until the
    version moves, and `wait_for_change` lets a reader wait for that.
    """

    _staged: list[str] | None = None  # the writes of a unit of work (`transaction`)
    _ended = False  # the unit of work is over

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
        self._changes = _Changes()
        if load_ontology:
            self.load_ontology()

    # -- changes ---------------------------------------------------------------

    @property
    def version(self) -> int:
        """How many writes have been applied: it moves on every change, never on a read."""
        return self._changes.version

    @property
    def changes_id(self) -> int:
        """Which store the versions count (the same for its units of work, never another's)."""
        return self._changes.id

    @property
    def knowledge_version(self) -> int:
        """How many writes may have changed the knowledge graph (the case): it moves on each,
        and on any write it cannot tell (`_may_touch_knowledge`), never on a read."""
        return self._changes.knowledge_version

    @property
    def changed_at(self) -> float:
        """The wall time (`time.time()`) of the last write applied (of the opening before any)."""
        return self._changes.changed_at

    def wait_for_change(self, after: int, timeout_s: float) -> int:
        """Block until `version` passes `after` or `timeout_s` seconds have gone; the version
        then (still `after` or less on a timeout)."""
        changes = self._changes
        with changes.condition:
            changes.condition.wait_for(lambda: changes.version > after, timeout=timeout_s)
            return changes.version

    # -- reading ---------------------------------------------------------------

    def select(self, query: str, *, union: bool = True) -> list[Row]:
        """Run a SELECT; each row maps variable names to terms (None where unbound)."""
        solutions = self._store.query(
            ns.SPARQL_PREFIXES + "\n" + query, use_default_graph_as_union=union
        )
        if not isinstance(solutions, ox.QuerySolutions):
            raise TypeError("select() runs a SELECT query")
        names = [v.value for v in solutions.variables]
        return [{n: s[n] for n in names} for s in solutions]

    def ask(self, query: str, *, union: bool = True) -> bool:
        return bool(
            self._store.query(ns.SPARQL_PREFIXES + "\n" + query, use_default_graph_as_union=union)
        )

    def raw_query(
        self, query: str, **options: Any
    ) -> ox.QuerySolutions | ox.QueryBoolean | ox.QueryTriples:
        """A query exactly as given (no prefixes added), with `Store.query`'s options (e.g.
        `default_graph`, `base_iri`), for the SPARQL endpoint."""
        return self._store.query(query, **options)

    def quads(self, graph: str | None = None) -> Iterator[ox.Quad]:
        g = None if graph is None else ox.NamedNode(graph)
        return self._store.quads_for_pattern(None, None, None, g)

    def objects(self, subject: str, predicate: str, graph: str) -> list[Object]:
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
        return self._store.dump(format=fmt, from_graph=ox.NamedNode(graph)) or b""

    # -- writing ---------------------------------------------------------------

    def update(self, sparql: str) -> None:
        """One SPARQL update request, applied as one transaction."""
        if not self._stage(sparql):
            with self.write_lock:
                self._store.update(ns.SPARQL_PREFIXES + "\n" + sparql)
                self._changes.note(_may_touch_knowledge(sparql))

    def add_quads(self, quads: Iterable[ox.Quad]) -> None:
        """Add quads in one transaction."""
        if self._staged is not None:
            self._stage(_insert_data(quads))
            return
        quads = list(quads)
        knowledge = any(
            not isinstance(q.graph_name, ox.NamedNode) or q.graph_name.value == ns.KNOWLEDGE_GRAPH
            for q in quads
        )
        with self.write_lock:
            self._store.extend(quads)
            self._changes.note(knowledge)

    def replace_graph(self, graph: str, triples: Iterable[ox.Triple]) -> None:
        """Replace the content of a named graph by `triples`, in one transaction."""
        body = " .\n".join(f"{t.subject} {t.predicate} {t.object}" for t in triples)
        sparql = f"DROP SILENT GRAPH <{graph}> ;\nINSERT DATA {{ GRAPH <{graph}> {{ {body} }} }}"
        if not self._stage(sparql):
            with self.write_lock:
                self._store.update(sparql)
                self._changes.note(graph == ns.KNOWLEDGE_GRAPH)

    @contextlib.contextmanager
    def transaction(self) -> Iterator[KnowledgeStore]:
        """One unit of work: the store to write through in the block, every write staged and
        all of them applied together, as one SPARQL update request (one Oxigraph
        transaction), when the block ends; none when it raises (or when applying fails).

        Reads see the store as it was before the block: staged writes are not visible until
        they are applied. Only writes through the yielded store are part of the unit (other
        threads write on as usual); hold `write_lock` around the block when what it reads
        must not change before its writes land. The updates are joined into one request
        with one prologue, so an update given to `update` in the block declares no PREFIX
        or BASE of its own (the store's prefixes are declared for it). Units nest: an inner
        unit's writes join the outer one's.
        """
        unit = copy.copy(self)
        unit._staged = []
        try:
            yield unit
        finally:
            unit._ended = True
        if unit._staged:
            self.update(" ;\n".join(unit._staged))

    def _stage(self, sparql: str) -> bool:
        """Whether this store is a unit of work, which keeps `sparql` for its end (else the
        caller writes it now)."""
        if self._staged is None:
            return False
        if self._ended:
            raise StoreError("a write through a unit of work (transaction) that has ended")
        if _DECLARES.match(sparql):
            raise StoreError(
                "an update inside a unit of work (transaction) declares no PREFIX or BASE of "
                "its own: the store declares its prefixes once for the whole unit"
            )
        self._staged.append(sparql)
        return True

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


def _insert_data(quads: Iterable[ox.Quad]) -> str:
    """`quads` as one SPARQL INSERT DATA operation."""
    body = []
    for q in quads:
        triple = f"{q.subject} {q.predicate} {q.object} ."
        if isinstance(q.graph_name, ox.DefaultGraph):
            body.append(triple)
        else:
            body.append(f"GRAPH {q.graph_name} {{ {triple} }}")
    return "INSERT DATA { " + "\n".join(body) + " }"
