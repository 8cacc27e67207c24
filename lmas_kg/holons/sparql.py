"""The holons' own queries, `queries/holons/<name>.rq`; the terms written into them and the
answers read from them are `lmas_kg.knowledge.query_files`'s."""

from __future__ import annotations

from lmas_kg.knowledge.query_files import render_query


def render(name: str, **params: str) -> str:
    """The text of `queries/holons/<name>.rq` with its `$parameters` bound."""
    return render_query(f"holons/{name}", **params)
