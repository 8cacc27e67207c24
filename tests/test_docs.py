"""The project documents itself: code, shapes, queries and docs cite the project's own
`docs/`, never a path outside the repository, and every doc they cite exists."""

from __future__ import annotations

import re
from pathlib import Path

from support.paths import ROOT

CITING = (
    "lmas_kg", "api", "lmas_fleet", "deploy", "shapes", "queries", "holontology", "docs", "bench",
    "examples",
)  # fmt: skip
SUFFIXES = {".py", ".md", ".ttl", ".rq", ".js", ".html", ".css", ".xml"}
DOC_REFERENCE = re.compile(r"\bdocs/([A-Za-z0-9_\-]+\.md)")


def _texts() -> list[tuple[Path, str]]:
    files = [ROOT / "README.md"]
    for folder in CITING:
        files += [p for p in (ROOT / folder).rglob("*") if p.suffix in SUFFIXES]
    return [(p, p.read_text(encoding="utf-8")) for p in files if "__pycache__" not in p.parts]


def test_nothing_cites_the_specification_outside_the_repository() -> None:
    outside = [
        f"{path.relative_to(ROOT)}:{n}"
        for path, text in _texts()
        for n, line in enumerate(text.splitlines(), 1)
        if "shared/spec" in line
    ]
    assert outside == []


def test_every_cited_doc_exists() -> None:
    cited = {
        (name, str(path.relative_to(ROOT)))
        for path, text in _texts()
        for name in DOC_REFERENCE.findall(text)
    }
    missing = sorted((name, where) for name, where in cited if not (ROOT / "docs" / name).is_file())
    assert missing == []
    assert {"inputs.md", "planning.md", "execution.md", "service.md", "architecture.md"} <= {
        name for name, _ in cited
    }
