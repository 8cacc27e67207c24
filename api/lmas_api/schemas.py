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
    state: str | None = None  # a refused holon command: the holon's state
    allowed: list[str] | None = None  # ... and the commands it accepts now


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
    incumbent_by: str | None = Field(None, description="the engine that found the incumbent")
    bound_by: str | None = Field(None, description="the lower bound that holds")


class LiveReplan(BaseModel):
    mode: str = Field(description="replan | insert | append | auto")
    chosen: str | None = Field(
        None, description="the mode whose plan was put in force (`auto`: the better)"
    )
    predicted: dict[str, list[float]] | None = Field(
        None, description="`auto`: each mode's objective key (its figures, the better lower)"
    )
    objective_value: float | None = Field(
        None, description="the plan's figure: weighted tardiness, else makespan"
    )
    now_s: float = Field(description="the execution's time when the state was taken")
    commit_s: float = Field(description="t_c: what starts before it kept its plan")
    charge_s: float = Field(description="simulated seconds charged for the planning")
    planning_wall_s: float
    attempts: int = Field(description="re-plans needed (a paced run passed t_c meanwhile)")
    makespan_s: float | None
    churn: int | None


class PlanResult(BaseModel):
    status: str
    makespan_s: float | None
    lower_bound_s: float | None
    gap: float | None
    solve_time_s: float
    reasons: Any = None
    live: LiveReplan | None = Field(
        None, description="planned into the running execution (orders during a run)"
    )
    churn: int | None = Field(
        None,
        description="live re-plans: not-yet-started operations that changed station, units "
        "or start by more than 60 s",
    )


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


class CurvePoint(BaseModel):
    elapsed_s: float
    incumbent_s: float | None
    bound_s: float | None
    gap: float | None
    phase: str


class PlanningInput(BaseModel):
    case: str
    orders: list[str]
    time_limit_s: float
    threads: int


class PlanningModel(BaseModel):
    """The size of what was planned and, once done, what the search reported (null where
    it did not say)."""

    operations: int
    assemblies: int
    station_kinds: int
    units: int = Field(description="equipment units other than transporters")
    transporters: int
    engine: str | None = None
    restarts: int | None = None
    slots: int | None = Field(None, description="the CP model's station slots")
    variables: int | None = None
    constraints: int | None = None
    first_solution_s: float | None = None
    best_solution_s: float | None = None
    bounds: dict[str, float] | None = Field(None, description="each lower bound's value")
    notes: list[str] = []


class PlanningSolution(BaseModel):
    status: str
    makespan_s: float | None
    lower_bound_s: float | None
    gap: float | None
    solve_time_s: float


class PlanningHistory(BaseModel):
    """A planning job's history (R30-R32); `input`, `model` and `solution` are null and
    `curve` empty until it is planned."""

    job: str
    status: str
    started_at: str | None
    finished_at: str | None
    input: PlanningInput | None
    model: PlanningModel | None
    solution: PlanningSolution | None
    curve: list[CurvePoint] = Field(
        description="the progress reports, deduplicated, at most 300, ending with the solution"
    )


class OrderAccepted(BaseModel):
    job: JobOut
    orders: list[str]
    assemblies: list[str]
    replayed: bool = Field(description="a repeated request with the same Idempotency-Key")


class OrderProgress(BaseModel):
    """How far an order is (R24/R25); the planned figures are null until it is planned."""

    operations: int | None
    operations_done: int | None
    planned_completion_s: float | None = Field(description="the latest planned end")
    projected_completion_s: float | None = Field(
        description="the executed completion once all is done; before: the latest of the "
        "planned completion plus the largest start delay so far, now plus the longest "
        "remaining processing, and the latest executed end"
    )
    latest_finish_s: float | None = Field(description="the order's due date")
    lateness_s: float | None = Field(description="projected completion - latest finish")
    tardiness_s: float | None = Field(description="max(0, lateness)")


class OrderOut(BaseModel):
    id: str
    status: str = Field(description="accepted | planning | planned | failed | a holon state")
    order: dict[str, Any]
    assemblies: list[str]
    job: str | None
    holons: list[str] = Field(
        description="its order holons, one per assembly (empty until an execution runs)"
    )
    progress: OrderProgress
    changes: list[dict[str, Any]] = Field(
        default_factory=list,
        description="its changes (cancel, update), oldest first: seq, kind, who, recorded_at "
        "(wall time), at_s (simulated time, null when no run was under way), change",
    )


class OrderChanged(BaseModel):
    """The answer to a cancel or an update of an order."""

    order: str
    change: dict[str, Any] = Field(description="the change as recorded (as in `changes`)")
    removed: list[str] | None = Field(None, description="a cancel's assemblies left out")
    kept: list[str] | None = Field(None, description="a cancel's begun assemblies, finished")
    note: str | None = Field(None, description="what a cancel did, in words")
    live: dict[str, Any] | None = Field(
        None, description="the live re-plan a cancel during a run put in force"
    )
    job: dict[str, Any] | None = Field(None, description="the planning job queued, if any")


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


class TransitionOut(BaseModel):
    """One state transition of a holon's history."""

    sequence: int
    time_s: float
    from_: str | None = Field(None, alias="from")
    to: str
    cause: str | None

    model_config = ConfigDict(populate_by_name=True)


class PlannedActivity(BaseModel):
    kind: str = Field(description="operation | setup | move | transport")
    id: str | None = Field(description="the operation's id; null for the others")
    station: str | None
    start_s: float
    end_s: float


class HolonCommand(BaseModel):
    name: str = Field(
        description="pause | unpause | replan | update_schedule (order holons); pause | "
        "unpause | resetup | replan | update_schedule (station holons); abort (equipment)"
    )
    method: str
    path: str


#: holon class (e.g. StationHolon) -> state (e.g. IDLE) -> the commands that state allows
HolonCommandTable = dict[str, dict[str, list[str]]]


class HolonDetail(HolonOut):
    """A holon with its whole history, its part of the plan in force and the commands its
    current state allows."""

    history: list[TransitionOut]
    schedule: list[PlannedActivity]
    commands: list[HolonCommand]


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


class EquipmentUnitIn(BaseModel):
    """One unit, as an entry of assembly_equipment.json (inputs.md): checked as the file is."""

    model_config = ConfigDict(
        extra="allow",
        json_schema_extra={"example": {"id": "rt2_2", "equipment_type": "rt2", "location": [0, 0]}},
    )

    id: Any = None
    equipment_type: Any = None
    location: Any = None


class MaintenanceRequest(BaseModel):
    """A maintenance window in simulated seconds: `from_s` (omitted: now) to `until_s`."""

    model_config = ConfigDict(
        extra="allow", json_schema_extra={"example": {"from_s": 300.0, "until_s": 900.0}}
    )

    from_s: Any = None
    until_s: Any = None


class EquipmentChangeOut(BaseModel):
    """One equipment change as recorded (a hol:EquipmentChange event)."""

    seq: int
    unit: str
    kind: str = Field(description="added | maintenance | returned")
    at_s: float = Field(description="the simulated time it was made")
    requested_by: str
    recorded_at: str
    cause: str
    window: dict[str, float] | None = Field(description="a maintenance change's from_s, until_s")


class EquipmentChangeAccepted(BaseModel):
    change: EquipmentChangeOut
    job: str | None = Field(description="the planning job that re-plans with the change, if any")
    unit: dict[str, Any] | None = None


class EquipmentUnitOut(BaseModel):
    id: str
    equipment_type: str
    kind: str | None
    location: list[int] = Field(description="its cell at time 0 (or when it was added)")
    added: bool = Field(description="added during the run (POST /equipment)")
    state: str | None = Field(description="its holon's state, when the simulation has one")
    cell: list[int] | None = Field(description="where its holon is now")
    maintenance: dict[str, float] | None
    available: bool = Field(description="not inside a maintenance window now")


class EquipmentList(BaseModel):
    time_s: float
    units: list[EquipmentUnitOut]
    changes: list[EquipmentChangeOut]
