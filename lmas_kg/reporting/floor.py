"""The shop-floor map's model: where every station, unit, transporter and sub-assembly is
over time, as one JSON object the operator page (`GET /floor`) and `lmas run`'s
floor.html both draw (`floor.js`). The shape is in docs/execution.md ("The floor map").

The model shows the past and the present, never the plan's future: an activity the
executed record holds is drawn with its executed times; one started and not finished
(the record's `under_way`) ends when the plan in force says (its start plus its planned
duration, and not before `now_s`); what has not started is left out. Without an execution
the model holds the initial positions only.

A cell is `[x, y]`: the two coordinates of a cell in the input files (`[row, col]`), x
drawn across and y down. `position_at` is the one definition of where a mover is.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Mapping, Sequence
from typing import Any

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.geometry import as_cell, travel_s

Json = dict[str, Any]
Point = tuple[float, float]


def position_at(moves: Sequence[Mapping[str, Any]], start_cell: Sequence[float], t: float) -> Point:
    """Where a mover is at time `t`, in cell units: at `start_cell` before its first move;
    during a move on the Manhattan L-path from `from_cell` to `to_cell` (x first, then y)
    at the fraction (t - start_s) / (end_s - start_s) of its length; after it at `to_cell`
    (a move with `halted_s` stops where it was then). `moves` are ordered by `start_s` and
    do not overlap (floor.js's `FloorMap.positionAt` is the same definition)."""
    i = bisect_right(moves, t, key=lambda m: float(m["start_s"])) - 1
    if i < 0:
        return float(start_cell[0]), float(start_cell[1])
    m = moves[i]
    halted = m.get("halted_s")
    if halted is not None:
        t = min(t, float(halted))
    start, end = float(m["start_s"]), float(m["end_s"])
    a, b = m["from_cell"], m["to_cell"]
    if t >= end or end <= start:
        return float(b[0]), float(b[1])
    return along_l_path(a, b, (t - start) / (end - start))


def along_l_path(a: Sequence[float], b: Sequence[float], fraction: float) -> Point:
    """The point at `fraction` (0..1) of the L-path from cell `a` to cell `b`: along x
    first, then along y."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = abs(dx) + abs(dy)
    if length == 0:
        return float(a[0]), float(a[1])
    d = max(0.0, min(1.0, fraction)) * length
    if d <= abs(dx):
        return a[0] + _sign(dx) * d, float(a[1])
    return float(b[0]), a[1] + _sign(dy) * (d - abs(dx))


def _sign(v: float) -> float:
    return 1.0 if v > 0 else -1.0 if v < 0 else 0.0


def floor_model(
    case: Case,
    plan: Mapping[str, Any] | None,
    executed: Mapping[str, Any] | None,
    *,
    now_s: float | None = None,
    failures: Sequence[Mapping[str, Any]] = (),
) -> Json:
    """The floor map's model of `case` under `plan` (the schedule JSON in force, None when
    there is none) and `executed` (the run record's `executed`, None before an execution);
    `now_s` the execution's time (None for a finished run or no execution); `failures` the
    run record's `disruptions` (those without `at_s` have not happened)."""
    plan = plan or {}
    happened = [
        {"unit": f["unit"], "at_s": float(f["at_s"]), "station": f.get("station")}
        for f in failures
        if f.get("at_s") is not None
    ]
    model: Json = {
        "case": plan.get("case") or case.name,
        "now_s": now_s,
        "horizon_s": 0.0,
        "grid": grid_model(case),
        "stations": [],
        "movers": [],
        "assemblies": [],
        "failures": happened,
    }
    if executed is None:
        model["movers"] = [_mover(case, u.id, []) for u in case.equipment]
    else:
        _Builder(case, plan, executed, now_s, happened).fill(model)
    model["horizon_s"] = _horizon(model, plan, now_s)
    return model


def record_floor_model(
    case: Case, record: Mapping[str, Any], *, now_s: float | None = None
) -> Json:
    """The model of a run record (`execution.json`, or `GET /simulation/record`'s answer):
    its plan in force, its executed schedule and its disruptions."""
    return floor_model(
        case,
        record.get("schedule"),
        record.get("executed"),
        now_s=now_s,
        failures=record.get("disruptions") or [],
    )


def grid_model(case: Case) -> Json:
    """The grid: every cell with its kind (`resource`: the resource area; `allowed`: a
    station may be formed there; `blocked`: no station, though movers pass over it)."""
    floor = case.shop_floor
    allowed = set(floor.allowed_station_cells())

    def kind(cell: tuple[int, int]) -> str:
        if cell == floor.resource_area:
            return "resource"
        return "allowed" if cell in allowed else "blocked"

    return {
        "width": floor.rows,
        "height": floor.cols,
        "cell_size_m": floor.cell_size_m,
        "cells": [
            {"cell": [x, y], "kind": kind((x, y))}
            for x in range(floor.rows)
            for y in range(floor.cols)
        ],
        "resource_area": [list(floor.resource_area)],
    }


def _mover(case: Case, unit_id: str, moves: list[Json]) -> Json:
    unit = next(u for u in case.equipment if u.id == unit_id)
    kind = case.equipment_type(unit.equipment_type).kind
    return {
        "id": unit.id,
        "kind": "transporter" if kind == "transporter" else "unit",
        "equipment_type": unit.equipment_type,
        "equipment_kind": kind,
        "start_cell": list(unit.location),
        "moves": sorted(moves, key=lambda m: (m["start_s"], m["end_s"])),
    }


def _move(
    kind: str,
    a: Sequence[int],
    b: Sequence[int],
    start: float,
    end: float,
    *,
    carrying: str | None = None,
    station: str | None = None,
    by: str | None = None,
    under_way: bool = False,
) -> Json:
    out: Json = {
        "kind": kind,
        "from_cell": list(a),
        "to_cell": list(b),
        "start_s": start,
        "end_s": end,
        "carrying": carrying,
        "station": station,
        "by": by,
    }
    if under_way:
        out["under_way"] = True
    return out


def _horizon(model: Json, plan: Mapping[str, Any], now_s: float | None) -> float:
    ends = [float(plan.get("makespan_s") or 0.0), float(now_s or 0.0)]
    ends += [s["dissolve_s"] for s in model["stations"]]
    ends += [m["end_s"] for v in model["movers"] for m in v["moves"]]
    ends += [a["done_s"] for a in model["assemblies"] if a["done_s"] is not None]
    return max(ends)


class _Builder:
    """The model of an execution: the executed record, completed by the plan in force for
    what is under way."""

    def __init__(
        self,
        case: Case,
        plan: Mapping[str, Any],
        executed: Mapping[str, Any],
        now_s: float | None,
        failures: list[Json],
    ) -> None:
        self.case = case
        self.executed = executed
        self.now = now_s
        self.failures = failures
        self.under_way: Mapping[str, Any] = executed.get("under_way") or {}
        self.plan_stations = {s["id"]: s for s in plan.get("stations", [])}
        self.plan_ops = {o["id"]: o for o in plan.get("operations", [])}
        self.plan_moves = {
            (m["equipment"], m["station"]): m for m in plan.get("equipment_moves", [])
        }
        self.plan_transports = {
            (t["assembly"], t["transporter"], tuple(t["from_cell"]), tuple(t["to_cell"])): t
            for t in plan.get("transports", [])
        }
        self.speed = {e.id: e.speed_m_s for e in case.equipment_types}
        self.unit_type = {u.id: u.equipment_type for u in case.equipment}

    def fill(self, model: Json) -> None:
        stations = self.stations()
        model["stations"] = stations
        by_unit: dict[str, list[Json]] = {u.id: [] for u in self.case.equipment}
        for move in self.unit_moves(stations):
            by_unit.setdefault(move.pop("unit"), []).append(move)
        trips = self.transporter_moves()
        for move in trips:
            by_unit.setdefault(move["by"], []).append(move)
        self.halt_failed(by_unit)
        model["movers"] = [_mover(self.case, u, moves) for u, moves in by_unit.items()]
        model["assemblies"] = self.assemblies(stations, trips)

    # -- durations -------------------------------------------------------------------

    def ends(self, start: float, planned: Mapping[str, Any] | None, travel: float) -> float:
        """When an activity under way ends: its start plus its planned duration (the trip
        time when the plan does not hold it), not before now."""
        if planned is not None:
            duration = float(planned["end_s"]) - float(planned["start_s"])
        else:
            duration = travel
        return max(start + max(0.0, duration), self.now if self.now is not None else 0.0)

    def trip_s(self, unit: str, a: Sequence[int], b: Sequence[int]) -> float:
        speed = self.speed.get(self.unit_type.get(unit, ""), 0.0)
        if speed <= 0:
            return 0.0
        return travel_s(as_cell(a), as_cell(b), speed, self.case.shop_floor.cell_size_m)

    # -- stations --------------------------------------------------------------------

    def stations(self) -> list[Json]:
        out = [self.station(s) for s in self.executed.get("stations", [])]
        by_id = {s["id"]: s for s in out}
        for u in self.under_way.get("stations", []):
            self.still_standing(u, by_id, out)
        for op in self.executed.get("operations", []):
            self.add_operation(by_id, op["station"], op, float(op["end_s"]))
        for op in self.under_way.get("operations", []):
            start = float(op["start_s"])
            end = self.ends(start, self.plan_ops.get(op["id"]), 0.0)
            self.add_operation(by_id, op["station"], op, end, under_way=True)
        for s in out:
            s["operations"].sort(key=lambda o: o["start_s"])
        return sorted(out, key=lambda s: (s["setup_start_s"], s["id"]))

    def station(self, s: Mapping[str, Any]) -> Json:
        abandoned = s.get("abandoned")
        failed = [s["failed_unit"]] if s.get("failed_unit") else []
        if isinstance(abandoned, Mapping):
            failed += list(abandoned.get("failed_units", []))
        start, dissolve = float(s["setup_start_s"]), float(s["dissolve_s"])
        for f in self.failures:
            if (
                f["station"] in (s["id"], s.get("re_formed_from"))
                and start <= f["at_s"] <= dissolve
            ):
                failed.append(f["unit"])
        failed = sorted(set(failed))
        at = [f["at_s"] for f in self.failures if f["unit"] in failed]
        return {
            "id": s["id"],
            "station_type": s["station_type"],
            "cell": list(s["cell"]),
            "setup_start_s": start,
            "ready_s": float(s["ready_s"]),
            "dissolve_s": dissolve,
            "equipment": list(s["equipment"]),
            "failed_units": failed,
            "failed_s": min(at) if at else None,
            "re_formed_from": s.get("re_formed_from"),
            "continued_as": s.get("continued_as"),
            "abandoned": abandoned is not None and abandoned is not False,
            "under_way": False,
            "operations": [],
        }

    def still_standing(self, u: Mapping[str, Any], by_id: dict[str, Json], out: list[Json]) -> None:
        """A station set up or standing at `now`: its latest formation in the record (or
        the plan's station when the record has none yet) ends when the plan in force says."""
        planned = self.plan_stations.get(u["id"])
        target = self.latest_formation(by_id, u["id"])
        if target is None:
            if planned is None:
                return
            target = self.station(planned)
            by_id[target["id"]] = target
            out.append(target)
        start = float(u["setup_start_s"])
        ready = u.get("ready_s")
        if ready is None:
            setup = {} if planned is None else planned
            ready = self.ends(
                start,
                {"start_s": setup.get("setup_start_s", 0.0), "end_s": setup.get("ready_s", 0.0)},
                0.0,
            )
        floor = self.now if self.now is not None else 0.0
        dissolve = float(planned["dissolve_s"]) if planned is not None else float(ready)
        target.update(
            setup_start_s=start,
            ready_s=float(ready),
            dissolve_s=max(dissolve, float(ready), floor),
            under_way=True,
        )

    @staticmethod
    def latest_formation(by_id: Mapping[str, Json], ident: str) -> Json | None:
        """The station `ident` as it stands now: a local fix continues it as `<id>-R<n>`."""
        station = by_id.get(ident)
        while station is not None and station.get("continued_as") in by_id:
            station = by_id[station["continued_as"]]
        return station

    def add_operation(
        self,
        by_id: Mapping[str, Json],
        station: str,
        op: Mapping[str, Any],
        end: float,
        *,
        under_way: bool = False,
    ) -> None:
        target = by_id.get(station)
        if target is None:
            return
        if under_way:
            target = self.latest_formation(by_id, station) or target
        planned = self.plan_ops.get(op["id"], {})
        target["operations"].append(
            {
                "id": op["id"],
                "assembly": op.get("assembly", planned.get("assembly")),
                "start_s": float(op["start_s"]),
                "end_s": end,
            }
            | ({"under_way": True} if under_way else {})
        )

    # -- movers ----------------------------------------------------------------------

    def unit_moves(self, stations: list[Json]) -> list[Json]:
        by_id = {s["id"]: s for s in stations}
        out = []
        for m in self.executed.get("equipment_moves", []):
            move = _move(
                "move",
                m["from_cell"],
                m["to_cell"],
                float(m["start_s"]),
                float(m["end_s"]),
                station=m["station"],
            )
            out.append(move | {"unit": m["equipment"]})
        for m in self.under_way.get("equipment_moves", []):
            start = float(m["start_s"])
            planned = self.plan_moves.get((m["equipment"], m["station"]))
            trip = self.trip_s(m["equipment"], m["from_cell"], m["to_cell"])
            station = self.latest_formation(by_id, m["station"])
            move = _move(
                "move",
                m["from_cell"],
                m["to_cell"],
                start,
                self.ends(start, planned, trip),
                station=m["station"] if station is None else station["id"],
                under_way=True,
            )
            out.append(move | {"unit": m["equipment"]})
        return out

    def transporter_moves(self) -> list[Json]:
        """Transports (carrying a sub-assembly) and empty trips, driven or under way."""
        out = []
        for kind, records in (("transport", "transports"), ("empty", "empty_trips")):
            for t in self.executed.get(records, []):
                out.append(self.trip(kind, t, float(t["end_s"])))
            for t in self.under_way.get(records, []):
                planned = None
                if kind == "transport":
                    key = (
                        t["assembly"],
                        t["transporter"],
                        tuple(t["from_cell"]),
                        tuple(t["to_cell"]),
                    )
                    planned = self.plan_transports.get(key)
                travel = self.trip_s(t["transporter"], t["from_cell"], t["to_cell"])
                end = self.ends(float(t["start_s"]), planned, travel)
                out.append(self.trip(kind, t, end, under_way=True))
        return out

    @staticmethod
    def trip(kind: str, t: Mapping[str, Any], end: float, *, under_way: bool = False) -> Json:
        """A transporter's trip record as a move (an empty trip carries nothing)."""
        return _move(
            kind,
            t["from_cell"],
            t["to_cell"],
            float(t["start_s"]),
            end,
            carrying=t.get("assembly"),
            by=t["transporter"],
            under_way=under_way,
        )

    def halt_failed(self, by_unit: Mapping[str, list[Json]]) -> None:
        """A unit that broke down on its way stops where it was at its failure."""
        for f in self.failures:
            for move in by_unit.get(f["unit"], []):
                if move.get("under_way") and move["start_s"] <= f["at_s"] < move["end_s"]:
                    move["halted_s"] = f["at_s"]

    # -- sub-assemblies --------------------------------------------------------------

    def assemblies(self, stations: list[Json], trips: list[Json]) -> list[Json]:
        """Each sub-assembly seen so far: its operations and the trips that carried it."""
        ops: dict[str, list[Json]] = {}
        for s in stations:
            for o in s["operations"]:
                ops.setdefault(o["assembly"], []).append(
                    o | {"station": s["id"], "cell": s["cell"]}
                )
        moves: dict[str, list[Json]] = {}
        for m in trips:
            if m["carrying"] is not None:
                moves.setdefault(m["carrying"], []).append(m)
        planned: dict[str, int] = {}
        for o in self.plan_ops.values():
            planned[o["assembly"]] = planned.get(o["assembly"], 0) + 1
        out = []
        for a in self.case.assemblies():
            mine = sorted(ops.get(a.id, []), key=lambda o: o["start_s"])
            if not mine:
                continue
            finished = [o for o in mine if not o.get("under_way")]
            done = len(finished) >= planned.get(a.id, 0) and len(finished) == len(mine)
            out.append(
                {
                    "id": a.id,
                    "order": a.order,
                    "assembly_type": a.assembly_type,
                    "appear_s": mine[0]["start_s"],
                    "start_cell": list(mine[0]["cell"]),
                    "moves": sorted(moves.get(a.id, []), key=lambda m: m["start_s"]),
                    "operations": [
                        {k: o[k] for k in ("id", "station", "start_s", "end_s")} for o in mine
                    ],
                    "done_s": max(o["end_s"] for o in mine) if done else None,
                }
            )
        return out
