"""`lmas validate CASE_DIR`: the verdict on a case folder, every violation on its own line."""

from __future__ import annotations

import sys
from pathlib import Path

from lmas_kg.knowledge.validation import check_case_dir


def run_validate(case_dir: Path | str) -> int:
    """`lmas validate CASE_DIR`: print the verdict; 0 when valid, 1 with the violations."""
    outcome = check_case_dir(case_dir)
    if outcome.valid:
        n = len(outcome.mapped.triples) if outcome.mapped is not None else 0
        print(f"✓ {case_dir}: valid ({n} triples)")
        return 0
    n = len(outcome.violations)
    print(f"✗ {case_dir}: {n} violation{'s' if n != 1 else ''}", file=sys.stderr)
    for v in outcome.violations:
        print(str(v))
    return 1
