"""The floor map tests' helpers: the shared position cases, the L-path test, a real run of
the tiny case (with failures if asked)."""

from __future__ import annotations

import json
import re

from lmas_kg.disruption import parse_failure
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.run_case import run_schedule
from support.paths import FIXTURES, TINY, TINY_SCHEDULE

POSITIONS = json.loads((FIXTURES / "floor_positions.json").read_text(encoding="utf-8"))
# an http(s) address other than the SVG namespace name (which nothing fetches)
URL = re.compile(r"https?://(?!www\.w3\.org/2000/svg\b)[^\s\"'<>)]+")


def on_l_path(a, b, p, eps: float = 1e-9) -> bool:
    """Whether point p lies on the L-path from cell a to cell b (x first, then y)."""

    def between(v, lo, hi):
        return min(lo, hi) - eps <= v <= max(lo, hi) + eps

    first_leg = abs(p[1] - a[1]) <= eps and between(p[0], a[0], b[0])
    second_leg = abs(p[0] - b[0]) <= eps and between(p[1], a[1], b[1])
    return first_leg or second_leg


def run(*failures: str):
    store = KnowledgeStore()
    case = load_case(store, TINY)
    record = run_schedule(
        store,
        case,
        Schedule.read(TINY_SCHEDULE),
        failures=[parse_failure(f) for f in failures],
        disruption={"replan_limit_s": 2.0, "charge_s": 5.0, "threads": 1},
    )
    return case, record.to_json()
