"""The operator page's holon rows offer each kind's commands, enabled only in a state that
allows them, and a station paused from its row shows PAUSED (headless Chromium against a
real server with the tiny case planned)."""

from __future__ import annotations

from support.browser import needs_chromium, open_page
from support.server import Server

pytestmark = needs_chromium


def test_each_row_offers_its_kinds_commands_as_its_state_allows(planned_server: Server):
    with planned_server.client() as c:
        c.post("/simulation/reset")
        op = c.get("/schedule").json()["operations"][0]
        assert c.put(
            "/simulation/time", json={"time_s": (op["start_s"] + op["end_s"]) / 2}
        ).is_success
    row = f"tr[data-holon='SH-{op['station']}']"
    with open_page(planned_server.url + "/") as page:
        page.wait_for_selector(f"{row} button.holon-pause:not([disabled])")
        names = page.locator(f"{row} button").all_text_contents()
        assert names == ["pause", "unpause", "resetup", "replan", "update_schedule"]
        for disabled in ("unpause", "resetup", "replan", "update_schedule"):
            assert page.locator(f"{row} button.holon-{disabled}").is_disabled()
        order = f"tr[data-holon='OH-{op['order']}-{op['assembly']}']"  # its assembly's
        assert page.locator(f"{order} button.holon-pause").is_enabled()
        assert page.locator("tr[data-kind='AssemblyEquipmentHolon'] button.holon-abort").count() > 0
        assert page.locator("tr[data-kind='SubAssemblyHolon'] button").count() == 0

        page.click(f"{row} button.holon-pause")
        page.wait_for_function(
            f"document.querySelector(\"{row} td.state\").textContent === 'PAUSED'"
        )
        page.wait_for_selector(f"{row} button.holon-unpause:not([disabled])")
        assert page.locator(f"{row} button.holon-pause").is_disabled()
