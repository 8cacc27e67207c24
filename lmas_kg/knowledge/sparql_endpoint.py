"""The SPARQL 1.1 Protocol over the knowledge store, independent of any web framework.

`parse_request` turns an HTTP request (method, query string, content type, body) into a
`SparqlRequest`; `SparqlEndpoint.handle` answers it with a `SparqlResponse` (status,
media type, bytes) or raises `ProtocolError`, which a web layer turns into a problem.

Locked down by default: queries only. An update is refused unless the endpoint allows
updates and the caller is authorised; `LOAD` (the server fetching a URL) and `SERVICE`
(federation, a request-forgery path) are refused unless explicitly enabled.

**Timeouts that really stop a query.** pyoxigraph cannot interrupt a running query, so
each query runs in a child process made with `os.fork()`: the child inherits a
copy-on-write view of the store as it is at that instant (the parent holds the store's
write lock during the fork, so no write of ours is half-applied in it), runs the query,
serialises the result into a pipe and exits. The parent waits on the pipe; when the
deadline passes it SIGKILLs the child and answers `503 query-timeout`, and nothing of the
query survives. A fork is a few milliseconds; the child first proves it can read the
store (a probe query, answered with a ready byte) so a fork that inherited a lock held
by a store background thread (RocksDB flush/compaction) is detected within a fraction of
a second and retried with a fresh fork. At most `max_concurrent` queries run at once.
On a platform without `fork` the query runs in a thread, without the hard timeout.

Results are capped at `max_result_bytes` of serialised output (`422 result-cap`): ask
with `LIMIT`. Formats: SELECT/ASK as SPARQL JSON, XML, CSV and TSV; CONSTRUCT/DESCRIBE
as Turtle, N-Triples, JSON-LD and RDF/XML — pyoxigraph's own serialisers.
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
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from urllib.parse import parse_qsl

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.store import KnowledgeStore

# -- formats --------------------------------------------------------------------------

RESULTS_FORMATS: dict[str, ox.QueryResultsFormat] = {
    "application/sparql-results+json": ox.QueryResultsFormat.JSON,
    "application/json": ox.QueryResultsFormat.JSON,
    "application/sparql-results+xml": ox.QueryResultsFormat.XML,
    "application/xml": ox.QueryResultsFormat.XML,
    "text/xml": ox.QueryResultsFormat.XML,
    "text/csv": ox.QueryResultsFormat.CSV,
    "text/tab-separated-values": ox.QueryResultsFormat.TSV,
}
GRAPH_FORMATS: dict[str, ox.RdfFormat] = {
    "text/turtle": ox.RdfFormat.TURTLE,
    "application/x-turtle": ox.RdfFormat.TURTLE,
    "application/turtle": ox.RdfFormat.TURTLE,
    "text/n3": ox.RdfFormat.TURTLE,
    "text/rdf+n3": ox.RdfFormat.TURTLE,
    "application/n-triples": ox.RdfFormat.N_TRIPLES,
    "text/plain": ox.RdfFormat.N_TRIPLES,
    "application/ld+json": ox.RdfFormat.JSON_LD,
    "application/x-json+ld": ox.RdfFormat.JSON_LD,
    "application/rdf+xml": ox.RdfFormat.RDF_XML,
    "application/xml": ox.RdfFormat.RDF_XML,
    "text/xml": ox.RdfFormat.RDF_XML,
}
#: `format=` / `output=` parameter values (as SPARQLWrapper and Fuseki use them)
_RESULTS_NAMES = {
    "json": "application/sparql-results+json",
    "xml": "application/sparql-results+xml",
    "csv": "text/csv",
    "tsv": "text/tab-separated-values",
}
_GRAPH_NAMES = {
    "turtle": "text/turtle",
    "ttl": "text/turtle",
    "n3": "text/turtle",
    "nt": "application/n-triples",
    "ntriples": "application/n-triples",
    "n-triples": "application/n-triples",
    "json-ld": "application/ld+json",
    "jsonld": "application/ld+json",
    "json": "application/ld+json",
    "xml": "application/rdf+xml",
    "rdf+xml": "application/rdf+xml",
    "rdfxml": "application/rdf+xml",
}
DEFAULT_RESULTS = "application/sparql-results+json"
DEFAULT_GRAPH = "text/turtle"


# -- configuration, requests, responses -----------------------------------------------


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


class ProtocolError(Exception):
    """A request the endpoint does not answer with results; `status` is the HTTP status."""

    def __init__(self, status: int, rule: str, detail: str, headers: dict[str, str] | None = None):
        super().__init__(detail)
        self.status = status
        self.rule = rule
        self.detail = detail
        self.headers = headers or {}


@dataclass(frozen=True)
class SparqlRequest:
    kind: str  # query | update | description
    text: str = ""
    default_graphs: tuple[str, ...] = ()
    named_graphs: tuple[str, ...] = ()
    accept: str = ""
    format: str | None = None  # a format= / output= parameter, if any


@dataclass
class SparqlResponse:
    status: int
    media_type: str
    body: bytes
    headers: dict[str, str] = field(default_factory=dict)


# -- parsing the protocol -------------------------------------------------------------


def parse_request(
    method: str,
    params: Sequence[tuple[str, str]],
    content_type: str | None,
    body: bytes,
    accept: str | None,
) -> SparqlRequest:
    """The SPARQL 1.1 Protocol's three ways to send a query (GET ?query=, POST form,
    POST application/sparql-query) and two to send an update (POST form with update=,
    POST application/sparql-update); GET without a query asks for the service description."""
    method = method.upper()
    mime = (content_type or "").split(";", 1)[0].strip().lower()
    fields: list[tuple[str, str]] = list(params)
    direct: tuple[str, str] | None = None
    if method == "POST":
        if mime == "application/x-www-form-urlencoded":
            try:
                fields += parse_qsl(body.decode("utf-8"), keep_blank_values=True)
            except UnicodeDecodeError:
                raise ProtocolError(400, "sparql-encoding", "The form is not UTF-8.") from None
        elif mime in ("application/sparql-query", "application/sparql-update"):
            try:
                text = body.decode("utf-8")
            except UnicodeDecodeError:
                raise ProtocolError(400, "sparql-encoding", "The body is not UTF-8.") from None
            direct = ("query" if mime.endswith("query") else "update", text)
        else:
            raise ProtocolError(
                415,
                "sparql-content-type",
                "POST a query as application/sparql-query, an update as "
                "application/sparql-update, or either as an application/x-www-form-urlencoded "
                f"form (got {mime or 'no content type'}).",
            )
    elif method not in ("GET", "HEAD"):
        raise ProtocolError(405, "sparql-method", f"{method} is not a SPARQL protocol method.")

    def all_of(name: str) -> list[str]:
        return [v for k, v in fields if k == name]

    for name in ("default-graph-uri", "named-graph-uri", "using-graph-uri",
                 "using-named-graph-uri"):  # fmt: skip
        for value in all_of(name):
            try:
                ox.NamedNode(value)
            except ValueError as exc:
                raise ProtocolError(
                    400, "sparql-graph-iri", f"{name}={value!r} is not an absolute IRI: {exc}."
                ) from None
    queries, updates = all_of("query"), all_of("update")
    if direct is not None:
        (queries if direct[0] == "query" else updates).append(direct[1])
    if method in ("GET", "HEAD") and updates:
        raise ProtocolError(405, "sparql-method", "An update must be sent with POST.")
    if len(queries) + len(updates) > 1:
        raise ProtocolError(400, "sparql-one-operation", "Send exactly one query or update.")
    fmt = next((v for k, v in fields if k in ("format", "output", "results") and v), None)
    if updates:
        return SparqlRequest(
            "update",
            updates[0],
            tuple(all_of("using-graph-uri")),
            tuple(all_of("using-named-graph-uri")),
            accept or "",
            fmt,
        )
    if queries:
        return SparqlRequest(
            "query",
            queries[0],
            tuple(all_of("default-graph-uri")),
            tuple(all_of("named-graph-uri")),
            accept or "",
            fmt,
        )
    if method in ("GET", "HEAD"):
        return SparqlRequest("description", accept=accept or "", format=fmt)
    raise ProtocolError(400, "sparql-missing", "The request has no query and no update.")


# -- content negotiation ----------------------------------------------------------------


def _accepted(accept: str) -> list[str]:
    """Media ranges of an Accept header, best first (q-value, then specificity, then order)."""
    ranges = []
    for i, part in enumerate(accept.split(",")):
        pieces = [p.strip() for p in part.split(";")]
        media = pieces[0].lower()
        if not media:
            continue
        q = 1.0
        for p in pieces[1:]:
            if p.startswith("q="):
                try:
                    q = float(p[2:])
                except ValueError:
                    q = 0.0
        if q > 0:
            specificity = 0 if media == "*/*" else 1 if media.endswith("/*") else 2
            ranges.append((-q, -specificity, i, media))
    return [m for *_, m in sorted(ranges)]


def negotiate(
    accept: str, fmt: str | None, offered: Iterable[str], default: str, names: dict[str, str]
) -> str | None:
    """The media type to answer with, or None when nothing acceptable is offered."""
    offered = list(offered)
    if fmt:
        wanted = names.get(fmt.lower(), fmt.lower())
        if wanted in offered:
            return wanted
    ranges = _accepted(accept) if accept.strip() else ["*/*"]
    for media in ranges:
        if media == "*/*":
            return default
        if media.endswith("/*"):
            major = media[:-1]
            hit = default if default.startswith(major) else None
            hit = hit or next((o for o in offered if o.startswith(major)), None)
            if hit:
                return hit
        elif media in offered:
            return media
    return None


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


class _CappedBuffer(io.RawIOBase):
    """A write-only buffer that refuses to grow past `cap` bytes."""

    def __init__(self, cap: int) -> None:
        self.cap = cap
        self.buffer = bytearray()

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:  # type: ignore[override]
        if len(self.buffer) + len(b) > self.cap:
            raise _TooLarge
        self.buffer += b
        return len(b)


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

    # -- entry point ----------------------------------------------------------------

    def handle(
        self, request: SparqlRequest, *, authorised: bool, endpoint_url: str
    ) -> SparqlResponse:
        if request.kind == "description":
            return self.service_description(endpoint_url, request.accept, request.format)
        if request.kind == "update":
            return self.update(request, authorised=authorised)
        return self.query(request)

    # -- queries --------------------------------------------------------------------

    def query(self, request: SparqlRequest) -> SparqlResponse:
        if not self.config.allow_service and uses_service(request.text):
            raise ProtocolError(
                403,
                "sparql-service-disabled",
                "SERVICE (federated query) is disabled on this endpoint: the server does not "
                "fetch other endpoints on a client's behalf.",
            )
        options = self._dataset(request)
        if not self._slots.acquire(timeout=self.config.timeout_s):
            raise ProtocolError(
                503, "sparql-busy", "Too many queries are running; try again.", {"Retry-After": "1"}
            )
        try:
            self.stats.queries += 1
            if self.config.isolation == "fork":
                header, body = self._run_forked(request, options)
            else:
                header, body = _answer(self.store, request, options, self.config)
        finally:
            self._slots.release()
        if header.get("error"):
            raise ProtocolError(header["status"], header["rule"], header["error"])
        return SparqlResponse(200, header["media_type"], body)

    def _dataset(self, request: SparqlRequest) -> dict[str, object]:
        options: dict[str, object] = {}
        if request.default_graphs:
            options["default_graph"] = [ox.NamedNode(g) for g in request.default_graphs]
        elif self.config.union_default_graph and not uses_from(request.text):
            # (a query's own FROM / FROM NAMED make its dataset: the union would override it)
            options["use_default_graph_as_union"] = True
        if request.named_graphs:
            options["named_graphs"] = [ox.NamedNode(g) for g in request.named_graphs]
        return options

    def _run_forked(self, request: SparqlRequest, options: dict[str, object]) -> tuple[dict, bytes]:
        deadline = time.monotonic() + self.config.timeout_s
        for _attempt in range(3):
            read_fd, write_fd = os.pipe()
            with self.store.write_lock:  # no write of ours is in flight in the child's copy
                pid = os.fork()
            if pid == 0:  # the child: answer, then leave without any cleanup of the parent's
                code = 0
                try:
                    os.close(read_fd)
                    _child(self.store, request, options, self.config, write_fd)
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
            if outcome in ("no-probe", "timeout"):
                self.stats.timeouts += 1
                raise ProtocolError(
                    503,
                    "query-timeout",
                    f"The query was stopped after the endpoint's limit of "
                    f"{self.config.timeout_s:g} s.",
                )
            data = outcome
            head, _, body = data.partition(b"\n")
            try:
                return json.loads(head), body
            except ValueError:
                raise ProtocolError(500, "sparql-worker", "The query worker failed.") from None
        raise ProtocolError(503, "query-timeout", "The query could not be started.")

    # -- updates --------------------------------------------------------------------

    def update(self, request: SparqlRequest, *, authorised: bool) -> SparqlResponse:
        if not self.config.allow_update:
            raise ProtocolError(
                403, "sparql-update-disabled", "This endpoint is read-only: updates are disabled."
            )
        if not authorised:
            raise ProtocolError(
                401,
                "sparql-update-unauthorised",
                "An update needs the server's bearer token.",
                {"WWW-Authenticate": "Bearer"},
            )
        if not self.config.allow_load and uses_load(request.text):
            raise ProtocolError(403, "sparql-load-disabled", "LOAD is disabled on this endpoint.")
        if not self.config.allow_service and uses_service(request.text):
            raise ProtocolError(
                403, "sparql-service-disabled", "SERVICE is disabled on this endpoint."
            )
        if request.default_graphs or request.named_graphs:
            raise ProtocolError(
                400, "sparql-using-graph", "using-graph-uri and using-named-graph-uri are not "
                "supported; write USING in the update.",
            )  # fmt: skip
        try:
            self.store.update(request.text)
        except SyntaxError as exc:
            raise ProtocolError(400, "sparql-syntax", str(exc)) from None
        except OSError as exc:
            raise ProtocolError(500, "sparql-store", str(exc)) from None
        return SparqlResponse(204, "text/plain", b"")

    # -- the service description ------------------------------------------------------

    def service_description(
        self, endpoint_url: str, accept: str = "", fmt: str | None = None
    ) -> SparqlResponse:
        media = negotiate(accept, fmt, GRAPH_FORMATS, DEFAULT_GRAPH, _GRAPH_NAMES)
        if media is None:
            raise ProtocolError(406, "not-acceptable", "The description is RDF: ask for Turtle.")
        body = service_description(endpoint_url, self.config, self.store, GRAPH_FORMATS[media])
        return SparqlResponse(200, media, body)


# -- the child's side ---------------------------------------------------------------------


def _child(
    store: KnowledgeStore,
    request: SparqlRequest,
    options: dict[str, object],
    config: EndpointConfig,
    fd: int,
) -> None:
    with contextlib.suppress(Exception):  # the server's signal handling is not the child's
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    store.raw_query("ASK { <urn:lmas:probe> <urn:lmas:probe> <urn:lmas:probe> }")
    os.write(fd, b"R")
    header, body = _answer(store, request, options, config)
    out = json.dumps(header).encode() + b"\n" + body
    view = memoryview(out)
    while view:
        n = os.write(fd, view)
        view = view[n:]
    os.close(fd)


def _answer(
    store: KnowledgeStore,
    request: SparqlRequest,
    options: dict[str, object],
    config: EndpointConfig,
) -> tuple[dict, bytes]:
    """Run the query and serialise it: (header, body); errors are headers with `error`."""

    def error(status: int, rule: str, message: str) -> tuple[dict, bytes]:
        return {"status": status, "rule": rule, "error": message}, b""

    try:
        result = store.raw_query(request.text, **options)
    except SyntaxError as exc:
        return error(400, "sparql-syntax", str(exc))
    except (OSError, ValueError, TypeError) as exc:
        return error(400, "sparql-query", str(exc))
    out = _CappedBuffer(config.max_result_bytes)
    try:
        if isinstance(result, ox.QueryTriples):
            media = negotiate(request.accept, request.format, GRAPH_FORMATS, DEFAULT_GRAPH,
                              _GRAPH_NAMES)  # fmt: skip
            if media is None:
                return error(406, "not-acceptable", _not_acceptable("a graph", GRAPH_FORMATS))
            ox.serialize(result, out, format=GRAPH_FORMATS[media], prefixes=_PREFIXES_FOR[media])
        else:
            media = negotiate(request.accept, request.format, RESULTS_FORMATS, DEFAULT_RESULTS,
                              _RESULTS_NAMES)  # fmt: skip
            if media is None:
                return error(406, "not-acceptable", _not_acceptable("results", RESULTS_FORMATS))
            result.serialize(out, format=RESULTS_FORMATS[media])
    except _TooLarge:
        return error(
            422,
            "result-cap",
            f"The result is larger than the endpoint's cap of {config.max_result_bytes} bytes; "
            "ask for fewer rows with LIMIT (and OFFSET to page).",
        )
    except (OSError, ValueError) as exc:
        if config.allow_service and isinstance(exc, OSError) and uses_service(request.text):
            return error(502, "sparql-service-failed", f"A federated endpoint failed: {exc}")
        return error(500, "sparql-evaluation", str(exc))
    charset = "; charset=utf-8" if media.startswith("text/") else ""
    return {"status": 200, "media_type": media + charset}, bytes(out.buffer)


_PREFIXES = {
    "flermo": ns.FLERMO,
    "hol": ns.HOL,
    "id": ns.ID,
    "rdf": ns.RDF,
    "rdfs": ns.RDFS,
    "xsd": ns.XSD,
    "owl": ns.OWL,
}
_PREFIXES_FOR = {
    m: (_PREFIXES if f in (ox.RdfFormat.TURTLE, ox.RdfFormat.RDF_XML) else None)
    for m, f in GRAPH_FORMATS.items()
}


def _not_acceptable(what: str, formats: dict[str, object]) -> str:
    return f"The query answers with {what}; ask for one of: {', '.join(formats)}."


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
    for i, graph in enumerate(sorted(row["g"].value for row in graphs)):
        named = ox.BlankNode(f"g{i}")
        triples += [
            ox.Triple(dataset, p("namedGraph"), named),
            ox.Triple(named, rdf_type, p("NamedGraph")),
            ox.Triple(named, p("name"), ox.NamedNode(graph)),
        ]
    prefixes = {"sd": SD, "rdfs": ns.RDFS} if fmt in (ox.RdfFormat.TURTLE,) else None
    return ox.serialize(triples, format=fmt, prefixes=prefixes)
