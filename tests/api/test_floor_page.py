"""The operator page's shop floor, orders panel, holon detail and planning curve in headless
Chromium against a real server: the map draws every cell, follows a paced run pushed by the
server, shows every station only inside its window, puts a unit on its path, turns a failed
unit red, and the scrub bar to t = 0 shows the initial positions. No request leaves the
server (`open_page` checks every one)."""

from __future__ import annotations

import pytest

from lmas_kg.reporting.floor import position_at
from support.browser import needs_chromium, open_page, shot
from support.floor import on_l_path
from support.server import Server, start_server, wait_for, wait_job

pytestmark = needs_chromium

MOVER = 'circle.mover[data-mover="{}"]'


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory):
    """A server with the shipped example planned (its ORDER_1, two pumps with ORDER_2)."""
    srv = start_server(tmp_path_factory.mktemp("floor-page"), plan_time_limit_s=3)
    try:
        with srv.client() as c:
            assert c.post("/knowledge/examples/pump-c1").status_code == 200
            order = {
                "orders": [
                    {
                        "id": "ORDER_2",
                        "items": [{"assembly_type": "PUMP_TYPE_C_1", "quantity": 1}],
                        "latest_finish_s": 1000.0,
                    }
                ],
                "optimization": {"time_limit_s": 3},
            }
            r = c.post("/orders", json=order)
            assert r.status_code == 202, r.text
            assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def page(served: Server):
    with open_page(served.url + "/") as page:
        page.wait_for_selector("#floor-svg")
        yield page


def floor(served: Server) -> dict:
    with served.client() as c:
        return c.get("/floor").json()


def seek(page, t: float) -> None:
    """Drag the scrub bar to t (without letting go: the page draws what it holds)."""
    page.eval_on_selector(
        "#scrub", "(e, t) => { e.value = String(t); e.dispatchEvent(new Event('input')); }", t
    )
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


def drawn_position(page, mover: str) -> tuple[float, float]:
    node = page.locator(MOVER.format(mover))
    return float(node.get_attribute("data-x")), float(node.get_attribute("data-y"))


def stations_drawn(page) -> set[str]:
    return set(page.eval_on_selector_all("g.station", "els => els.map(e => e.dataset.station)"))


def test_the_map_draws_every_cell_of_the_case(page, served):
    model = floor(served)
    cells = page.eval_on_selector_all("rect.cell", "els => els.map(e => e.dataset.cell)")
    assert sorted(cells) == sorted(f"{c['cell'][0]},{c['cell'][1]}" for c in model["grid"]["cells"])
    assert page.query_selector("#floor-legend") is not None
    assert page.locator("#curve-svg path.incumbent").count() == 1
    shot(page, "operator-planning-curve.png", "#order")


def test_a_paced_run_is_pushed_to_the_map_the_holons_and_the_orders(page, served):
    page.fill("#speed", "40")
    page.click("#sim-start")
    # a unit leaves the resource area: its drawn position changes while the run is paced
    with served.client() as c:
        plan = c.get("/schedule").json()
    first = next(m["equipment"] for m in plan["equipment_moves"] if m["from_cell"] != m["to_cell"])
    start = drawn_position(page, first)
    page.wait_for_function(
        "([sel, x, y]) => { const n = document.querySelector(sel);"
        " return n && (Number(n.dataset.x) !== x || Number(n.dataset.y) !== y); }",
        arg=[MOVER.format(first), *start],
    )
    # transitions are pushed: holon rows change and the push latency is measured
    page.wait_for_function("window.lmasPushLatencies.length > 3")
    page.wait_for_selector("tr[data-order='ORDER_1'] td.projected")
    page.wait_for_function(
        "Number(document.querySelector(\"tr[data-order='ORDER_1'] .progress div\").style.width"
        ".replace('%', '')) > 0"
    )
    assert "late" in page.text_content("tr[data-order='ORDER_2'] td.lateness")
    shot(page, "operator-floor-mid-run.png", "#floor")
    shot(page, "operator-orders.png", "#orders")


def test_the_holon_detail_shows_history_schedule_and_commands(page):
    page.click("tr[data-holon='OH-ORDER_1-AH-0'] td.state")
    page.wait_for_selector("#holon-detail:not([hidden])")
    page.wait_for_function("document.querySelectorAll('#detail-history tr').length >= 1")
    assert page.locator("#detail-schedule tr").count() >= 15  # its pump's operations
    page.wait_for_selector("#detail-commands button[data-command='pause']")
    page.click("#detail-commands button[data-command='pause']")
    page.wait_for_function(
        "document.querySelector(\"tr[data-holon='OH-ORDER_1-AH-0'] td.state\").textContent"
        " === 'PAUSED'"
    )
    page.wait_for_selector("#detail-commands button[data-command='unpause']")
    page.click("#detail-commands button[data-command='unpause']")
    page.click("#detail-close")


def test_after_the_run_each_station_is_drawn_only_inside_its_window(page, served):
    with served.client() as c:
        c.post("/simulation/start", json={"paced": False})
        wait_for(lambda: c.get("/simulation").json()["state"] == "finished", timeout_s=60)
    page.wait_for_function("document.body.dataset.simulation === 'finished'")
    model = floor(served)
    page.wait_for_function(
        "n => Number(document.querySelector('#scrub').max) >= n", arg=model["horizon_s"] - 1
    )
    assert model["stations"]
    for s in model["stations"]:
        start, end = s["setup_start_s"], s["dissolve_s"]
        seek(page, (start + end) / 2)
        assert s["id"] in stations_drawn(page), (s["id"], "inside")
        for t in (start - 1.0, end + 1.0):
            if t >= 0:
                seek(page, t)
                assert s["id"] not in stations_drawn(page), (s["id"], t)


def test_a_unit_is_drawn_on_its_path_between_the_right_cells(page, served):
    model = floor(served)
    checked = 0
    for mover in model["movers"]:
        for m in mover["moves"]:
            if m["from_cell"] == m["to_cell"] or m["end_s"] <= m["start_s"]:
                continue
            t = (m["start_s"] + m["end_s"]) / 2
            seek(page, t)
            p = drawn_position(page, mover["id"])
            assert p == pytest.approx(position_at(mover["moves"], mover["start_cell"], t), abs=1e-6)
            assert on_l_path(m["from_cell"], m["to_cell"], p), (mover["id"], t, p)
            checked += 1
    assert checked >= 5


def test_the_scrub_bar_to_zero_replays_to_the_initial_positions(page, served):
    page.eval_on_selector(
        "#scrub",
        "e => { e.value = '0'; e.dispatchEvent(new Event('input'));"
        " e.dispatchEvent(new Event('change')); }",
    )
    page.wait_for_function("document.querySelector('#sim-state').textContent.startsWith('paused')")
    with served.client() as c:
        assert c.get("/simulation").json()["time_s"] == 0.0
    model = floor(served)
    for mover in model["movers"]:
        assert drawn_position(page, mover["id"]) == tuple(mover["start_cell"]), mover["id"]


def test_a_failure_injected_from_the_page_turns_its_unit_red(page, served):
    with served.client() as c:
        plan = c.get("/schedule").json()
        station = next(s for s in plan["stations"] if "rt1_1" in s["equipment"])
        op = next(o for o in plan["operations"] if o["station"] == station["id"])
        c.put("/simulation/time", json={"time_s": (op["start_s"] + op["end_s"]) / 2})
    page.click("#scrub-live")
    page.select_option("#fail-unit", "rt1_1")
    page.select_option("#fail-strategy", "LOCAL_FIX")
    page.click("#disruption-form button")
    page.wait_for_function(
        "document.querySelector('#disruption-status').textContent.includes('injected')"
    )
    page.click("#sim-start")  # it fails when its running operation ends (SA21)
    page.wait_for_selector(MOVER.format("rt1_1") + ".failed")
    page.wait_for_selector("tr[data-disruption='1']")
    shot(page, "operator-floor-failure.png", "#floor")
