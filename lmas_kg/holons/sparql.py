"""Running the parameterised SPARQL files of `queries/holons/`.

A query names its parameters as `$name` variables; `render` substitutes each given one
by an RDF term (a SPARQL `$x` left unbound stays a variable, so every file is valid SPARQL
on its own). Terms are written with `iri`, `dbl`, `text`, `integer`, and lists of IRIs
(for `VALUES`) with `iris`.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.resources import query

_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")

EXEC = f"<{ns.EXECUTION_GRAPH}>"
PLAN = f"<{ns.PLAN_GRAPH}>"
ONTO = f"<{ns.ONTOLOGY_GRAPH}>"
KNOW = f"<{ns.KNOWLEDGE_GRAPH}>"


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


def render(name: str, **params: str) -> str:
    """The text of `queries/holons/<name>.rq` with its `$parameters` bound."""
    body = query(f"holons/{name}.rq")
    return _PARAM.sub(lambda m: params.get(m.group(1), m.group(0)), body)


def value(term: object) -> str | None:
    return None if term is None else term.value  # type: ignore[attr-defined]
