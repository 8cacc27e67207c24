"""Every VDA 5050 message is checked against the official JSON schemas (VDA, MIT licence,
shipped beside this module in `schemas/`).

`jsonschema` is the reference implementation of JSON Schema in Python: it understands the
draft the schemas declare (2020-12) and names the failing path and keyword of every error,
which is what a log line about a bad message needs.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from jsonschema import Draft202012Validator
from jsonschema.exceptions import ValidationError

SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"
TOPICS = ("order", "instantActions", "state", "connection", "factsheet", "visualization")


@cache
def _validator(topic: str) -> Draft202012Validator:
    if topic not in TOPICS:
        raise ValueError(f"unknown VDA 5050 topic {topic!r}; one of {', '.join(TOPICS)}")
    schema = json.loads((SCHEMA_DIR / f"{topic}.schema.json").read_text(encoding="utf-8"))
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def _describe(error: ValidationError) -> str:
    path = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.path)
    return f"{path}: {error.validator} ({error.message})"


def validate(topic: str, payload: Any) -> list[str]:
    """Every schema violation of `payload` on `topic`, as `<JSON path>: <rule> (<why>)`;
    empty when valid. The path is `$` for the message itself, e.g. `$.nodes[0].released`."""
    errors = sorted(_validator(topic).iter_errors(payload), key=lambda e: list(map(str, e.path)))
    return [_describe(e) for e in errors]
