"""The IRIs of the ontologies, instance data and named graphs (docs/vocabulary.md)."""

from urllib.parse import quote

BASE = "https://w3id.org/lmas-kg/"
FLERMO = BASE + "flermo#"
HOL = BASE + "hollonto#"
ID = BASE + "id/"
GRAPH = BASE + "graph/"

ONTOLOGY_GRAPH = GRAPH + "ontology"
KNOWLEDGE_GRAPH = GRAPH + "knowledge"
PLAN_GRAPH = GRAPH + "plan"
EXECUTION_GRAPH = GRAPH + "execution"

RDF = "http://www.w3.org/1999/02/22-rdf-syntax-ns#"
RDFS = "http://www.w3.org/2000/01/rdf-schema#"
XSD = "http://www.w3.org/2001/XMLSchema#"
OWL = "http://www.w3.org/2002/07/owl#"
SKOS = "http://www.w3.org/2004/02/skos/core#"
DCTERMS = "http://purl.org/dc/terms/"

SPARQL_PREFIXES = "\n".join(
    f"PREFIX {p}: <{iri}>"
    for p, iri in [
        ("flermo", FLERMO),
        ("hol", HOL),
        ("id", ID),
        ("rdf", RDF),
        ("rdfs", RDFS),
        ("xsd", XSD),
        ("owl", OWL),
        ("skos", SKOS),
        ("dcterms", DCTERMS),
    ]
)


def instance_iri(kind: str, identifier: str) -> str:
    """The IRI of an individual of the instance data, e.g. `instance_iri("equipment", "rt1_1")`."""
    return f"{ID}{kind}/{quote(identifier, safe='')}"


def cell_iri(row: int, col: int) -> str:
    return f"{ID}cell/{row}_{col}"
