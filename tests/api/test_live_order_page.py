"""An order submitted on the operator page while the plan runs paced (issue 14), in headless
Chromium against a real server: the page's own order form posts it, the service plans it
live into the running execution, and the page, without being reloaded, draws the new
assembly's operations in the Gantt chart and lists the order with its progress. Nothing is
reset: the simulated time never goes back and every bar of what had begun stays where it
was drawn."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from support.browser import needs_chromium, open_page, shot
from support.server import Server, start_server, wait_job

pytestmark = needs_chromium

#: the drawn bars in simulated seconds: each bar's x and width mapped back through the
#: chart's own time axis (its tick lines and their labels), so that a longer horizon after
#: the re-plan, which rescales the chart, does not count as a move
DRAWN_BARS = """() => {
  const all = (sel) => [...document.querySelectorAll('#gantt-svg ' + sel)];
  const ticks = all('line.tick').map(l => Number(l.getAttribute('x1')));
  const labels = all('text.axis').map(t => Number(t.textContent));
  const k = (ticks[ticks.length - 1] - ticks[0]) / (labels[labels.length - 1] - labels[0]);
  const t = (x) => (x - ticks[0]) / k;
  const bars = {};
  for (const r of all('rect[data-op]')) {
    const x = Number(r.getAttribute('x')), w = Number(r.getAttribute('width'));
    bars[r.getAttribute('class') + ' ' + r.dataset.op] = [t(x), t(x + w), w];
  }
  return bars;
}"""
PUMP = {"assembly_type": "PUMP_TYPE_C_1", "quantity": 1}


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """The shipped example with its ORDER_1 and an ORDER_2 planned: two pumps."""
    srv = start_server(tmp_path_factory.mktemp("live-order-page"), plan_time_limit_s=3)
    try:
        with srv.client() as c:
            assert c.post("/knowledge/examples/pump-c1").status_code == 200
            order = {"id": "ORDER_2", "items": [PUMP]}
            r = c.post("/orders", json={"orders": [order], "optimization": {"time_limit_s": 3}})
            assert r.status_code == 202, r.text
            assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
        yield srv
    finally:
        srv.stop()


class Clock:
    """The simulation's status, read over and over from another thread while the test drives
    the page: every time and state seen, in order."""

    def __init__(self, server: Server) -> None:
        self.seen: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, args=(server,), daemon=True)

    def _watch(self, server: Server) -> None:
        with server.client() as c:
            while not self._stop.wait(0.05):
                s = c.get("/simulation").json()
                self.seen.append((s["time_s"], s["state"]))

    def __enter__(self) -> Clock:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def test_an_order_submitted_on_the_page_during_a_paced_run_is_drawn_live(served: Server):
    with open_page(served.url + "/") as page, served.client() as c:
        page.wait_for_function(
            "document.querySelectorAll('#gantt-svg rect.plan[data-op]').length === 30"
        )
        page.fill("#speed", "200")
        page.click("#sim-start")
        # some operations have executed: their executed bars are drawn
        page.wait_for_function("document.querySelectorAll('#gantt-svg rect.exec').length >= 2")
        events_before = c.get("/events", params={"limit": 10_000}).json()
        with Clock(served) as clock:
            page.wait_for_function("document.body.dataset.simulation === 'running'")
            before = page.evaluate(DRAWN_BARS)
            now_s = c.get("/simulation").json()["time_s"]
            shot(page, "operator-live-order-before.png", "#execution", "#orders")

            # the page's own form; it offers the next free order id
            assert page.input_value("#order-id") == "ORDER_3"
            page.fill("#time-limit", "2")
            page.select_option("#live-mode", "auto")
            page.click("#order-form button")
            page.wait_for_selector("#job[data-status='done']")
            assert "live auto" in page.text_content("#job")
            (assembly,) = c.get("/orders/ORDER_3").json()["assemblies"]
            schedule = c.get("/schedule").json()
            planned = {o["id"] for o in schedule["operations"] if o["assembly"] == assembly}
            assert len(planned) == 15  # a pump's operations

            # (a) the new assembly's operations are drawn in the Gantt chart
            page.wait_for_function(
                "n => document.querySelectorAll(`#gantt-svg rect.plan[data-op^='${n}-']`).length"
                " === 15",
                arg=assembly,
            )
            drawn = page.eval_on_selector_all(
                f"#gantt-svg rect.plan[data-op^='{assembly}-']", "els => els.map(e => e.dataset.op)"
            )
            assert set(drawn) == planned
            # (c) the orders panel lists the order with its progress
            row = page.locator("tr[data-order='ORDER_3']")
            row.wait_for()
            assert row.locator(".progress + span").text_content().endswith("/15")
            assert row.locator("td.state").text_content() in ("PLANNED", "IN_PROCESS")
            after = page.evaluate(DRAWN_BARS)
            shot(page, "operator-live-order-after.png", "#execution", "#orders")
        page.click("#sim-pause")

    # (b) not reset: the clock never went back, the run went on, the transitions stay
    times = [t for t, _ in clock.seen]
    assert len(times) > 10 and times == sorted(times)
    assert {state for _, state in clock.seen} <= {"running", "paused"}
    with served.client() as c:
        events = c.get("/events", params={"limit": 10_000}).json()
    assert events[: len(events_before)] == events_before
    # ... and what had begun before the order is drawn where it was: its planned bar, and
    # the executed bar of what had ended
    begun = {k: v for k, v in before.items() if k.startswith("exec ") or v[0] < now_s}
    assert len(begun) >= 4
    for key, (start, end, width) in begun.items():
        assert after[key][0] == pytest.approx(start, abs=1e-3), key
        if width > 1 and after[key][2] > 1:  # a bar narrower than a pixel is drawn 1 px wide
            assert after[key][1] == pytest.approx(end, abs=1e-3), key
