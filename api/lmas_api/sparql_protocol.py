"""The SPARQL 1.1 Protocol over `lmas_kg.knowledge.sparql_endpoint`: the ways to send a
query or an update, content negotiation and media types, and the HTTP status of each
`SparqlError`.

`parse_request` turns an HTTP request (method, query string, content type, body) into a
`SparqlRequest`; `answer` answers it with a `SparqlResponse` (status, media type, bytes)
or raises `ProtocolError`, which `lmas_api.errors` turns into a problem. Relative IRIs of
a query are resolved against the endpoint's URL, as the protocol's tests expect.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from urllib.parse import parse_qsl

import pyoxigraph as ox

from lmas_api.negotiation import negotiate
from lmas_kg.knowledge.sparql_endpoint import (
    GRAPH,
    BadQuery,
    Busy,
    EvaluationFailed,
    FederationFailed,
    NotAcceptable,
    Query,
    Refused,
    ResultTooLarge,
    SparqlEndpoint,
    SparqlError,
    TimedOut,
    Unauthorised,
)

# -- media types ---------------------------------------------------------------------------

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

#: the HTTP status of each `SparqlError`
_STATUS: dict[type[SparqlError], int] = {
    BadQuery: 400,
    Unauthorised: 401,
    Refused: 403,
    NotAcceptable: 406,
    ResultTooLarge: 422,
    EvaluationFailed: 500,
    FederationFailed: 502,
    Busy: 503,
    TimedOut: 503,
}
_HEADERS: dict[type[SparqlError], dict[str, str]] = {
    Unauthorised: {"WWW-Authenticate": "Bearer"},
    Busy: {"Retry-After": "1"},
}

# -- requests and responses ----------------------------------------------------------------


class ProtocolError(Exception):
    """A request the endpoint does not answer with results; `status` is the HTTP status."""

    def __init__(
        self, status: int, rule: str, detail: str, headers: dict[str, str] | None = None
    ) -> None:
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


# -- parsing the protocol ------------------------------------------------------------------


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
    fields: list[tuple[str, str]] = list(params)
    direct: tuple[str, str] | None = None
    if method == "POST":
        form, direct = _read_body(content_type, body)
        fields += form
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


def _read_body(
    content_type: str | None, body: bytes
) -> tuple[list[tuple[str, str]], tuple[str, str] | None]:
    """A POST body: the fields of a form, or a query or update sent directly."""
    mime = (content_type or "").split(";", 1)[0].strip().lower()
    if mime == "application/x-www-form-urlencoded":
        try:
            return parse_qsl(body.decode("utf-8"), keep_blank_values=True), None
        except UnicodeDecodeError:
            raise ProtocolError(400, "sparql-encoding", "The form is not UTF-8.") from None
    if mime in ("application/sparql-query", "application/sparql-update"):
        try:
            text = body.decode("utf-8")
        except UnicodeDecodeError:
            raise ProtocolError(400, "sparql-encoding", "The body is not UTF-8.") from None
        return [], ("query" if mime.endswith("query") else "update", text)
    raise ProtocolError(
        415,
        "sparql-content-type",
        "POST a query as application/sparql-query, an update as "
        "application/sparql-update, or either as an application/x-www-form-urlencoded "
        f"form (got {mime or 'no content type'}).",
    )


# -- answering -----------------------------------------------------------------------------


def answer(
    endpoint: SparqlEndpoint, request: SparqlRequest, *, authorised: bool, endpoint_url: str
) -> SparqlResponse:
    """The response to `request` from `endpoint`, which is at `endpoint_url`."""
    try:
        if request.kind == "description":
            return _describe(endpoint, request, endpoint_url)
        if request.kind == "update":
            endpoint.update(
                request.text,
                authorised=authorised,
                default_graphs=request.default_graphs,
                named_graphs=request.named_graphs,
            )
            return SparqlResponse(204, "text/plain", b"")
        return _query(endpoint, request, endpoint_url)
    except NotAcceptable as exc:
        raise _not_acceptable(exc.answers) from None
    except SparqlError as exc:
        status = _STATUS.get(type(exc), 500)
        raise ProtocolError(status, exc.rule, exc.detail, _HEADERS.get(type(exc))) from None


def _query(endpoint: SparqlEndpoint, request: SparqlRequest, endpoint_url: str) -> SparqlResponse:
    graph_media = _negotiate(request, GRAPH_FORMATS, DEFAULT_GRAPH, _GRAPH_NAMES)
    results_media = _negotiate(request, RESULTS_FORMATS, DEFAULT_RESULTS, _RESULTS_NAMES)
    result = endpoint.query(
        Query(
            request.text,
            graph_format=None if graph_media is None else GRAPH_FORMATS[graph_media],
            results_format=None if results_media is None else RESULTS_FORMATS[results_media],
            default_graphs=request.default_graphs,
            named_graphs=request.named_graphs,
            base_iri=endpoint_url,
        )
    )
    media = graph_media if result.kind == GRAPH else results_media
    assert media is not None  # the endpoint answers only in a format it was given
    return SparqlResponse(200, _with_charset(media), result.body)


def _describe(
    endpoint: SparqlEndpoint, request: SparqlRequest, endpoint_url: str
) -> SparqlResponse:
    media = _negotiate(request, GRAPH_FORMATS, DEFAULT_GRAPH, _GRAPH_NAMES)
    if media is None:
        raise ProtocolError(406, "not-acceptable", "The description is RDF: ask for Turtle.")
    return SparqlResponse(200, media, endpoint.description(endpoint_url, GRAPH_FORMATS[media]))


def _negotiate(
    request: SparqlRequest, offered: Mapping[str, object], default: str, names: Mapping[str, str]
) -> str | None:
    return negotiate(request.accept, request.format, offered, default, names)


def _not_acceptable(answers: str) -> ProtocolError:
    formats: Mapping[str, object] = GRAPH_FORMATS if answers == GRAPH else RESULTS_FORMATS
    what = "a graph" if answers == GRAPH else "results"
    detail = f"The query answers with {what}; ask for one of: {', '.join(formats)}."
    return ProtocolError(406, "not-acceptable", detail)


def _with_charset(media: str) -> str:
    return media + "; charset=utf-8" if media.startswith("text/") else media
