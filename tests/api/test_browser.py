"""The operator page in headless Chromium (Debian's chromium, driven by Playwright): load a
case, submit an order, see the planner finish and the Gantt chart render, start the
simulation and see a holon change state, pause an order. Screenshots go to a temporary folder,
or to docs/screenshots/ when LMAS_SCREENSHOTS=docs (how the ones in docs/ were made)."""

from __future__ import annotations

import pytest

from support.browser import needs_chromium, open_page, shot
from support.server import Server, start_server

pytestmark = needs_chromium


@pytest.fixture(scope="module")
def ui_server(tmp_path_factory: pytest.TempPathFactory):
    srv = start_server(tmp_path_factory.mktemp("ui"), plan_time_limit_s=4)
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def page(ui_server: Server):
    with open_page(ui_server.url + "/") as page:
        yield page


def test_operator_page_case_order_gantt_and_holons(page):
    # 1. load a shipped example by name
    page.select_option("#example", "pump-c1")
    page.click("#example-form button")
    page.wait_for_function(
        "document.querySelector('#case-summary').textContent.includes('PUMP_TYPE_C_1')"
    )
    assert page.input_value("#order-id") == "ORDER_2"  # ORDER_1 comes with the example

    # 2. submit an order and watch the planner's progress until the job is done
    page.fill("#time-limit", "3")
    page.click("#order-form button")
    page.wait_for_selector("#job[data-status='running'], #job[data-status='done']")
    page.wait_for_selector("#job[data-status='done']")
    assert "makespan" in page.text_content("#job")

    # 3. the Gantt chart of the plan renders
    page.wait_for_selector("#gantt-svg rect.plan")
    assert page.locator("#gantt-svg rect.plan").count() >= 30  # 2 pumps x 15 operations
    shot(page, "operator-planned.png")

    # 4. start the paced simulation: holons appear and change state, executed bars grow
    page.fill("#speed", "200")
    page.click("#sim-start")
    row = page.locator("tr[data-holon='OH-ORDER_1-AH-0'] td.state")
    row.wait_for()
    # The holon is created PLANNED; on a slow machine its first drawn state may already be the
    # next one, so the test waits for IN_PROCESS instead of for "any change" (which could be DONE).
    assert row.text_content() in ("PLANNED", "IN_PROCESS")
    page.wait_for_function(
        "document.querySelector(\"tr[data-holon='OH-ORDER_1-AH-0'] td.state\").textContent"
        " === 'IN_PROCESS'"
    )

    # 5. pause an order holon from its row, then the whole simulation
    page.click("tr[data-holon='OH-ORDER_1-AH-0'] button.holon-pause")
    page.wait_for_function(
        "document.querySelector(\"tr[data-holon='OH-ORDER_1-AH-0'] td.state\").textContent"
        " === 'PAUSED'"
    )
    page.click("tr[data-holon='OH-ORDER_1-AH-0'] button.holon-unpause")
    page.wait_for_selector("#gantt-svg rect.exec")
    page.wait_for_selector("#gantt-now", state="attached")
    shot(page, "operator-executing.png")
    page.click("#sim-pause")
    page.wait_for_function("document.body.dataset.simulation === 'paused'")
    shot(page, "operator-paused.png")

    # 6. failure injection from the page: station equipment only
    assert page.locator("#disruption-form fieldset").get_attribute("disabled") is None
    offered = page.locator("#fail-unit option").all_text_contents()
    assert "rt1_1" in offered and "TRANSPORTER_1" not in offered
    page.select_option("#fail-unit", "rt1_1")
    page.select_option("#fail-strategy", "LOCAL_FIX")
    page.click("#disruption-form button")
    page.wait_for_function(
        "document.querySelector('#disruption-status').textContent.includes('injected')"
    )
    page.wait_for_selector("tr[data-disruption='1']")
    shot(page, "operator-disruption.png")


def test_violations_are_shown_to_the_operator(page):
    page.fill("#order-id", "ORDER_1")  # already stored
    page.click("#order-form button")
    page.wait_for_selector("#job.error")
    assert "order-id-new" in page.text_content("#job")


def test_api_docs_render_without_internet(page, ui_server: Server):
    """Swagger UI at /docs comes from the server itself (no CDN): every request the page
    makes goes to the server, and the operations of the OpenAPI document are listed."""
    requested: list[str] = []
    page.on("request", lambda r: requested.append(r.url))
    page.goto(ui_server.url + "/docs")
    page.wait_for_selector(".opblock-tag")
    assert page.locator(".opblock").count() >= 20
    assert "/orders" in page.text_content("#swagger-ui")
    outside = [u for u in requested if not u.startswith(ui_server.url)]
    assert outside == [], outside
    shot(page, "api-docs.png")
