"""Request and response models of the REST API (the storage is the knowledge graph's).

The content of the input files is typed loosely on purpose: its shape is checked by the
domain (`lmas_kg.knowledge.json_shape` and SHACL), which lists every violation at once.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

# -- problems ---------------------------------------------------------------------------


class ViolationOut(BaseModel):
    file: str
    location: str
    rule: str
    message: str


class Problem(BaseModel):
    """RFC 9457 problem details, with the violations that made the input invalid."""

    type: str
    title: str
    status: int
    detail: str
    instance: str | None = None
    violations: list[ViolationOut] = []


def problems(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` for problem-details answers with these status codes."""
    return {code: {"model": Problem, "content": {"application/problem+json": {}}} for code in codes}


#: what any resource may answer besides success: a body it cannot read (400), a missing
#: token (401), an unknown id (404), a conflicting state (409), a too-large body (413), an
#: invalid input (422)
PROBLEMS = problems(400, 401, 404, 409, 413, 422)

# -- knowledge --------------------------------------------------------------------------


class KnowledgeFiles(BaseModel):
    """The seven input files of a case, each as its JSON content (inputs.md)."""

    model_config = ConfigDict(extra="allow", populate_by_name=True)

    shop_floor: Any = Field(None, alias="shop_floor.json")
    part_type: Any = Field(None, alias="part_type.json")
    assembly_type: Any = Field(None, alias="assembly_type.json")
    assembly_equipment_type: Any = Field(None, alias="assembly_equipment_type.json")
    station_type: Any = Field(None, alias="station_type.json")
    assembly_equipment: Any = Field(None, alias="assembly_equipment.json")
    customer_order: Any = Field(None, alias="customer_order.json")

    def files(self) -> dict[str, Any]:
        return self.model_dump(by_alias=True, exclude_unset=True)


class KnowledgeSummary(BaseModel):
    case: str
    shop_floor: str
    part_types: int
    assembly_types: list[str]
    equipment_types: int
    station_types: int
    equipment_units: int
    orders: list[str]
    assemblies: int


class ExampleList(BaseModel):
    examples: list[str]
    benchmark_cases: list[str]


class GenerateRequest(BaseModel):
    model_config = ConfigDict(strict=True)

    case: str = Field(description="a benchmark case id of thesis tables 13/14, e.g. l1 or h3")
    seed: int = Field(0, ge=0)


# -- orders and jobs ----------------------------------------------------------------------


class CustomerOrders(BaseModel):
    """The content of a customer_order.json: `orders`, optionally `optimization`."""

    model_config = ConfigDict(
        extra="allow",
        json_schema_extra={
            "example": {
                "orders": [
                    {
                        "id": "ORDER_2",
                        "customer": "ACME Pumps",
                        "items": [{"assembly_type": "PUMP_TYPE_C_1", "quantity": 1}],
                    }
                ],
                "optimization": {"time_limit_s": 10},
            }
        },
    )

    orders: Any = None


class Progress(BaseModel):
    elapsed_s: float
    incumbent_s: float | None
    bound_s: float | None
    gap: float | None
    phase: str
    solutions: int


class PlanResult(BaseModel):
    status: str
    makespan_s: float | None
    lower_bound_s: float | None
    gap: float | None
    solve_time_s: float
    reasons: Any = None


class JobOut(BaseModel):
    id: str
    status: str = Field(description="queued | running | done | failed | superseded")
    orders: list[str]
    assemblies: list[str]
    created_at: str
    started_at: str | None
    finished_at: str | None
    progress: Progress | None
    result: PlanResult | None
    error: str | None
    notes: list[str]


class OrderAccepted(BaseModel):
    job: JobOut
    orders: list[str]
    assemblies: list[str]
    replayed: bool = Field(description="a repeated request with the same Idempotency-Key")


class OrderOut(BaseModel):
    id: str
    status: str = Field(description="accepted | planning | planned | failed | a holon state")
    order: dict[str, Any]
    assemblies: list[str]
    job: str | None
    holon: str | None


# -- holons, snapshot, simulation, events -------------------------------------------------------


class EventOut(BaseModel):
    sequence: int
    time_s: float
    holon: str | None
    from_: str | None = Field(None, alias="from")
    to: str
    cause: str | None

    model_config = ConfigDict(populate_by_name=True)


class HolonOut(BaseModel):
    holon: str
    kind: str
    id: str
    controls: str | None
    state: str | None
    location: str | None
    since_s: float | None
    events: list[EventOut] | None = None


class SimulationStatus(BaseModel):
    state: str = Field(description="idle | running | paused | finished")
    time_s: float
    speed: float | None = Field(description="simulated s per wall s; null: as fast as possible")
    configured: bool
    finished: bool
    transitions: int
    error: str | None


class Snapshot(BaseModel):
    time_s: float
    simulation: SimulationStatus
    last_event: int
    holons: list[HolonOut]


class SimulationStart(BaseModel):
    model_config = ConfigDict(strict=True, allow_inf_nan=False)

    speed: float | None = Field(None, gt=0, description="simulated s per wall s")
    paced: bool = Field(True, description="false: run as fast as possible")


class SimulationTime(BaseModel):
    model_config = ConfigDict(strict=True, allow_inf_nan=False)

    time_s: float = Field(ge=0)


# -- disruptions ------------------------------------------------------------------------------


class DisruptionRequest(BaseModel):
    """A failure to inject: which equipment unit, when, and the strategy asked for."""

    model_config = ConfigDict(
        allow_inf_nan=False,
        json_schema_extra={"example": {"unit": "rt1_2", "at": None, "strategy": "AUTO"}},
    )

    unit: str = Field(min_length=1, description="an equipment unit id, e.g. rt1_2")
    at: float | str | None = Field(
        None,
        description='null or "now": now; seconds (or "t=SECONDS"): at that simulated time; '
        "an operation id (e.g. AH-0-OP-A_1_9): at the end of that operation",
    )
    strategy: str = Field("AUTO", description="LOCAL_FIX | REORGANIZATION | AUTO")


class DisruptionOut(BaseModel):
    """A failure and how the switch mechanism holon handled it (execution.json's
    `disruptions` entries), with its status: armed | waiting (the operation on the unit's
    station finishes first) | handling | handled."""

    model_config = ConfigDict(extra="allow")

    id: int
    status: str
    unit: str
    station: str | None
    at_s: float | None
    strategy: str | None = Field(description="as applied: LOCAL_FIX | REORGANIZATION")
    chosen_by: str = Field(description="operator | auto")
    predicted: dict[str, float | None] | None
    handling_duration_s: float | None
    replacement: str | None
    requested: str
    at_operation_end: str | None
    requested_at_s: float
