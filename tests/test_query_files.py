"""The `.rq` files as they are sent: made compact once, rendered from a format string."""

import pyoxigraph as ox

from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.query_files import compact, render_query
from lmas_kg.knowledge.resources import knowledge_dir
from lmas_kg.knowledge.store import KnowledgeStore

QUERY_DIR = knowledge_dir("queries")
QUERY_FILES = sorted(QUERY_DIR.rglob("*.rq"))


def test_compact_drops_comments_and_spaces_but_no_iri_or_string() -> None:
    sparql = (
        "# what it answers\n"
        'INSERT DATA { <https://example.org/a#b>   <https://example.org/p> "x  # not a comment" ;\n'
        "  <https://example.org/q> '''two\n\n  lines''' . }  # the end\n"
    )
    out = compact(sparql)
    assert out == (
        'INSERT DATA { <https://example.org/a#b> <https://example.org/p> "x  # not a comment" ; '
        "<https://example.org/q> '''two\n\n  lines''' . }"
    )
    store = KnowledgeStore(load_ontology=False)
    store.update(out)
    literals = {q.object.value for q in store.quads() if isinstance(q.object, ox.Literal)}
    assert literals == {"x  # not a comment", "two\n\n  lines"}


def test_a_less_than_is_not_taken_for_an_iri() -> None:
    assert compact("FILTER(?a < ?b &&\n   ?c<?d)") == "FILTER(?a < ?b && ?c<?d)"


def test_render_fills_the_parameters_given_and_leaves_the_others() -> None:
    text = render_query("holons/transition", holon="<https://example.org/h>", cause='"a {b} $c"')
    assert "<https://example.org/h> hol:hasState $from" in text
    assert 'hol:cause "a {b} $c"' in text
    assert "#" not in text.split("WHERE")[0].replace("hollonto#", "")


def _answer(sparql: str) -> tuple[str, object]:
    """What `sparql` does on an empty store: a query's answer, an update's quads, or that it
    does not parse on its own (a `VALUES` list a caller fills in)."""
    store = ox.Store()
    text = ns.SPARQL_PREFIXES + "\n" + sparql
    try:
        result = store.query(text)
    except SyntaxError:
        pass
    else:
        if isinstance(result, ox.QueryBoolean):
            return "ask", bool(result)
        if isinstance(result, ox.QuerySolutions):
            return "select", [tuple(str(v) for v in row) for row in result]
        return "construct", sorted(str(t) for t in result)
    try:
        store.update(text)
    except SyntaxError:
        return "invalid", None
    return "update", sorted(str(q) for q in store)


def test_every_query_file_answers_the_same_made_compact() -> None:
    """Compact text parses exactly where the file does, and means the same (its
    `$parameters` left variables)."""
    kinds = {}
    for path in QUERY_FILES:
        text = path.read_text(encoding="utf-8")
        kinds[path.name] = _answer(text)[0]
        assert _answer(compact(text)) == _answer(text), path
    assert {"select", "ask", "update"} <= set(kinds.values())
