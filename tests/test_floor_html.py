"""`lmas run`'s floor.html in headless Chromium: the scrub bar moves the movers exactly as
Python's position_at says, everything starts at its initial cell, each station is drawn
inside its [setup start, dissolve) and not outside, failed units turn red, and the map's
script computes the shared position cases as Python does."""

from __future__ import annotations

from pathlib import Path

import pytest

from lmas_kg.reporting.floor import position_at
from support.browser import needs_chromium, open_page, shot
from support.floor import POSITIONS, on_l_path, run

pytestmark = needs_chromium


def write_page(folder: Path, *failures: str) -> tuple[dict, Path]:
    from lmas_kg.reporting.floor import record_floor_model
    from lmas_kg.reporting.floor_page import floor_html

    case, record = run(*failures)
    model = record_floor_model(case, record)
    return model, floor_html(model, folder / "floor.html")


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    """One browser page for the module, and the replays it can show: a plain tiny run and
    one with a local fix."""
    folder = tmp_path_factory.mktemp("floor")
    (folder / "plain").mkdir()
    (folder / "fixed").mkdir()
    plain = write_page(folder / "plain")
    fixed = write_page(folder / "fixed", "rt1_1@AH-0-OP-X_1:LOCAL_FIX")
    with open_page(plain[1].as_uri(), width=1000, height=800) as page:
        yield page, {"plain": plain, "fixed": fixed}


def showing(pages, name: str):
    page, replays = pages
    model, path = replays[name]
    if page.url != path.as_uri():
        page.goto(path.as_uri())
    return model, page


@pytest.fixture
def tiny(pages):
    return showing(pages, "plain")


def seek(page, t: float) -> None:
    page.eval_on_selector(
        "#scrub", "(e, t) => { e.value = String(t); e.dispatchEvent(new Event('input')); }", t
    )


def movers(page) -> dict[str, tuple[float, float]]:
    rows = page.eval_on_selector_all(
        "circle.mover", "els => els.map(e => [e.dataset.mover, e.dataset.x, e.dataset.y])"
    )
    return {ident: (float(x), float(y)) for ident, x, y in rows}


def stations_drawn(page) -> set[str]:
    return set(page.eval_on_selector_all("g.station", "els => els.map(e => e.dataset.station)"))


def test_the_scrub_bar_puts_a_mover_where_position_at_says(tiny):
    model, page = tiny
    seen = 0
    for mover in model["movers"]:
        for m in mover["moves"]:
            if m["from_cell"] == m["to_cell"]:
                continue
            t = m["start_s"] + (m["end_s"] - m["start_s"]) / 3
            seek(page, t)
            x, y = movers(page)[mover["id"]]
            expected = position_at(mover["moves"], mover["start_cell"], t)
            assert (x, y) == pytest.approx(expected, abs=1e-6), (mover["id"], t)
            assert on_l_path(m["from_cell"], m["to_cell"], (x, y))
            seen += 1
    assert seen >= 5
    shot(page, "floor-mid-move.png")


def test_at_zero_every_mover_is_at_its_start_cell(tiny):
    model, page = tiny
    seek(page, 0.0)
    drawn = movers(page)
    assert set(drawn) == {m["id"] for m in model["movers"]}
    for mover in model["movers"]:
        assert drawn[mover["id"]] == tuple(mover["start_cell"])
    assert page.eval_on_selector_all("rect.assembly", "els => els.length") == 0


def test_each_station_is_drawn_inside_its_window_and_not_outside(tiny):
    model, page = tiny
    for s in model["stations"]:
        start, end = s["setup_start_s"], s["dissolve_s"]
        for t in (start, (start + end) / 2, end - 1e-3):
            seek(page, t)
            assert s["id"] in stations_drawn(page), (s["id"], t)
        for t in (start - 1e-3, end, end + 1.0):
            seek(page, t)
            assert s["id"] not in stations_drawn(page), (s["id"], t)


def test_the_grid_legend_and_tooltip(tiny):
    _, page = tiny
    assert page.eval_on_selector_all("rect.cell", "els => els.length") == 16
    assert page.get_attribute('rect.cell[data-cell="0,0"]', "class") == "cell resource"
    assert page.query_selector("#floor-legend") is not None
    seek(page, 100.0)  # SH_1 works on AH-0-OP-X_1
    assert page.get_attribute('g.station[data-station="SH_1"]', "class") == "station working"
    page.evaluate("window.floorReplay.map.onSelect = (id, kind) => { window.picked = [id, kind]; }")
    page.click('circle.mover[data-mover="rt1_2"]')
    assert page.evaluate("window.picked") == ["rt1_2", "unit"]
    tip = page.text_content("#floor-tip")
    assert "rt1_2" in tip and "at station SH_2 since 40.0 s" in tip


def test_the_shared_position_cases_in_the_browser(tiny):
    _, page = tiny
    got = page.evaluate(
        "cases => cases.map(c => FloorMap.positionAt(c.moves, c.start_cell, c.t))",
        POSITIONS["cases"],
    )
    for case, p in zip(POSITIONS["cases"], got, strict=True):
        assert p == pytest.approx(case["expected"], abs=1e-12), case["name"]
        assert tuple(p) == position_at(case["moves"], case["start_cell"], case["t"])


def test_a_failed_unit_turns_red_from_its_failure_on(pages):
    model, page = showing(pages, "fixed")
    (failure,) = model["failures"]
    cls = 'circle.mover[data-mover="rt1_1"]'
    seek(page, failure["at_s"] - 1.0)
    assert "failed" not in page.get_attribute(cls, "class").split()
    assert page.get_attribute('g.station[data-station="SH_1"]', "class") == "station working"
    seek(page, failure["at_s"])
    assert "failed" in page.get_attribute(cls, "class").split()
    assert "SH_1" not in stations_drawn(page)  # dissolved at the failure ...
    seek(page, 180.0)
    assert "SH_1-R1" in stations_drawn(page)  # ... and formed again with the spare
    assert page.evaluate("window.floorReplay.time()") == 180.0
    shot(page, "floor-local-fix.png")
