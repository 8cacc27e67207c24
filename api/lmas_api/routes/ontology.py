"""The OWL export of Holontology by content negotiation: RDF/XML (default) or Turtle."""

from __future__ import annotations

from functools import cache
from typing import Annotated

from fastapi import APIRouter, Header, Query, Response

from lmas_api.errors import problem
from lmas_api.negotiation import negotiate
from lmas_api.schemas import problems
from lmas_kg.knowledge.ontology import standalone_ontology_graph

router = APIRouter(prefix="/ontology", tags=["ontology"])

_MEDIA = {"application/rdf+xml": "xml", "text/turtle": "turtle"}
_NAMES = {"rdfxml": "application/rdf+xml", "xml": "application/rdf+xml",
          "turtle": "text/turtle", "ttl": "text/turtle"}  # fmt: skip


@cache
def _serialised(rdflib_format: str) -> bytes:
    return standalone_ontology_graph().serialize(format=rdflib_format, encoding="utf-8")


@router.get(
    "",
    responses={
        200: {"content": {m: {} for m in _MEDIA}, "description": "the ontology"},
        **problems(406),
    },
)
def get_ontology(
    accept: Annotated[str | None, Header()] = None,
    format: Annotated[str | None, Query(description="rdfxml or turtle")] = None,
) -> Response:
    """The merged Holontology as one OWL document (opens in Protégé)."""
    media = negotiate(accept or "", format, _MEDIA, "application/rdf+xml", _NAMES)
    if media is None:
        return problem(406, "not-acceptable", "Ask for application/rdf+xml or text/turtle.")
    return Response(_serialised(_MEDIA[media]), media_type=media, headers={"Vary": "Accept"})
