"""The run record of an execution with disruptions (`execution.json`, docs/execution.md).

`executed` says what really happened, in the schedule JSON's shape, and stays valid by the
rules of docs/planning.md (with `allow_spares=True`):

- a station repaired by a local fix is listed as formed twice: up to the failure with the
  failed unit (`failed_unit`, `left_s`), then re-formed at the same cell with the spare
  (`<id>-R<n>`, `replaced: {unit, left_s, replacement, arrived_s}`): the units that stayed
  join it in place when the first one ends, the spare when it arrives, and its setup (the
  resetup) starts then. Operations after the failure are on the re-formed station;
- a station whose setup was interrupted lists the units it was finally set up with; the
  failed unit's arrival there, if any, is dropped;
- a station still forming when a reorganisation replaced the plan is *abandoned*
  (`abandoned: {at_s, failed_units}`): it lists the sound units that reached its cell,
  holds no work, and its setup start, ready and dissolve times are when they were
  released there (`PlanningState.from_schedule`; the checker exempts it from the setup
  rules); the failed unit's trip there is dropped;
- a unit that reached a cell still held by a late station waited outside it: its move is
  recorded as leaving that much later (the rules allow waiting before leaving).
"""

from __future__ import annotations

import copy
from typing import Any

from lmas_kg.disruption.run import Formation, LocalFixEntry
from lmas_kg.disruption.switch import SwitchMechanism
from lmas_kg.planning.schedule import PlannedMove, PlannedStation, Schedule
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.record import ExecutionRecord, build_record, executed_schedule, round_s


def _replaced(fix: LocalFixEntry) -> dict[str, Any]:
    return {
        "unit": fix.failed,
        "left_s": round_s(fix.t),
        "replacement": fix.spare,
        "arrived_s": round_s(fix.arrived),
    }


def _until_the_failure(
    ident: str, like: PlannedStation, seg: Formation, fix: LocalFixEntry, extra: dict[str, Any]
) -> PlannedStation:
    """Station `like` as formed (`seg`) up to the failure of `fix`."""
    return PlannedStation(
        ident,
        like.station_type,
        like.cell,
        sorted(dict.fromkeys(seg.members)),
        seg.setup_start,  # type: ignore[arg-type]  # None (null) only if it failed unready
        seg.ready,  # type: ignore[arg-type]
        fix.t,
        extra,
    )


def executed_with_disruptions(ex: Execution, smh: SwitchMechanism) -> Schedule:
    run = smh.run
    base = executed_schedule(ex, run.schedule)
    out = copy.deepcopy(base)
    case = ex.case
    speed = {e.id: e.speed_m_s for e in case.equipment_types}
    utype = {u.id: u.equipment_type for u in case.equipment}
    current: dict[str, str] = {}  # station id -> id of its latest formation
    counts: dict[str, int] = {}
    for fix in sorted(run.fixes, key=lambda f: f.t):
        sid = fix.station
        cur_id = current.get(sid, sid)
        st = next((s for s in out.stations if s.id == cur_id), None)
        t, failed, seg = fix.t, fix.failed, fix.formation
        if st is None:  # never set up again (its resetup was interrupted): up to the failure
            plan = next((s for s in run.schedule.stations if s.id == sid), None)
            if seg is not None and plan is not None and seg.ready is not None:
                extra = {"failed_unit": failed, "left_s": round_s(t)}
                out.stations.append(_until_the_failure(cur_id, plan, seg, fix, extra))
            continue
        if fix.kind == "no-work" and seg is not None:
            st.equipment = sorted(dict.fromkeys([*st.equipment, failed]))
            st.extra = {**st.extra, "failed_unit": failed, "left_s": round_s(t)}
            continue
        if fix.kind == "forming" or seg is None:
            st.extra = {**st.extra, "replaced": _replaced(fix)}
            out.equipment_moves = [
                m
                for m in out.equipment_moves
                if not (m.station == cur_id and m.equipment == failed)
            ]
            continue
        counts[sid] = counts.get(sid, 0) + 1
        new_id = f"{sid}-R{counts[sid]}"
        current[sid] = new_id
        stayed = [u for u in seg.members if u != failed]
        extra = {**st.extra, "failed_unit": failed, "left_s": round_s(t), "continued_as": new_id}
        first = _until_the_failure(cur_id, st, seg, fix, extra)
        second = PlannedStation(
            new_id,
            st.station_type,
            st.cell,
            st.equipment,
            st.setup_start_s,
            st.ready_s,
            st.dissolve_s,
            {"re_formed_from": cur_id, "replaced": _replaced(fix)},
        )
        i = out.stations.index(st)
        out.stations[i : i + 1] = [first, second]
        for o in out.operations:
            if o.station == cur_id and o.start_s >= t - 1e-9:
                o.station = new_id
        for m in out.equipment_moves:
            if m.station == cur_id and m.start_s >= t - 1e-9:
                m.station = new_id
        for u in stayed:
            out.equipment_moves.append(PlannedMove(u, new_id, st.cell, st.cell, t, t))
    # drop arrivals at stations that do not list the unit (a broken unit's arrival)
    members = {(s.id, u) for s in out.stations for u in s.equipment}
    out.equipment_moves = [m for m in out.equipment_moves if (m.station, m.equipment) in members]
    # waiting at a held cell = leaving later
    for m in out.equipment_moves:
        v = speed.get(utype.get(m.equipment, ""), 0.0)
        if v > 0:
            a, b = m.from_cell, m.to_cell
            travel = case.shop_floor.distance_m((a[0], a[1]), (b[0], b[1])) / v
            if m.end_s - m.start_s > travel + 1e-6:
                m.start_s = m.end_s - travel
    out.equipment_moves.sort(key=lambda m: (m.start_s, m.equipment))
    return out


def build_disruption_record(
    ex: Execution, smh: SwitchMechanism, *, extra: dict[str, Any] | None = None
) -> ExecutionRecord:
    """`build_record` for the plan in force at the end, with the disruptions, the executed
    schedule as above, and completion and drift against the original plan."""
    run = smh.run
    record = build_record(ex, run.schedule, extra=extra)
    record.executed = executed_with_disruptions(ex, smh)
    planned = smh.original.makespan_s
    if planned is None:
        planned = max((o.end_s for o in smh.original.operations), default=0.0)
    record.planned_completion_s = planned
    done = {o.id for o in record.executed.operations}
    complete = done >= {o.id for o in smh.original.operations}
    completion = record.executed.makespan_s if ex.finished and complete else None
    record.executed_completion_s = completion
    record.drift_s = None if completion is None else round_s(completion - planned)
    record.drift_pct = (
        None if record.drift_s is None or not planned else round_s(100.0 * record.drift_s / planned)
    )
    record.disruptions = [{k: v for k, v in e.items() if k != "iri"} for e in run.records]
    record.extra["replanned_completion_s"] = run.schedule.makespan_s
    record.extra["superseded"] = [
        {"id": ident, "makespan_s": s.makespan_s, "status": s.status, "schedule": s.to_json()}
        for ident, s in run.superseded
    ]
    record.extra["prediction_wall_s"] = round(run.prediction_wall_s, 3)
    return record
