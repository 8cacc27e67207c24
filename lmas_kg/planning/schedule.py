"""The planner's answer as domain objects, and its JSON form (docs/planning.md).

One schedule is stored in the plan graph and served as JSON; this module is the single
place that knows the JSON's shape.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

Cell = tuple[int, int]


@dataclass
class PlannedStation:
    id: str
    station_type: str
    cell: Cell
    equipment: list[str]
    setup_start_s: float
    ready_s: float
    dissolve_s: float
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class PlannedOperation:
    id: str
    assembly: str
    order: str
    operation_type: str
    station: str
    start_s: float
    end_s: float


@dataclass
class PlannedTransport:
    assembly: str
    transporter: str
    from_cell: Cell
    to_cell: Cell
    start_s: float
    end_s: float


@dataclass
class PlannedMove:
    equipment: str
    station: str
    from_cell: Cell
    to_cell: Cell
    start_s: float
    end_s: float


@dataclass
class OrderOutcome:
    """What the plan means for one order: completion (latest end of its operations), its
    due date, lateness = completion − due, tardiness = max(0, lateness), its priority."""

    order: str
    planned_completion_s: float
    latest_finish_s: float | None
    lateness_s: float | None
    tardiness_s: float  # 0 without a due date
    priority: int


@dataclass
class Schedule:
    case: str
    status: str  # optimal | feasible | infeasible | timeout
    makespan_s: float | None
    lower_bound_s: float | None
    gap: float | None
    solve_time_s: float
    solver: dict[str, str]
    objective: str = "makespan"
    stations: list[PlannedStation] = field(default_factory=list)
    operations: list[PlannedOperation] = field(default_factory=list)
    transports: list[PlannedTransport] = field(default_factory=list)
    equipment_moves: list[PlannedMove] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    # the objective's value and proven bound (seconds), and every order's outcome; None
    # and empty in schedules written before they existed
    objective_value: float | None = None
    objective_bound: float | None = None
    orders: list[OrderOutcome] = field(default_factory=list)

    def objective_json(self) -> dict[str, Any]:
        """The objective's figures and the per-order outcomes (absent in old schedules)."""
        out: dict[str, Any] = {}
        if self.objective_value is not None:
            out["objective_value"] = self.objective_value
        if self.objective_bound is not None:
            out["objective_bound"] = self.objective_bound
        if self.orders:
            out["orders"] = [asdict(o) for o in self.orders]
        return out

    def with_objective_json(self, obj: dict[str, Any]) -> Schedule:
        """Take the fields of `objective_json` out of `obj` (e.g. `extra`) into this one."""
        self.objective_value = obj.pop("objective_value", self.objective_value)
        self.objective_bound = obj.pop("objective_bound", self.objective_bound)
        orders = obj.pop("orders", None)
        if orders is not None:
            self.orders = [OrderOutcome(**o) for o in orders]
        return self

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "case": self.case,
            "status": self.status,
            "objective": self.objective,
            "makespan_s": self.makespan_s,
            "lower_bound_s": self.lower_bound_s,
            "gap": self.gap,
            "solve_time_s": self.solve_time_s,
            "solver": dict(self.solver),
            "stations": [_station_json(s) for s in self.stations],
            "operations": [asdict(o) for o in self.operations],
            "transports": [_cells_to_lists(asdict(t)) for t in self.transports],
            "equipment_moves": [_cells_to_lists(asdict(m)) for m in self.equipment_moves],
        }
        return out | self.objective_json() | self.extra

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> Schedule:
        known = {
            "case", "status", "objective", "makespan_s", "lower_bound_s", "gap",
            "solve_time_s", "solver", "stations", "operations", "transports",
            "equipment_moves",
        }  # fmt: skip
        sched = cls(
            case=obj.get("case", ""),
            status=obj.get("status", "feasible"),
            objective=obj.get("objective", "makespan"),
            makespan_s=obj.get("makespan_s"),
            lower_bound_s=obj.get("lower_bound_s"),
            gap=obj.get("gap"),
            solve_time_s=float(obj.get("solve_time_s", 0.0)),
            solver=dict(obj.get("solver", {})),
            stations=[_station_from_json(s) for s in obj.get("stations", [])],
            operations=[PlannedOperation(**o) for o in obj.get("operations", [])],
            transports=[PlannedTransport(**_cells_to_tuples(t)) for t in obj.get("transports", [])],
            equipment_moves=[
                PlannedMove(**_cells_to_tuples(m)) for m in obj.get("equipment_moves", [])
            ],
            extra={k: v for k, v in obj.items() if k not in known},
        )
        return sched.with_objective_json(sched.extra)

    def write(self, path: Path) -> None:
        path.write_text(json.dumps(self.to_json(), indent=1) + "\n", encoding="utf-8")

    @classmethod
    def read(cls, path: Path) -> Schedule:
        return cls.from_json(json.loads(path.read_text(encoding="utf-8")))


_STATION_KEYS = {
    "id", "station_type", "cell", "equipment", "setup_start_s", "ready_s", "dissolve_s",
}  # fmt: skip


def _station_json(s: PlannedStation) -> dict[str, Any]:
    out = asdict(s)
    extra: dict[str, Any] = out.pop("extra")
    out["cell"] = list(s.cell)
    return out | extra


def _station_from_json(obj: dict[str, Any]) -> PlannedStation:
    known = {k: obj[k] for k in _STATION_KEYS}
    known["cell"] = tuple(known["cell"])
    return PlannedStation(**known, extra={k: v for k, v in obj.items() if k not in _STATION_KEYS})


def _cells_to_lists(d: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if k.endswith("_cell") else v for k, v in d.items()}


def _cells_to_tuples(d: dict[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if k.endswith("_cell") else v for k, v in d.items()}
