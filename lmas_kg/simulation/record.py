"""The run record (`execution.json`, docs/execution.md) and the executed schedule.

Operations' executed times are read from the execution graph (what the holons wrote);
stations as formed, equipment moves and transports as driven come from the physical
world's own account. `executed` has the schedule JSON's shape, so a run without noise
passes the same checker as the plan; two extra fields, `empty_trips` and `under_way`, say
what the schedule's shape cannot (the floor map draws from them, docs/execution.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lmas_kg import __version__
from lmas_kg.holons.context import LocalSchedules
from lmas_kg.holons.sparql import render
from lmas_kg.knowledge.query_files import bound, local_id, value
from lmas_kg.planning.schedule import (
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.physics import EmptyTrip, StationRecord, cell_of


def round_s(x: float | None) -> float | None:
    """A time in seconds as the record writes it: to the microsecond (None stays None)."""
    return None if x is None else round(x, 6)


@dataclass
class ExecutionRecord:
    case: str
    planned_completion_s: float
    executed_completion_s: float | None
    drift_s: float | None
    drift_pct: float | None
    transitions: int
    wall_time_s: float
    operations: list[dict[str, Any]]
    schedule: Schedule
    executed: Schedule
    disruptions: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "case": self.case,
            "planned_completion_s": self.planned_completion_s,
            "executed_completion_s": self.executed_completion_s,
            "drift_s": self.drift_s,
            "drift_pct": self.drift_pct,
            "transitions": self.transitions,
            "wall_time_s": self.wall_time_s,
            "operations": self.operations,
            "disruptions": self.disruptions,
            "schedule": self.schedule.to_json(),
            "executed": self.executed.to_json(),
        } | self.extra

    def write(self, path: Path) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=1) + "\n", encoding="utf-8")
        return path


def _abandoned(s: PlannedStation, rec: StationRecord, arrivals: list[float]) -> PlannedStation:
    """A formation a failure abandoned: the units that reached its cell, never ready; it
    ends (setup start = ready = dissolve) when the last of them was there or when the new
    plan dissolved it, whichever is later (planning/checker/stations.py exempts it from the setup
    rules)."""
    members = [u for u in s.equipment if any(local_id(m) == u for m in rec.members)]
    end = max([s.dissolve_s, *arrivals, *([rec.dissolve] if rec.dissolve is not None else [])])
    return PlannedStation(s.id, s.station_type, s.cell, members, end, end, end, s.extra)


def executed_schedule(ex: Execution, plan: Schedule) -> Schedule:
    """What really happened so far, in the schedule JSON's shape (finished activities only)."""
    local, world = ex.system.local, ex.world
    ops = {op.id: op for op in plan.operations}
    operations = []
    running: list[dict[str, Any]] = []
    for row in ex.store.select(render("executed_operations")):
        began, ended = value(row.get("start")), value(row.get("end"))
        if began is None:
            continue
        if ended is None:
            q = ops.get(bound(row, "id"))
            if q is not None:
                running.append({"id": q.id, "station": q.station, "start_s": float(began)})
            continue
        p = ops[bound(row, "id")]
        operations.append(
            PlannedOperation(
                p.id, p.assembly, p.order, p.operation_type, p.station, float(began), float(ended)
            )
        )
    stations = []
    for s in plan.stations:
        iri = _station_iri(local, s.id)
        rec = world.stations.get(iri)
        if "abandoned" in s.extra and rec is not None and rec.members:
            arrived = [
                end
                for m, (_, end) in world.moves.items()
                if end is not None and m in local.moves and local.moves[m].station == iri
            ]
            stations.append(_abandoned(s, rec, arrived))
            continue
        if rec is None or rec.setup_start is None or rec.ready is None:
            continue
        members = [u for u in s.equipment if any(local_id(m) == u for m in rec.members)]
        dissolve = rec.dissolve if rec.dissolve is not None else ex.now
        stations.append(
            PlannedStation(
                s.id, s.station_type, s.cell, members, rec.setup_start, rec.ready, dissolve, s.extra
            )
        )
    moves = []
    for iri, (start, end) in sorted(world.moves.items(), key=lambda kv: (kv[1][0], kv[0])):
        m = local.moves.get(iri)  # None: a failed unit's trip to a formation it abandoned
        if m is not None and end is not None:
            moves.append(
                PlannedMove(
                    local_id(m.unit),
                    local.stations[m.station].id,
                    cell_of(m.from_cell),
                    cell_of(m.to_cell),
                    start,
                    end,
                )
            )
    transports = []
    for iri, (start, end) in sorted(world.transports.items(), key=lambda kv: (kv[1][0], kv[0])):
        t = local.transports[iri]
        if end is not None:
            transports.append(
                PlannedTransport(
                    local_id(t.assembly),
                    local_id(t.unit),
                    cell_of(t.from_cell),
                    cell_of(t.to_cell),
                    start,
                    end,
                )
            )
    completion = max((o.end_s for o in operations), default=None)
    return Schedule(
        case=plan.case,
        status="executed" if ex.finished else "executing",
        makespan_s=completion,
        lower_bound_s=plan.lower_bound_s,
        gap=None,
        solve_time_s=0.0,
        solver={"name": "lmas-kg simulation", "version": __version__},
        objective=plan.objective,
        stations=stations,
        operations=operations,
        transports=transports,
        equipment_moves=moves,
        extra={
            "empty_trips": [_trip_json(t) for t in world.empty_trips if t.end is not None],
            "under_way": _under_way(ex, plan, running),
        },
    )


def _trip_json(t: EmptyTrip) -> dict[str, Any]:
    return {
        "transporter": local_id(t.unit),
        "from_cell": list(t.from_cell),
        "to_cell": list(t.to_cell),
        "start_s": t.start,
    } | ({} if t.end is None else {"end_s": t.end})


def _under_way(ex: Execution, plan: Schedule, running: list[dict[str, Any]]) -> dict[str, Any]:
    """What has started and not ended yet: its start only (no end_s). Stations being set up
    or standing (`ready_s` null while in setup), operations, unit moves (a unit that broke
    down on its way stays here), transports and empty trips."""
    local, world = ex.system.local, ex.world
    iri_of = {st.id: iri for iri, st in local.stations.items()}
    stations = []
    for s in plan.stations:
        iri = iri_of.get(s.id, "")
        rec = world.stations.get(iri)
        if rec is None or rec.setup_start is None or rec.dissolve is not None:
            continue
        if "abandoned" in s.extra:
            continue
        ready = None if iri in world.setting_up else rec.ready
        stations.append({"id": s.id, "setup_start_s": rec.setup_start, "ready_s": ready})
    moves = []
    for iri, (start, end) in world.moves.items():
        m = local.moves.get(iri)
        if m is None or end is not None:
            continue
        moves.append({
            "equipment": local_id(m.unit), "station": local.stations[m.station].id,
            "from_cell": list(cell_of(m.from_cell)), "to_cell": list(cell_of(m.to_cell)),
            "start_s": start,
        })  # fmt: skip
    transports = []
    for iri, (start, end) in world.transports.items():
        t = local.transports[iri]
        if end is not None:
            continue
        transports.append({
            "assembly": local_id(t.assembly), "transporter": local_id(t.unit),
            "from_cell": list(cell_of(t.from_cell)), "to_cell": list(cell_of(t.to_cell)),
            "start_s": start,
        })  # fmt: skip
    return {
        "stations": stations,
        "operations": running,
        "equipment_moves": moves,
        "transports": transports,
        "empty_trips": [_trip_json(t) for t in world.empty_trips if t.end is None],
    }


def _station_iri(local: LocalSchedules, station_id: str) -> str:
    for iri, st in local.stations.items():
        if st.id == station_id:
            return iri
    return ""


def build_record(
    ex: Execution, plan: Schedule, *, extra: dict[str, Any] | None = None
) -> ExecutionRecord:
    executed = executed_schedule(ex, plan)
    planned = plan.makespan_s
    if planned is None:
        planned = max((o.end_s for o in plan.operations), default=0.0)
    done = {o.id: o for o in executed.operations}
    operations = [
        {
            "id": o.id,
            "station": o.station,
            "planned_start_s": o.start_s,
            "planned_end_s": o.end_s,
            "start_s": done[o.id].start_s if o.id in done else None,
            "end_s": done[o.id].end_s if o.id in done else None,
        }
        for o in sorted(plan.operations, key=lambda o: (o.start_s, o.id))
    ]
    completion = executed.makespan_s if ex.finished else None
    drift = None if completion is None else round_s(completion - planned)
    pct = None if drift is None or not planned else round_s(100.0 * drift / planned)
    sim_per_wall = ex.now / ex.wall_time_s if ex.wall_time_s > 0 else None
    info = {
        "simulated_s": round_s(ex.now),
        "simulated_s_per_wall_s": None if sim_per_wall is None else round(sim_per_wall, 1),
        "sparql_queries": ex.system.queries,
        "store_quads": len(ex.store),
        "noise": None if ex.noise is None else ex.noise.spec,
        "seed": None if ex.noise is None else ex.noise.seed,
    } | (extra or {})
    return ExecutionRecord(
        case=plan.case,
        planned_completion_s=planned,
        executed_completion_s=completion,
        drift_s=drift,
        drift_pct=pct,
        transitions=ex.transitions,
        wall_time_s=round(ex.wall_time_s, 4),
        operations=operations,
        schedule=plan,
        executed=executed,
        extra=info,
    )
