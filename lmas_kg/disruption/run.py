"""What the switch mechanism holon keeps: its options, the state of one run (`RunState`; a
reset of the execution starts a new one), one failure as it is handled (`Handling`) and the
decisions a replay repeats (`Decision`); and `SwitchHolon`, what its decision and its
strategies see of it (they do not import `switch.py`, which imports them)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Protocol

from lmas_kg.disruption.plan_store import default_iris, put_in_force, store_plan
from lmas_kg.disruption.spec import FailureSpec
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.floor_account import FloorAccount
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.case import Case
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.clock import Clock
from lmas_kg.simulation.engine import Execution

LOCAL_FIX = "LOCAL_FIX"
REORGANIZATION = "REORGANIZATION"

STATION = {
    s: state_iri("station", s) for s in ("IN_SETUP", "IDLE", "IN_PROCESS", "PAUSED", "FAILURE")
}
EQUIPMENT = {s: state_iri("equipment", s) for s in ("IDLE", "IN_MOTION", "FAILURE")}
ORDER = {s: state_iri("order", s) for s in ("IN_PROCESS", "PAUSED", "DONE", "IN_REPLAN", "FAILURE")}


def unit_iri(unit_id: str) -> str:
    return ns.instance_iri("equipment", unit_id)


def unit_holon(unit_id: str) -> str:
    return ns.instance_iri("holon", f"AEH-{unit_id}")


@dataclass(frozen=True)
class Options:
    """How the SMH re-plans: `replan_limit_s` per reorganisation (`predict_limit_s` for
    AUTO's prediction, default the same), the planner's threads and seed, and what a
    re-plan costs on the simulated clock: `charge_s` each, or else `charge_factor` x its
    wall time."""

    replan_limit_s: float = 10.0
    predict_limit_s: float | None = None
    threads: int = 2
    seed: int = 0
    charge_factor: float = 1.0
    charge_s: float | None = None

    def charge_for(self, wall_s: float) -> float:
        """Simulated seconds charged for `wall_s` of planning."""
        if self.charge_s is not None:
            return self.charge_s
        return self.charge_factor * wall_s


@dataclass
class Decision:
    """How one failure was handled, enough to replay it exactly (reset, predictions)."""

    strategy: str  # LOCAL_FIX | REORGANIZATION (as applied)
    delay_s: float = 0.0  # LOCAL_FIX: the spare is called this long after the failure
    plan: Schedule | None = None  # REORGANIZATION: the plan put in force (charge included)
    charge_s: float = 0.0


@dataclass(frozen=True)
class Formation:
    """A station as it stood when one of its units failed."""

    members: list[str]  # unit ids, in the order they joined
    setup_start: float | None
    ready: float | None


@dataclass(frozen=True)
class LocalFixEntry:
    """A local fix as the executed record tells it (`record.py`)."""

    station: str  # id
    t: float  # when the unit failed
    failed: str  # unit id
    spare: str | None  # None: no resetup, no work was left there
    kind: str  # standing | forming (`Handling.kind`) | no-work
    formation: Formation | None
    arrived: float | None = None  # when the spare arrived (None: the resetup was interrupted)


@dataclass
class Handling:
    """One failure from the unit failing to the end of its handling."""

    n: int  # its number in the run, from 1
    spec: FailureSpec
    unit: str  # unit id
    station: str | None  # IRI of the unit's station, if any
    kind: str  # standing | forming | none: the station formed, forming, or none
    t: float  # when the unit failed
    paused: list[str] = field(default_factory=list)  # order holons paused
    affected: list[str] = field(default_factory=list)  # order holons with work left there
    formation: Formation | None = None  # a standing station before the failure
    has_work: bool = False  # operations were left on the station
    entry: dict[str, Any] = field(default_factory=dict)  # its record (`disruptions`)


@dataclass
class RunState:
    """Everything the SMH learns during one run of the execution; `start` makes the state
    at time 0 (the original plan in force, the decisions to replay)."""

    schedule: Schedule  # the plan in force
    move_iris: list[str]  # the IRIs of its equipment moves, by position
    transport_iris: list[str]  # the IRIs of its transports, by position
    replay: list[Decision]  # the decisions still to replay, in order
    revision: int = 0  # how often the plan in force was replaced
    superseded: list[tuple[str, Schedule]] = field(default_factory=list)  # (id, plan)
    failed: list[str] = field(default_factory=list)  # unit ids
    records: list[dict[str, Any]] = field(default_factory=list)  # execution.json's
    fixes: list[LocalFixEntry] = field(default_factory=list)
    handled_specs: list[FailureSpec] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    # station IRI -> failures waiting for its running operation to end (SA21), with the
    # time each was injected
    waiting: dict[str, list[tuple[FailureSpec, float]]] = field(default_factory=dict)
    at_operation_end: dict[str, list[FailureSpec]] = field(default_factory=dict)  # op IRI
    fired_at_end: dict[str, list[FailureSpec]] = field(default_factory=dict)  # op IRI
    resetups: dict[str, Handling] = field(default_factory=dict)  # station IRI -> local fix
    busy_until: float | None = None  # a decision or a re-plan runs until then
    prediction_wall_s: float = 0.0

    @classmethod
    def start(cls, original: Schedule, replay: list[Decision]) -> RunState:
        schedule = copy.deepcopy(original)
        move_iris, transport_iris = default_iris(schedule)
        return cls(schedule, move_iris, transport_iris, list(replay))

    def adopt(
        self, system: HolonSystem, plan: Schedule, move_iris: list[str], transport_iris: list[str]
    ) -> None:
        """`plan` is the plan in force from now on: the next revision, written to the plan
        graph beside the superseded ones and handed to the running holons."""
        self.revision += 1
        self.schedule, self.move_iris, self.transport_iris = plan, move_iris, transport_iris
        store_plan(system.store, plan, move_iris, transport_iris, self.superseded)
        put_in_force(system)


class SwitchHolon(Protocol):
    """The switch mechanism holon (`switch.SwitchMechanism`) as its decision and its
    strategies use it."""

    ex: Execution
    case: Case
    original: Schedule  # the plan before any failure
    options: Options
    run: RunState

    @property
    def system(self) -> HolonSystem: ...
    @property
    def world(self) -> FloorAccount: ...
    @property
    def clock(self) -> Clock: ...

    def state_of(self, holon: str) -> str | None: ...
    def record_outcome(self, ctx: Handling, duration: float, completion: float | None) -> None: ...
    def replaying_on(self, ex: Execution, replay: list[Decision]) -> SwitchHolon: ...
