"""`lmas competency`: print thesis table 8 reproduced from live SPARQL queries."""

from __future__ import annotations

import argparse
from pathlib import Path

from lmas_kg.cli import Subparsers
from lmas_kg.knowledge.competency import (
    DEFAULT_REFERENCE_DIR,
    HOLONTOLOGY,
    REFERENCE_DIR_ENV,
    competency_table,
    format_report,
    reference_dir,
)


def add_competency_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "competency",
        help="ask the competency questions of thesis 6.1.1; print table 8 side by side",
        description=(
            "Ask the competency questions (a)-(e) of thesis section 6.1.1 of Holontology and "
            "the reference ontologies, and print thesis table 8 reproduced with Holontology's "
            "column, from live SPARQL queries."
        ),
    )
    p.add_argument(
        "--ontology",
        metavar="FILE",
        default=None,
        help="evaluate this ontology file (RDF/XML or Turtle, e.g. an exported OWL) "
        "in the Holontology column instead of the shipped sources",
    )
    p.add_argument(
        "--reference-dir",
        metavar="DIR",
        default=None,
        help=f"folder of the reference ontologies (default: ${REFERENCE_DIR_ENV} or "
        f"{DEFAULT_REFERENCE_DIR})",
    )
    p.set_defaults(handler=run_competency)
    return p


def run_competency(args: argparse.Namespace) -> int:
    ref = reference_dir(getattr(args, "reference_dir", None))
    ontology = getattr(args, "ontology", None)
    titles = {}
    if ontology:
        path = Path(ontology)
        if not path.is_file():
            print(f"lmas competency: {path}: no such file")
            return 1
        titles[HOLONTOLOGY] = f"Holontology ({path.name})"
    rows = competency_table(ref, holontology=ontology)
    holontology = [r.answers[HOLONTOLOGY] for r in rows]
    if holontology[0].status == "error":
        print(f"lmas competency: {holontology[0].detail}")
        return 1
    print(format_report(rows, ref, titles=titles))
    return 0
