"""The optimisation history (R30–R32): for every planning run, a folder holding the raw
input, the parsed model data, the solution and, when the case asks for it, the completion
graph (a Gantt chart of stations and transporters)."""

from __future__ import annotations

import json
from dataclasses import asdict, is_dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.schedule import Schedule


def _jsonable(obj: Any) -> Any:
    if is_dataclass(obj) and not isinstance(obj, type):
        return _jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [_jsonable(v) for v in obj]
    return obj


def save_history(root: Path, case: Case, model: Any, schedule: Schedule) -> Path:
    """Write one run's record under `root/<case>-<UTC timestamp>/` and return that folder."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
    folder = root / f"{case.name}-{stamp}"
    case.write(folder / "input")
    (folder / "model.json").write_text(json.dumps(_jsonable(model), indent=1) + "\n")
    schedule.write(folder / "schedule.json")
    if case.orders.optimization.completion_graph:
        from lmas_kg.reporting.gantt import gantt_png

        gantt_png(schedule, folder / "completion_graph.png")
    return folder
