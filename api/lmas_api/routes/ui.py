"""The operator page (the thesis's user interface holon, 5.2.1): server-rendered HTML and
one small script; everything it shows comes from the REST API. No CDN: works offline."""

from __future__ import annotations

import html
from functools import cache
from pathlib import Path
from string import Template

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

from lmas_api.deps import ServiceDep, SettingsDep

router = APIRouter(tags=["operator page"])

TEMPLATES = Path(__file__).resolve().parent.parent / "templates"


@cache
def _template(name: str) -> Template:
    return Template((TEMPLATES / name).read_text(encoding="utf-8"))


def _options(values: list[str]) -> str:
    return "\n".join(f'<option value="{html.escape(v)}">{html.escape(v)}</option>' for v in values)


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
def operator_page(service: ServiceDep, settings: SettingsDep) -> HTMLResponse:
    """The operator page."""
    page = _template("index.html").substitute(
        example_options=_options(service.examples()),
        benchmark_options=_options(service.benchmark_cases()),
        token_required="true" if settings.token else "false",
    )
    return HTMLResponse(page)
