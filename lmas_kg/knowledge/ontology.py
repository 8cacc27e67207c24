"""Holontology as files, as one merged graph, and as one standalone OWL document.

The sources are three Turtle files in `holontology/`: FLERMO (physical world), HOLLONTO
(cyber world) and `holontology.ttl`, which imports both and aligns them. Protégé opens
`holontology.ttl` through `catalog-v001.xml`; `export_owl` writes the merge as a single
ontology document that needs no imports at all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from rdflib import Graph, URIRef
from rdflib import Literal as RdfLiteral
from rdflib.namespace import DCTERMS, OWL, RDF, RDFS

from lmas_kg.knowledge.namespaces import BASE, FLERMO, HOL, SKOS
from lmas_kg.knowledge.resources import ontology_file

HOLONTOLOGY_IRI = URIRef(BASE + "holontology")
MODULE_IRIS = (URIRef(BASE + "flermo"), URIRef(BASE + "hollonto"))
ONTOLOGY_FILES = ("flermo.ttl", "hollonto.ttl", "holontology.ttl")

OwlFormat = Literal["rdfxml", "turtle"]
_RDFLIB_FORMAT: dict[str, str] = {"rdfxml": "xml", "turtle": "turtle"}


def ontology_turtle_files() -> list[Path]:
    """The Turtle sources of Holontology: FLERMO, HOLLONTO and the merging ontology."""
    return [ontology_file(name) for name in ONTOLOGY_FILES]


def load_ontology_graph() -> Graph:
    """The three source files merged into one graph, as written (headers and imports kept)."""
    graph = Graph()
    for path in ontology_turtle_files():
        graph.parse(path, format="turtle")
    _bind_prefixes(graph)
    return graph


def standalone_ontology_graph() -> Graph:
    """The merged ontology as ONE ontology, `https://w3id.org/lmas-kg/holontology`.

    The module headers are dropped (their version IRIs are kept as `dcterms:hasPart`
    annotations of the merged ontology) and the imports of the modules removed, since
    their axioms are part of this document.
    """
    graph = load_ontology_graph()
    graph.remove((None, OWL.imports, None))
    for module in MODULE_IRIS:
        version = graph.value(module, OWL.versionIRI)
        graph.add((HOLONTOLOGY_IRI, DCTERMS.hasPart, version or module))
        graph.remove((module, None, None))
    graph.add((DCTERMS.hasPart, RDF.type, OWL.AnnotationProperty))
    graph.add(
        (
            HOLONTOLOGY_IRI,
            RDFS.comment,
            RdfLiteral(
                "Standalone export: FLERMO and HOLLONTO are merged into this document, "
                "so it has no imports.",
                lang="en",
            ),
        )
    )
    return graph


def export_owl(out_path: str | Path, fmt: OwlFormat = "rdfxml") -> Path:
    """Write the standalone merged ontology to `out_path` as RDF/XML or Turtle."""
    if fmt not in _RDFLIB_FORMAT:
        raise ValueError(f"unknown OWL export format {fmt!r}; use 'rdfxml' or 'turtle'")
    path = Path(out_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    standalone_ontology_graph().serialize(
        destination=path, format=_RDFLIB_FORMAT[fmt], encoding="utf-8"
    )
    return path


def _bind_prefixes(graph: Graph) -> None:
    graph.bind("flermo", FLERMO)
    graph.bind("hol", HOL)
    graph.bind("skos", SKOS)
    graph.bind("dcterms", str(DCTERMS))
    graph.bind("vann", "http://purl.org/vocab/vann/")
