"""Running the parameterised SPARQL files of `queries/`, for every layer.

A query names its parameters as `$name` variables; `render_query` substitutes each given one
by an RDF term (a SPARQL `$x` left unbound stays a variable, so every file is valid SPARQL
on its own). Terms are
written with `iri`, `dbl`, `text`, `integer`, and lists of IRIs (for `VALUES`) with `iris`;
answers are read with `value` (a binding that may be missing), `bound` and `number`.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from functools import cache

import pyoxigraph as ox

from lmas_kg.knowledge.resources import query
from lmas_kg.knowledge.store import Row

_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")


def iri(value: str) -> str:
    return f"<{value}>"


def iris(values: Iterable[str]) -> str:
    return " ".join(f"<{v}>" for v in values)


def dbl(value: float) -> str:
    return f'"{float(value)!r}"^^xsd:double'


def integer(value: int) -> str:
    return f'"{int(value)}"^^xsd:integer'


def text(value: str) -> str:
    return json.dumps(value, ensure_ascii=False)


def render_query(path: str, **params: str) -> str:
    """The text of `queries/<path>.rq` (e.g. `disruption/supersede`) with its `$parameters`
    bound."""
    return _template(path).format_map(_Params(params))


class _Params(dict[str, str]):
    """The parameters given; one not given stays the variable `$name`."""

    def __missing__(self, name: str) -> str:
        return "$" + name


@cache
def _template(path: str) -> str:
    """A query file made compact and turned once into a format string (`$name` -> `{name}`):
    the holons render one for every transition and rule check, and a substitution by regular
    expression per render cost more than some of the queries."""
    body = compact(query(f"{path}.rq")).replace("{", "{{").replace("}", "}}")
    return _PARAM.sub(lambda m: "{" + m.group(1) + "}", body)


# what `compact` keeps whole (IRIs, strings: long ones first), then a run of white space and
# comments (group 1)
_TOKEN = re.compile(
    r'<[^<>"{}|^`\\\x00-\x20]*>'
    r'|"""(?:[^"\\]|\\.|"(?!""))*"""'
    r"|'''(?:[^'\\]|\\.|'(?!''))*'''"
    r'|"(?:[^"\\\n]|\\.)*"'
    r"|'(?:[^'\\\n]|\\.)*'"
    r"|((?:\s|#[^\n]*)+)"
)


def compact(sparql: str) -> str:
    """`sparql` without its comments, each run of white space one space (none inside an IRI
    or a string changed): the same query, which Oxigraph parses in about half the time (its
    parser spends as long on a file's comment as on the query it explains)."""
    return _TOKEN.sub(lambda m: m.group(0) if m.group(1) is None else " ", sparql).strip()


def value(term: ox.NamedNode | ox.BlankNode | ox.Literal | None) -> str | None:
    """The lexical value of a binding, None if it is unbound (an OPTIONAL one)."""
    return None if term is None else term.value


def bound(row: Row, name: str) -> str:
    """The value of `?name`, which the query always binds."""
    term = row[name]
    if term is None:
        raise LookupError(f"?{name} is unbound in {row}")
    return term.value


def number(row: Row, name: str) -> float:
    """The value of `?name`, always bound, as a number."""
    return float(bound(row, name))


def local_id(instance: str) -> str:
    """The identifier an instance IRI ends with (`.../id/equipment/rt1_1` -> `rt1_1`)."""
    return instance.rsplit("/", 1)[-1]
