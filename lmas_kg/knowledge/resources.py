"""Where the knowledge files (OWL, SHACL, SPARQL) and the example cases live, installed or in a
source checkout.

A wheel carries them under `lmas_kg/_knowledge/`; a source checkout (or an editable
install) has them at the repository's top level, beside `lmas_kg/`.
"""

from functools import cache
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # lmas_kg/


@cache
def knowledge_dir(name: str) -> Path:
    """The folder `holontology`, `shapes`, `queries` or `examples`."""
    for candidate in (_PACKAGE_DIR / "_knowledge" / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"knowledge folder {name!r} is missing from the installation")


def ontology_file(name: str) -> Path:
    return knowledge_dir("holontology") / name


@cache
def query(path: str) -> str:
    """The text of a SPARQL file, e.g. `query("competency/a_transport.rq")`."""
    return (knowledge_dir("queries") / path).read_text(encoding="utf-8")
