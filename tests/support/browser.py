"""Headless Chromium for the operator-page tests and the page benchmark (Debian's chromium,
driven by Playwright). Screenshots go to a temporary folder, or to docs/screenshots/ when
LMAS_SCREENSHOTS=docs (how the ones in docs/ were made)."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from playwright import sync_api

from support.paths import ROOT

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# `make test` installs Debian's chromium where it may (root, as on CI); on CI it must be there.
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None and not os.environ.get("CI"),
    reason="Debian's chromium is not installed (apt-get install chromium)",
)
SHOTS = (
    ROOT / "docs" / "screenshots"
    if os.environ.get("LMAS_SCREENSHOTS") == "docs"
    else Path(tempfile.mkdtemp(prefix="lmas-screenshots-"))
)
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--no-first-run",
]


@contextmanager
def open_page(url: str, *, width: int = 1400, height: int = 1000) -> Iterator[sync_api.Page]:
    """A page at `url`; on leaving, the page must not have thrown a JavaScript error, and no
    request may have gone to another host than the server's."""
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        page = browser.new_context(viewport={"width": width, "height": height}).new_page()
        page.set_default_timeout(60_000)
        errors: list[str] = []
        outside: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        origin = url.split("/", 3)[:3]
        page.on(
            "request",
            lambda r: None if r.url.split("/", 3)[:3] == origin else outside.append(r.url),
        )
        page.goto(url)
        try:
            yield page
        finally:
            browser.close()
        assert errors == [], errors
        assert outside == [], outside


def shot(page: sync_api.Page, name: str, *selectors: str) -> Path:
    """A screenshot of the whole page, or of the element `selector` only, or of the smallest
    rectangle holding all the `selectors`' elements."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    path = SHOTS / name
    if not selectors:
        page.screenshot(path=str(path), full_page=True)
    elif len(selectors) == 1:
        page.locator(selectors[0]).screenshot(path=str(path))
    else:
        page.screenshot(path=str(path), full_page=True, clip=_around(page, selectors))
    return path


def _around(page: sync_api.Page, selectors: tuple[str, ...]) -> sync_api.FloatRect:
    """The rectangle in page coordinates around the elements, as `clip` takes it."""
    boxes = page.evaluate(
        "sels => sels.map(s => { const r = document.querySelector(s).getBoundingClientRect();"
        " return [r.left + scrollX, r.top + scrollY, r.right + scrollX, r.bottom + scrollY]; })",
        list(selectors),
    )
    left, top = min(b[0] for b in boxes), min(b[1] for b in boxes)
    right, bottom = max(b[2] for b in boxes), max(b[3] for b in boxes)
    return {"x": left, "y": top, "width": right - left, "height": bottom - top}
