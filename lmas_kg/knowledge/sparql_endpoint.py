"""SPARQL over the knowledge store for the endpoint at /sparql, independent of any web
framework: a query answered in the format its caller chose (relative IRIs resolved against
a base IRI, the caller's dataset, a hard timeout, a result cap), an update (refused unless
enabled and authorised), and the service description.

What cannot be answered is a `SparqlError` that says what went wrong (`BadQuery`,
`Refused`, `TimedOut`, ...), not which HTTP status that is: the web layer
(`lmas_api.sparql_protocol`) decides that, and does the protocol itself (the ways to send
a request, content negotiation, media types).

Locked down by default: queries only. An update is refused unless the endpoint allows
updates and the caller is authorised; `LOAD` (the server fetching a URL) and `SERVICE`
(federation, a request-forgery path) are refused unless explicitly enabled.

**Timeouts that really stop a query.** pyoxigraph cannot interrupt a running query, so
each query runs in a child process made with `os.fork()`: the child inherits a
copy-on-write view of the store as it is at that instant (the parent holds the store's
write lock during the fork, so no write of ours is half-applied in it), runs the query,
serialises the result into a pipe and exits. The parent waits on the pipe; when the
deadline passes it SIGKILLs the child and answers `TimedOut`, and nothing of the query
survives. A fork is a few milliseconds; the child first proves it can read the store (a
probe query, answered with a ready byte) so a fork that inherited a lock held by a store
background thread (RocksDB flush/compaction) is detected within a fraction of a second
and retried with a fresh fork. At most `max_concurrent` queries run at once. On a
platform without `fork` the query runs in a thread, without the hard timeout.

Results are capped at `max_result_bytes` of serialised output (`ResultTooLarge`): ask with
`LIMIT`. Formats are pyoxigraph's own serialisers: SELECT/ASK in a `QueryResultsFormat`
(JSON, XML, CSV, TSV), CONSTRUCT/DESCRIBE in an `RdfFormat` (Turtle, N-Triples, JSON-LD,
RDF/XML).

One module though long: the child process runs `_evaluate` and hands its answer or its
`SparqlError` back through the pipe as they are, so the evaluation, its isolation and the
errors that cross the pipe are read together.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import queue
import re
import select
import signal
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore

if TYPE_CHECKING:
    from _typeshed import ReadableBuffer

GRAPH = "graph"  # what a CONSTRUCT or DESCRIBE answers with
RESULTS = "results"  # what a SELECT or ASK answers with

# -- configuration, queries, answers ----------------------------------------------------


@dataclass(frozen=True)
class EndpointConfig:
    timeout_s: float = 10.0
    max_result_bytes: int = 64 * 1024 * 1024
    max_concurrent: int = 4
    allow_update: bool = False
    allow_load: bool = False
    allow_service: bool = False
    union_default_graph: bool = True
    probe_timeout_s: float = 0.5
    isolation: str = "fork" if hasattr(os, "fork") else "thread"


@dataclass(frozen=True)
class Query:
    """A query and how to answer it: in `graph_format` if it answers with a graph, in
    `results_format` if with results (None: that answer is not acceptable)."""

    text: str
    graph_format: ox.RdfFormat | None = None
    results_format: ox.QueryResultsFormat | None = None
    default_graphs: tuple[str, ...] = ()
    named_graphs: tuple[str, ...] = ()
    base_iri: str | None = None  # relative IRIs of the query are resolved against it


@dataclass(frozen=True)
class Answer:
    kind: str  # GRAPH or RESULTS: which of the query's two formats `body` is in
    body: bytes


# -- what cannot be answered ----------------------------------------------------------------


class SparqlError(Exception):
    """A query or update the endpoint does not answer; `rule` is a short stable id."""

    def __init__(self, rule: str, detail: str) -> None:
        super().__init__(detail)
        self.rule = rule
        self.detail = detail

    def to_header(self) -> dict[str, Any]:
        """The error as the forked worker sends it to the parent."""
        return {"error": type(self).__name__, "rule": self.rule, "detail": self.detail}

    @classmethod
    def from_header(cls, header: dict[str, Any]) -> SparqlError:
        return cls(header["rule"], header["detail"])


class BadQuery(SparqlError):
    """Not SPARQL, or asking what the endpoint does not support."""


class Refused(SparqlError):
    """Disabled on this endpoint: updates, LOAD or SERVICE."""


class Unauthorised(SparqlError):
    """An update without the server's token."""


class Busy(SparqlError):
    """Too many queries are running; try again."""


class TimedOut(SparqlError):
    """Stopped at the endpoint's time limit."""


class ResultTooLarge(SparqlError):
    """The serialised result is larger than the endpoint's cap."""


class EvaluationFailed(SparqlError):
    """The query or update could not be carried out (the store, the worker)."""


class FederationFailed(SparqlError):
    """A federated endpoint (SERVICE, when enabled) failed."""


class NotAcceptable(SparqlError):
    """The query answers with `answers` (GRAPH or RESULTS), in no format that was asked."""

    def __init__(self, answers: str) -> None:
        what = "a graph" if answers == GRAPH else "results"
        super().__init__("not-acceptable", f"The query answers with {what}.")
        self.answers = answers

    def to_header(self) -> dict[str, Any]:
        return {**super().to_header(), "answers": self.answers}

    @classmethod
    def from_header(cls, header: dict[str, Any]) -> SparqlError:
        return cls(header["answers"])


_KINDS: tuple[type[SparqlError], ...] = (
    BadQuery,
    Refused,
    Unauthorised,
    Busy,
    TimedOut,
    ResultTooLarge,
    EvaluationFailed,
    FederationFailed,
    NotAcceptable,
)
_ERRORS = {kind.__name__: kind for kind in _KINDS}  # by the name the worker sends


# -- what a query asks for --------------------------------------------------------------

_IGNORED = re.compile(
    r"""'''.*?'''|\"\"\".*?\"\"\"|'(?:[^'\\\n]|\\.)*'|"(?:[^"\\\n]|\\.)*"|"""
    r"""<[^<>"{}|^`\\\x00-\x20]*>|\#[^\n]*""",
    re.DOTALL,
)


def _keyword(text: str, word: str) -> bool:
    """Whether SPARQL keyword `word` occurs outside strings, IRIs and comments (and not as
    part of a variable or prefixed name)."""
    bare = _IGNORED.sub(" ", text)
    return re.search(rf"(?<![\w:?$.-]){word}(?![\w:-])", bare, re.IGNORECASE) is not None


def uses_service(text: str) -> bool:
    return _keyword(text, "SERVICE")


def uses_load(text: str) -> bool:
    return _keyword(text, "LOAD")


def uses_from(text: str) -> bool:
    return _keyword(text, "FROM")


# -- the endpoint -----------------------------------------------------------------------


class _TooLarge(Exception):
    pass


class _CappedBuffer(io.BytesIO):
    """A buffer that refuses to grow past `cap` bytes."""

    def __init__(self, cap: int) -> None:
        super().__init__()
        self.cap = cap
        self.size = 0

    def write(self, data: ReadableBuffer, /) -> int:
        size = memoryview(data).nbytes
        if self.size + size > self.cap:
            raise _TooLarge
        self.size += size
        return super().write(data)


@dataclass
class EndpointStats:
    queries: int = 0
    timeouts: int = 0
    retried_forks: int = 0


class SparqlEndpoint:
    def __init__(self, store: KnowledgeStore, config: EndpointConfig | None = None) -> None:
        self.store = store
        self.config = config or EndpointConfig()
        self._slots = threading.BoundedSemaphore(self.config.max_concurrent)
        self.stats = EndpointStats()

    # -- queries --------------------------------------------------------------------

    def query(self, query: Query) -> Answer:
        """The answer to `query`, or the `SparqlError` that says why there is none."""
        if not self.config.allow_service and uses_service(query.text):
            raise Refused(
                "sparql-service-disabled",
                "SERVICE (federated query) is disabled on this endpoint: the server does not "
                "fetch other endpoints on a client's behalf.",
            )
        options = self._options(query)
        if not self._slots.acquire(timeout=self.config.timeout_s):
            raise Busy("sparql-busy", "Too many queries are running; try again.")
        try:
            self.stats.queries += 1
            if self.config.isolation == "fork":
                return self._run_forked(query, options)
            return _answer(*_evaluate_to_header(self.store, query, options, self.config))
        finally:
            self._slots.release()

    def _options(self, query: Query) -> dict[str, Any]:
        """`Store.query`'s options for `query`: its dataset and base IRI."""
        options: dict[str, Any] = {}
        if query.default_graphs:
            options["default_graph"] = [ox.NamedNode(g) for g in query.default_graphs]
        elif self.config.union_default_graph and not uses_from(query.text):
            # (a query's own FROM / FROM NAMED make its dataset: the union would override it)
            options["use_default_graph_as_union"] = True
        if query.named_graphs:
            options["named_graphs"] = [ox.NamedNode(g) for g in query.named_graphs]
        if query.base_iri is not None:
            options["base_iri"] = query.base_iri
        return options

    def _run_forked(self, query: Query, options: dict[str, Any]) -> Answer:
        deadline = time.monotonic() + self.config.timeout_s
        for _attempt in range(3):
            read_fd, write_fd = os.pipe()
            with self.store.write_lock:  # no write of ours is in flight in the child's copy
                pid = os.fork()
            if pid == 0:  # the child: answer, then leave without any cleanup of the parent's
                code = 0
                try:
                    os.close(read_fd)
                    _child(self.store, query, options, self.config, write_fd)
                except BaseException:
                    code = 1
                finally:
                    os._exit(code)
            os.close(write_fd)
            try:
                outcome = _collect(read_fd, pid, deadline, self.config.probe_timeout_s)
            finally:
                os.close(read_fd)
            if outcome == "no-probe" and time.monotonic() < deadline:
                self.stats.retried_forks += 1
                continue
            if isinstance(outcome, str):  # no probe, or the deadline passed
                self.stats.timeouts += 1
                raise TimedOut(
                    "query-timeout",
                    f"The query was stopped after the endpoint's limit of "
                    f"{self.config.timeout_s:g} s.",
                )
            return _read_answer(outcome)
        raise TimedOut("query-timeout", "The query could not be started.")

    # -- updates --------------------------------------------------------------------

    def update(
        self,
        text: str,
        *,
        authorised: bool,
        default_graphs: tuple[str, ...] = (),
        named_graphs: tuple[str, ...] = (),
    ) -> None:
        """Carry out update `text` (with the store's prefixes), or raise the `SparqlError`
        that says why not. A dataset for the update (`default_graphs`, `named_graphs`) is
        not supported: the update says USING itself."""
        if not self.config.allow_update:
            raise Refused(
                "sparql-update-disabled", "This endpoint is read-only: updates are disabled."
            )
        if not authorised:
            raise Unauthorised(
                "sparql-update-unauthorised", "An update needs the server's bearer token."
            )
        if not self.config.allow_load and uses_load(text):
            raise Refused("sparql-load-disabled", "LOAD is disabled on this endpoint.")
        if not self.config.allow_service and uses_service(text):
            raise Refused("sparql-service-disabled", "SERVICE is disabled on this endpoint.")
        if default_graphs or named_graphs:
            raise BadQuery(
                "sparql-using-graph", "using-graph-uri and using-named-graph-uri are not "
                "supported; write USING in the update.",
            )  # fmt: skip
        try:
            self.store.update(text)
        except SyntaxError as exc:
            raise BadQuery("sparql-syntax", str(exc)) from None
        except OSError as exc:
            raise EvaluationFailed("sparql-store", str(exc)) from None

    # -- the service description ------------------------------------------------------

    def description(self, endpoint_url: str, fmt: ox.RdfFormat) -> bytes:
        """The endpoint at `endpoint_url` described (SPARQL 1.1 Service Description)."""
        return service_description(endpoint_url, self.config, self.store, fmt)


# -- the child's side ---------------------------------------------------------------------


def _child(
    store: KnowledgeStore,
    query: Query,
    options: dict[str, Any],
    config: EndpointConfig,
    fd: int,
) -> None:
    with contextlib.suppress(Exception):  # the server's signal handling is not the child's
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    store.raw_query("ASK { <urn:lmas:probe> <urn:lmas:probe> <urn:lmas:probe> }")
    os.write(fd, b"R")
    header, body = _evaluate_to_header(store, query, options, config)
    out = json.dumps(header).encode() + b"\n" + body
    view = memoryview(out)
    while view:
        n = os.write(fd, view)
        view = view[n:]
    os.close(fd)


def _read_answer(data: bytes) -> Answer:
    """The answer the child sent, or the error it sent raised."""
    head, _, body = data.partition(b"\n")
    try:
        header = json.loads(head)
    except ValueError:
        raise EvaluationFailed("sparql-worker", "The query worker failed.") from None
    return _answer(header, body)


def _evaluate_to_header(
    store: KnowledgeStore, query: Query, options: dict[str, Any], config: EndpointConfig
) -> tuple[dict[str, Any], bytes]:
    """The answer as the worker sends it: a header (what the body is, or the error) and the
    body. The error goes as data, not as the exception: its traceback holds the query's
    result, which pyoxigraph lets only the thread that made it drop."""
    try:
        answer = _evaluate(store, query, options, config)
    except SparqlError as exc:
        return exc.to_header(), b""
    return {"answers": answer.kind}, answer.body


def _answer(header: dict[str, Any], body: bytes) -> Answer:
    """The answer a header and body say, or the error they say raised."""
    if "error" in header:
        raise _ERRORS[header["error"]].from_header(header)
    return Answer(header["answers"], body)


def _evaluate(
    store: KnowledgeStore, query: Query, options: dict[str, Any], config: EndpointConfig
) -> Answer:
    """Run the query and serialise its result in the format asked for its kind."""
    try:
        result = store.raw_query(query.text, **options)
    except SyntaxError as exc:
        raise BadQuery("sparql-syntax", str(exc)) from None
    except (OSError, ValueError, TypeError) as exc:
        raise BadQuery("sparql-query", str(exc)) from None
    out = _CappedBuffer(config.max_result_bytes)
    try:
        if isinstance(result, ox.QueryTriples):
            if query.graph_format is None:
                raise NotAcceptable(GRAPH)
            prefixes = _PREFIXES if query.graph_format in _PREFIXED_FORMATS else None
            ox.serialize(result, out, format=query.graph_format, prefixes=prefixes)
            kind = GRAPH
        else:
            if query.results_format is None:
                raise NotAcceptable(RESULTS)
            result.serialize(out, format=query.results_format)
            kind = RESULTS
    except _TooLarge:
        raise ResultTooLarge(
            "result-cap",
            f"The result is larger than the endpoint's cap of {config.max_result_bytes} bytes; "
            "ask for fewer rows with LIMIT (and OFFSET to page).",
        ) from None
    except (OSError, ValueError) as exc:
        if config.allow_service and isinstance(exc, OSError) and uses_service(query.text):
            raise FederationFailed(
                "sparql-service-failed", f"A federated endpoint failed: {exc}"
            ) from None
        raise EvaluationFailed("sparql-evaluation", str(exc)) from None
    return Answer(kind, out.getvalue())


_PREFIXES = {
    "flermo": ns.FLERMO,
    "hol": ns.HOL,
    "id": ns.ID,
    "rdf": ns.RDF,
    "rdfs": ns.RDFS,
    "xsd": ns.XSD,
    "owl": ns.OWL,
}
_PREFIXED_FORMATS = (ox.RdfFormat.TURTLE, ox.RdfFormat.RDF_XML)


def _collect(fd: int, pid: int, deadline: float, probe_timeout_s: float) -> bytes | str:
    """Read the child's answer; 'no-probe' when it never became ready, 'timeout' when the
    deadline passed (the child is killed in both cases)."""
    chunks: list[bytes] = []
    ready = False
    finished = False
    probe_deadline = min(deadline, time.monotonic() + probe_timeout_s)
    try:
        while True:
            limit = deadline if ready else probe_deadline
            remaining = limit - time.monotonic()
            if remaining <= 0:
                return "timeout" if ready else "no-probe"
            readable, _, _ = select.select([fd], [], [], remaining)
            if not readable:
                continue
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                finished = True
                break
            if not ready:
                ready, chunk = True, chunk[1:]
            chunks.append(chunk)
    finally:
        _reap(pid, kill=not finished)
    if not ready:
        return "no-probe"
    return b"".join(chunks)


def _reap(pid: int, *, kill: bool) -> None:
    """Kill the child if asked, and collect its exit status without waiting for it: a
    finished child still unmapping its copy of the heap is left to the reaper thread."""
    try:
        if kill:
            os.kill(pid, signal.SIGKILL)
        done, _ = os.waitpid(pid, os.WNOHANG)
    except (ChildProcessError, ProcessLookupError):
        return
    if done == 0:
        _reaper().put(pid)


_REAPER: queue.Queue[int] | None = None
_REAPER_LOCK = threading.Lock()


def _reaper() -> queue.Queue[int]:
    global _REAPER
    with _REAPER_LOCK:
        if _REAPER is None:
            _REAPER = queue.Queue()
            threading.Thread(target=_reap_forever, args=(_REAPER,), daemon=True,
                             name="sparql-reaper").start()  # fmt: skip
        return _REAPER


def _reap_forever(pids: queue.Queue[int]) -> None:
    while True:
        pid = pids.get()
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)


# -- the service description ---------------------------------------------------------------

SD = "http://www.w3.org/ns/sparql-service-description#"
_FORMATS_W3 = "http://www.w3.org/ns/formats/"


def service_description(
    endpoint_url: str, config: EndpointConfig, store: KnowledgeStore, fmt: ox.RdfFormat
) -> bytes:
    """The endpoint described with the SPARQL 1.1 Service Description vocabulary."""
    sd = ox.NamedNode(endpoint_url + "#service")
    dataset = ox.BlankNode("dataset")
    default = ox.BlankNode("default")
    rdf_type = ox.NamedNode(ns.RDF + "type")

    def p(name: str) -> ox.NamedNode:
        return ox.NamedNode(SD + name)

    triples = [
        ox.Triple(sd, rdf_type, p("Service")),
        ox.Triple(sd, p("endpoint"), ox.NamedNode(endpoint_url)),
        ox.Triple(sd, p("supportedLanguage"), p("SPARQL11Query")),
        ox.Triple(sd, p("feature"), p("BasicFederatedQuery"))
        if config.allow_service
        else ox.Triple(
            sd,
            ox.NamedNode(ns.RDFS + "comment"),
            ox.Literal(
                "Read-only: updates "
                f"{'enabled with a token' if config.allow_update else 'disabled'}"
                f"; SERVICE disabled; LOAD {'enabled' if config.allow_load else 'disabled'}; "
                f"query timeout {config.timeout_s:g} s; result cap {config.max_result_bytes} bytes."
            ),
        ),
        ox.Triple(sd, p("defaultDataset"), dataset),
        ox.Triple(dataset, rdf_type, p("Dataset")),
        ox.Triple(dataset, p("defaultGraph"), default),
        ox.Triple(default, rdf_type, p("Graph")),
    ]
    if config.allow_update:
        triples.append(ox.Triple(sd, p("supportedLanguage"), p("SPARQL11Update")))
    if config.union_default_graph:
        triples.append(ox.Triple(sd, p("feature"), p("UnionDefaultGraph")))
    for name in ("SPARQL_Results_JSON", "SPARQL_Results_XML", "SPARQL_Results_CSV",
                 "SPARQL_Results_TSV", "Turtle", "N-Triples", "JSON-LD", "RDF_XML"):  # fmt: skip
        triples.append(ox.Triple(sd, p("resultFormat"), ox.NamedNode(_FORMATS_W3 + name)))
    graphs = store.raw_query("SELECT DISTINCT ?g WHERE { GRAPH ?g { } }")
    assert isinstance(graphs, ox.QuerySolutions)  # a SELECT
    for i, graph in enumerate(sorted(row["g"].value for row in graphs)):
        named = ox.BlankNode(f"g{i}")
        triples += [
            ox.Triple(dataset, p("namedGraph"), named),
            ox.Triple(named, rdf_type, p("NamedGraph")),
            ox.Triple(named, p("name"), ox.NamedNode(graph)),
        ]
    prefixes = {"sd": SD, "rdfs": ns.RDFS} if fmt in (ox.RdfFormat.TURTLE,) else None
    return ox.serialize(triples, format=fmt, prefixes=prefixes) or b""  # (None: to a file)
