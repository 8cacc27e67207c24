"""The service's SPARQL files (`queries/service/`), with their `$parameters` bound.

A file names its parameters as `$name` variables, as the holons' files do; they are bound
by `lmas_kg.knowledge.query_files.render_query`, here to RDF terms (one not given stays a variable,
so every file is valid SPARQL on its own).
"""

from __future__ import annotations

import pyoxigraph as ox

from lmas_kg.knowledge.query_files import render_query


def render(name: str, **terms: ox.NamedNode | ox.Literal) -> str:
    """The text of `queries/service/<name>.rq` with the `$parameters` in `terms` bound."""
    return render_query(f"service/{name}", **{k: str(term) for k, term in terms.items()})
