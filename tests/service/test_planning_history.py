"""The planning history's progress curve: deduplicated, and bounded by even thinning."""

from __future__ import annotations

import itertools

from lmas_kg.planning.progress import Progress
from lmas_kg.service.planning_history import MAX_POINTS, ProgressCurve, curve_point, thin


def test_thinning_keeps_the_ends_and_spaces_the_rest_evenly():
    points = [{"elapsed_s": float(i)} for i in range(1000)]
    kept = thin(points, 10)
    assert len(kept) == 10
    assert kept[0] == points[0] and kept[-1] == points[-1]
    steps = {b["elapsed_s"] - a["elapsed_s"] for a, b in itertools.pairwise(kept)}
    assert steps <= {111.0, 110.0}
    assert thin(points[:5], 10) == points[:5]


def test_a_curve_drops_repeated_reports_and_stays_bounded():
    curve = ProgressCurve()
    assert curve.add(curve_point(Progress(0.1, 100.0, 50.0, "search", 1)))
    assert not curve.add(curve_point(Progress(0.2, 100.0, 50.0, "search", 2)))  # same but time
    assert curve.add(curve_point(Progress(0.3, 100.0, 50.0, "exact-travel", 2)))
    for i in range(5000):
        curve.add(curve_point(Progress(1.0 + i, 10_000.0 - i, 50.0, "search", i)))
    points = curve.points()
    assert len(points) <= MAX_POINTS
    assert points[0]["elapsed_s"] == 0.1 and points[-1]["incumbent_s"] == 10_000.0 - 4999
    assert [p["elapsed_s"] for p in points] == sorted(p["elapsed_s"] for p in points)
