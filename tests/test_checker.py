"""The schedule checker: a hand-made case, a hand-built valid schedule, one mutation per rule.

The case: a 3 x 4 floor (cells of 5 m, resource area [0, 0]) with two station cells
A = [0, 2] and B = [2, 0] (10 m from the resource area each, 20 m apart); a pump P with
a branching DAG X1 -> {X2, X3} -> X4 and a pump Q with a chain Y1 -> Y2 -> Y3; three
station types; fixtures (0.5 m/s), robots and tools (1 m/s), a robot spare, and one
transporter (1 m/s). The schedule forms S1 at A, S2 at B, and later S3 at B from units
of both; it needs three transports, one of them after an empty trip, and one change of
station inside a cell that needs none.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

import pytest

from lmas_kg.cli.check_schedule import run_check_schedule
from lmas_kg.knowledge.case import Case
from lmas_kg.planning.checker import RULES, check_schedule
from lmas_kg.planning.schedule import (
    PlannedMove,
    PlannedOperation,
    PlannedStation,
    PlannedTransport,
    Schedule,
)

A, B, R = (0, 2), (2, 0), (0, 0)


def small_case_files() -> dict:
    """The seven files of the hand-made case, as parsed JSON."""
    return {
        "shop_floor.json": {
            "id": "SF", "rows": 3, "cols": 4, "cell_size_m": 5.0,
            "resource_area": [0, 0], "station_cells": [[0, 2], [2, 0]],
        },
        "part_type.json": [{"id": "PART_1"}],
        "assembly_type.json": [
            {"id": "P", "operations": [
                {"operation_type": "X1", "base_time_s": 100.0},
                {"operation_type": "X2", "base_time_s": 50.0},
                {"operation_type": "X3", "base_time_s": 40.0},
                {"operation_type": "X4", "base_time_s": 80.0}],
             "precedence": [["X1", "X2"], ["X1", "X3"], ["X2", "X4"], ["X3", "X4"]]},
            {"id": "Q", "operations": [
                {"operation_type": "Y1", "base_time_s": 60.0},
                {"operation_type": "Y2", "base_time_s": 30.0},
                {"operation_type": "Y3", "base_time_s": 40.0}],
             "precedence": [["Y1", "Y2"], ["Y2", "Y3"]]},
        ],
        "assembly_equipment_type.json": [
            {"id": "rt1", "kind": "fixture", "speed_m_s": 0.5},
            {"id": "rt2", "kind": "robot", "speed_m_s": 1.0},
            {"id": "rt3", "kind": "tool", "speed_m_s": 1.0},
            {"id": "rt2_SPARE", "kind": "robot", "speed_m_s": 1.0, "spare_for": "rt2"},
            {"id": "TRANSPORTER", "kind": "transporter", "speed_m_s": 1.0},
        ],
        "station_type.json": [
            {"id": "ST1", "setup_time_s": 30.0,
             "equipment": [{"equipment_type": "rt1", "count": 1},
                           {"equipment_type": "rt2", "count": 1}],
             "capabilities": [{"operation_type": "X1", "processing_time_s": 100.0},
                              {"operation_type": "X2", "processing_time_s": 50.0},
                              {"operation_type": "Y2", "processing_time_s": 30.0}]},
            {"id": "ST2", "setup_time_s": 20.0,
             "equipment": [{"equipment_type": "rt1", "count": 1},
                           {"equipment_type": "rt3", "count": 1}],
             "capabilities": [{"operation_type": "X3", "processing_time_s": 40.0},
                              {"operation_type": "Y1", "processing_time_s": 60.0}]},
            {"id": "ST3", "setup_time_s": 60.0,
             "equipment": [{"equipment_type": "rt1", "count": 1},
                           {"equipment_type": "rt2", "count": 1},
                           {"equipment_type": "rt3", "count": 1}],
             "capabilities": [{"operation_type": "X2", "processing_time_s": 45.0},
                              {"operation_type": "X3", "processing_time_s": 45.0},
                              {"operation_type": "X4", "processing_time_s": 80.0},
                              {"operation_type": "Y3", "processing_time_s": 40.0}]},
        ],
        "assembly_equipment.json": [
            {"id": u, "equipment_type": t, "location": [0, 0]}
            for u, t in [("rt1_1", "rt1"), ("rt1_2", "rt1"), ("rt1_3", "rt1"),
                         ("rt2_1", "rt2"), ("rt2_S1", "rt2_SPARE"),
                         ("rt3_1", "rt3"), ("rt3_2", "rt3"), ("T_1", "TRANSPORTER")]
        ],
        "customer_order.json": {
            "orders": [
                {"id": "ORDER_1", "items": [{"assembly_type": "P", "quantity": 1}],
                 "earliest_start_s": 0.0},
                {"id": "ORDER_2", "items": [{"assembly_type": "Q", "quantity": 1}],
                 "earliest_start_s": 30.0},
            ],
            "optimization": {"objective": "makespan", "time_limit_s": 10},
        },
    }  # fmt: skip


def small_case() -> Case:
    return Case.from_json_files(small_case_files(), name="small")


def valid_schedule() -> Schedule:
    """A hand-built schedule of the small case that obeys every rule (makespan 510 s)."""
    st = PlannedStation
    op = PlannedOperation
    mv = PlannedMove
    tr = PlannedTransport
    return Schedule(
        case="small", status="feasible", makespan_s=510.0, lower_bound_s=None, gap=None,
        solve_time_s=0.0, solver={"name": "hand"},
        stations=[
            st("S1", "ST1", A, ["rt1_1", "rt2_1"], 20.0, 50.0, 300.0),
            st("S2", "ST2", B, ["rt1_2", "rt3_1"], 20.0, 40.0, 260.0),
            st("S3", "ST3", B, ["rt1_2", "rt2_1", "rt3_1"], 330.0, 390.0, 510.0),
        ],
        operations=[
            op("AH-0-OP-X1", "AH-0", "ORDER_1", "X1", "S1", 50.0, 150.0),
            op("AH-0-OP-X2", "AH-0", "ORDER_1", "X2", "S1", 150.0, 200.0),
            op("AH-0-OP-X3", "AH-0", "ORDER_1", "X3", "S2", 220.0, 260.0),
            op("AH-0-OP-X4", "AH-0", "ORDER_1", "X4", "S3", 390.0, 470.0),
            op("AH-1-OP-Y1", "AH-1", "ORDER_2", "Y1", "S2", 40.0, 100.0),
            op("AH-1-OP-Y2", "AH-1", "ORDER_2", "Y2", "S1", 205.0, 235.0),
            op("AH-1-OP-Y3", "AH-1", "ORDER_2", "Y3", "S3", 470.0, 510.0),
        ],
        transports=[
            tr("AH-1", "T_1", B, A, 100.0, 120.0),
            tr("AH-0", "T_1", A, B, 200.0, 220.0),
            tr("AH-1", "T_1", A, B, 240.0, 260.0),  # after an empty trip B -> A
        ],
        equipment_moves=[
            mv("rt1_1", "S1", R, A, 0.0, 20.0),
            mv("rt2_1", "S1", R, A, 10.0, 20.0),
            mv("rt1_2", "S2", R, B, 0.0, 20.0),
            mv("rt3_1", "S2", R, B, 5.0, 15.0),
            mv("rt1_2", "S3", B, B, 330.0, 330.0),
            mv("rt2_1", "S3", A, B, 300.0, 320.0),
            mv("rt3_1", "S3", B, B, 260.0, 260.0),
        ],
    )  # fmt: skip


# ---------------------------------------------------------------- mutation helpers

Files = dict
Mutation = Callable[[Files, Schedule], None]


def _op(s: Schedule, op_id: str) -> PlannedOperation:
    return next(o for o in s.operations if o.id == op_id)


def _station(s: Schedule, st_id: str) -> PlannedStation:
    return next(x for x in s.stations if x.id == st_id)


def _move(s: Schedule, unit: str, st_id: str) -> PlannedMove:
    return next(m for m in s.equipment_moves if m.equipment == unit and m.station == st_id)


def _times(obj, start: float, end: float) -> None:
    if isinstance(obj, PlannedOperation | PlannedTransport | PlannedMove):
        obj.start_s, obj.end_s = start, end


def _station_type(f: Files, st_id: str) -> dict:
    return next(x for x in f["station_type.json"] if x["id"] == st_id)


def _drop_op(s: Schedule, op_id: str) -> None:
    s.operations = [o for o in s.operations if o.id != op_id]


def _add_copy_op(s: Schedule, op_id: str, new_id: str | None = None) -> None:
    o = copy.deepcopy(_op(s, op_id))
    o.id = new_id or o.id
    s.operations.append(o)


def _replace_unit(s: Schedule, st_id: str, old: str, new: str, mv: PlannedMove) -> None:
    st = _station(s, st_id)
    st.equipment = [new if u == old else u for u in st.equipment]
    s.equipment_moves = [
        m for m in s.equipment_moves if not (m.equipment == old and m.station == st_id)
    ] + [mv]


def _legs(s: Schedule, index: int, legs: list[tuple], unit: str = "T_1") -> None:
    """Replace transport `index` by legs (from, to, start), each taking its distance / 1 m/s
    (cells of 5 m, so 5 s a cell); a leg may name its own transporter as a fourth item."""
    asm = s.transports.pop(index).assembly
    for leg in legs:
        (fr, to, start), who = leg[:3], leg[3] if len(leg) > 3 else unit
        dist = 5.0 * (abs(fr[0] - to[0]) + abs(fr[1] - to[1]))
        s.transports.insert(index, PlannedTransport(asm, who, fr, to, start, start + dist))
        index += 1


def _second_transporter(f: Files) -> None:
    f["assembly_equipment.json"].append(
        {"id": "T_2", "equipment_type": "TRANSPORTER", "location": [0, 0]}
    )


def _set(obj, **values) -> Callable[[], None]:
    def apply() -> None:
        for k, v in values.items():
            setattr(obj, k, v)

    return apply


# Each mutation breaks exactly one rule of the valid schedule (or of the case under it).
MUTATIONS: list[tuple[str, str, Mutation]] = [
    ("no-schedule", "infeasible, no operations",
     lambda f, s: (setattr(s, "status", "infeasible"), setattr(s, "operations", []))),
    ("makespan", "reported makespan too small", lambda f, s: setattr(s, "makespan_s", 500.0)),
    ("coverage-missing", "X1 not scheduled", lambda f, s: _drop_op(s, "AH-0-OP-X1")),
    ("coverage-duplicate", "X4 twice", lambda f, s: _add_copy_op(s, "AH-0-OP-X4")),
    ("unknown-operation", "an operation the orders do not have",
     lambda f, s: _add_copy_op(s, "AH-0-OP-X4", "AH-0-OP-Z9")),
    ("operation-fields", "X1 claims the wrong order",
     lambda f, s: setattr(_op(s, "AH-0-OP-X1"), "order", "ORDER_2")),
    ("unknown-station", "X1 on a station that does not exist",
     lambda f, s: setattr(_op(s, "AH-0-OP-X1"), "station", "S9")),
    ("station-duplicate", "two stations called S1",
     lambda f, s: s.stations.append(copy.deepcopy(_station(s, "S1")))),
    ("unknown-station-type", "S1 of a type that does not exist",
     lambda f, s: setattr(_station(s, "S1"), "station_type", "ST9")),
    ("capability", "ST1 cannot do X2 any more",
     lambda f, s: _station_type(f, "ST1")["capabilities"].pop(1)),
    ("duration", "X1 too short", lambda f, s: _times(_op(s, "AH-0-OP-X1"), 50.0, 140.0)),
    ("assembly-overlap", "X3 starts before X2 ends",
     lambda f, s: _times(_op(s, "AH-0-OP-X3"), 190.0, 230.0)),
    ("precedence", "the case adds X3 -> X2",
     lambda f, s: f["assembly_type.json"][0]["precedence"].append(["X3", "X2"])),
    ("order-release", "ORDER_2 may start only at 50 s",
     lambda f, s: f["customer_order.json"]["orders"][1].update(earliest_start_s=50.0)),
    ("station-equipment", "ST1 now needs two robots",
     lambda f, s: _station_type(f, "ST1")["equipment"][1].update(count=2)),
    ("station-equipment", "S1 gets a second fixture",
     lambda f, s: (_station(s, "S1").equipment.append("rt1_3"),
                   s.equipment_moves.append(PlannedMove("rt1_3", "S1", R, A, 0.0, 20.0)))),
    ("spare-used", "S3 built with the spare robot",
     lambda f, s: _replace_unit(s, "S3", "rt2_1", "rt2_S1",
                                PlannedMove("rt2_S1", "S3", R, B, 310.0, 320.0))),
    ("unit-unknown", "S3 built with a unit that does not exist",
     lambda f, s: _replace_unit(s, "S3", "rt2_1", "rt2_9",
                                PlannedMove("rt2_9", "S3", A, B, 300.0, 320.0))),
    ("unit-unknown", "a transport by a unit that does not exist",
     lambda f, s: setattr(s.transports[0], "transporter", "T_9")),
    ("move-missing", "rt2_1 never moves to S3",
     lambda f, s: s.equipment_moves.remove(_move(s, "rt2_1", "S3"))),
    ("move-extra", "rt1_3 moves to S1 without being in it",
     lambda f, s: s.equipment_moves.append(PlannedMove("rt1_3", "S1", R, A, 0.0, 20.0))),
    ("station-setup-start", "S2's setup starts before its last unit arrives",
     lambda f, s: _set(_station(s, "S2"), setup_start_s=15.0, ready_s=35.0)()),
    ("station-ready", "S1 ready before its setup is done",
     lambda f, s: setattr(_station(s, "S1"), "ready_s", 45.0)),
    ("station-window", "Y1 starts before S2 is ready",
     lambda f, s: _times(_op(s, "AH-1-OP-Y1"), 30.0, 90.0)),
    ("station-dissolve", "S3 dissolves before Y3 ends",
     lambda f, s: setattr(_station(s, "S3"), "dissolve_s", 500.0)),
    ("station-overlap", "Y2 overlaps X2 on S1",
     lambda f, s: _times(_op(s, "AH-1-OP-Y2"), 190.0, 220.0)),
    ("cell-allowed", "A is no longer a station cell",
     lambda f, s: f["shop_floor.json"].update(station_cells=[[2, 0], [1, 1]])),
    ("cell-shared", "a second station at A while S1 stands there",
     lambda f, s: (s.stations.append(PlannedStation("S4", "ST2", A, ["rt1_3", "rt3_2"],
                                                    20.0, 40.0, 40.0)),
                   s.equipment_moves.extend([PlannedMove("rt1_3", "S4", R, A, 0.0, 20.0),
                                             PlannedMove("rt3_2", "S4", R, A, 10.0, 20.0)]))),
    ("station-abandoned", "S2, marked abandoned while forming, holds operations",
     lambda f, s: setattr(_station(s, "S2"), "extra",
                          {"abandoned": {"at_s": 20.0, "failed_units": ["rt1_2"]}})),
    ("unit-double-booked", "rt2_1 arrives at S3 while S1 still holds it",
     lambda f, s: _times(_move(s, "rt2_1", "S3"), 250.0, 270.0)),
    ("unit-release", "rt2_1 leaves S1 before it dissolves",
     lambda f, s: _times(_move(s, "rt2_1", "S3"), 290.0, 310.0)),
    ("unit-release", "rt1_1 leaves before time 0",
     lambda f, s: _times(_move(s, "rt1_1", "S1"), -5.0, 15.0)),
    ("unit-path", "rt2_1 claims to come from the resource area",
     lambda f, s: setattr(_move(s, "rt2_1", "S3"), "from_cell", R)),
    ("unit-travel", "rt2_1 moves too fast",
     lambda f, s: _times(_move(s, "rt2_1", "S3"), 300.0, 315.0)),
    ("transport-missing", "AH-1 is not carried from A to B",
     lambda f, s: s.transports.pop(2)),
    ("transport-extra", "a transport nobody needs",
     lambda f, s: s.transports.append(PlannedTransport("AH-0", "T_1", B, A, 300.0, 320.0))),
    ("transport-cells", "AH-0's transport leaves from the wrong cell",
     lambda f, s: setattr(s.transports[1], "from_cell", (0, 3))),
    ("transport-duration", "AH-1's first transport too slow",
     lambda f, s: _times(s.transports[0], 100.0, 125.0)),
    ("transport-window", "AH-0 carried away before X2 ends",
     lambda f, s: _times(s.transports[1], 195.0, 215.0)),
    ("transporter-kind", "a fixture carries AH-1",
     lambda f, s: setattr(s.transports[0], "transporter", "rt1_3")),
    ("transporter-overlap", "T_1 carries AH-1 and AH-0 at once",
     lambda f, s: _times(s.transports[0], 185.0, 205.0)),
    ("transporter-empty-travel", "T_1 picks AH-1 up at A before it can be back there",
     lambda f, s: _times(s.transports[2], 235.0, 255.0)),
    ("transport-chain", "AH-1's second leg does not leave from where the first one ended",
     lambda f, s: _legs(s, 2, [(A, R, 240.0), ((1, 0), B, 260.0)])),
]  # fmt: skip


def _rules(files: Files, schedule: Schedule) -> set[str]:
    case = Case.from_json_files(files, name="small")
    return {v.rule for v in check_schedule(case, schedule)}


def test_the_hand_schedule_is_valid() -> None:
    assert check_schedule(small_case(), valid_schedule()) == []


def test_the_valid_schedule_survives_a_json_round_trip() -> None:
    schedule = Schedule.from_json(valid_schedule().to_json())
    assert check_schedule(small_case(), schedule) == []


@pytest.mark.parametrize(
    ("rule", "mutation"),
    [pytest.param(rule, m, id=f"{rule}: {what}") for rule, what, m in MUTATIONS],
)
def test_each_broken_rule_is_reported_alone(rule: str, mutation: Mutation) -> None:
    files, schedule = small_case_files(), valid_schedule()
    mutation(files, schedule)
    assert _rules(files, schedule) == {rule}


def test_every_rule_is_broken_by_some_mutation() -> None:
    assert {rule for rule, _, _ in MUTATIONS} == set(RULES)


def test_spares_may_be_allowed_after_a_failure() -> None:
    schedule = valid_schedule()
    _replace_unit(schedule, "S3", "rt2_1", "rt2_S1", PlannedMove("rt2_S1", "S3", R, B, 310, 320))
    assert check_schedule(small_case(), schedule, allow_spares=True) == []


def test_a_formation_abandoned_after_a_failure_is_valid_without_setup() -> None:
    """A re-plan after a unit failed on its way to S4 at A lists S4 with the units that got
    there: short of its type's equipment, never set up, no work; the unit rules still hold."""
    schedule = valid_schedule()
    abandoned = {"abandoned": {"at_s": 5.0, "failed_units": ["rt1_3"]}}
    schedule.stations.append(PlannedStation("S4", "ST2", A, ["rt3_2"], 10.0, 10.0, 10.0, abandoned))
    schedule.equipment_moves.append(PlannedMove("rt3_2", "S4", R, A, 0.0, 10.0))
    assert check_schedule(small_case(), schedule) == []
    _station(schedule, "S4").dissolve_s = 25.0  # still there when S1's units arrive
    assert {v.rule for v in check_schedule(small_case(), schedule)} == {"cell-shared"}


# Chains of legs between two consecutive operations of an assembly (module doc of the
# checker): AH-1 goes from Y2 at A (ends 235) to Y3 at B (starts 470) and T_1 is free at
# A from 240; AH-0 waits at B between X3 (ends 260) and X4 (starts 390), same cell.
CHAINS: list[tuple[str, set[str], Mutation]] = [
    ("two legs A -> R -> B", set(),
     lambda f, s: _legs(s, 2, [(A, R, 240.0), (R, B, 250.0)])),
    ("two legs with a wait at R", set(),
     lambda f, s: _legs(s, 2, [(A, R, 240.0), (R, B, 300.0)])),
    ("three legs A -> B -> A -> B", set(),
     lambda f, s: _legs(s, 2, [(A, B, 240.0), (B, A, 260.0), (A, B, 280.0)])),
    ("round trip B -> A -> B inside a cell", set(),
     lambda f, s: s.transports.extend([PlannedTransport("AH-0", "T_1", B, A, 260.0, 280.0),
                                       PlannedTransport("AH-0", "T_1", A, B, 280.0, 300.0)])),
    ("a gap: the second leg leaves from [1, 0]", {"transport-chain"},
     lambda f, s: _legs(s, 2, [(A, R, 240.0), ((1, 0), B, 260.0)])),
    ("wrong order: R -> B before A -> R", {"transport-cells", "transport-chain"},
     lambda f, s: _legs(s, 2, [(R, B, 240.0), (A, R, 300.0)])),
    ("overlapping legs (two transporters)", {"transport-chain"},
     lambda f, s: (_second_transporter(f),
                   _legs(s, 2, [(A, R, 240.0), (R, B, 245.0, "T_2")]))),
    ("the chain does not reach B", {"transport-cells"},
     lambda f, s: _legs(s, 2, [(A, R, 240.0), (R, A, 250.0)])),
    ("the chain leaves from B", {"transport-cells"},
     lambda f, s: _legs(s, 2, [(B, R, 240.0), (R, B, 250.0)])),
    ("the last leg ends after Y3 starts", {"transport-window"},
     lambda f, s: _legs(s, 2, [(A, R, 240.0), (R, B, 465.0)])),
    ("a leg too slow", {"transport-duration"},
     lambda f, s: (_legs(s, 2, [(A, R, 240.0), (R, B, 250.0)]),
                   _times(s.transports[2], 240.0, 245.0))),
    ("a leg by a transporter still elsewhere", {"transporter-empty-travel"},
     lambda f, s: _legs(s, 2, [(A, R, 236.0), (R, B, 246.0)])),
    ("a round trip that does not come back", {"transport-cells"},
     lambda f, s: s.transports.extend([PlannedTransport("AH-0", "T_1", B, A, 260.0, 280.0),
                                       PlannedTransport("AH-0", "T_1", A, R, 280.0, 290.0)])),
    ("a lone trip away inside a cell", {"transport-extra"},
     lambda f, s: s.transports.append(PlannedTransport("AH-0", "T_1", B, A, 260.0, 280.0))),
]  # fmt: skip


@pytest.mark.parametrize(
    ("expected", "mutation"),
    [pytest.param(rules, m, id=what) for what, rules, m in CHAINS],
)
def test_chains_of_legs(expected: set[str], mutation: Mutation) -> None:
    files, schedule = small_case_files(), valid_schedule()
    mutation(files, schedule)
    assert _rules(files, schedule) == expected


def test_violations_name_rule_subject_and_reason() -> None:
    schedule = valid_schedule()
    _times(_op(schedule, "AH-0-OP-X1"), 50.0, 140.0)
    (v,) = check_schedule(small_case(), schedule)
    assert str(v) == "[duration] AH-0-OP-X1: lasts 90 s, ST1 takes 100 s"


def test_tolerance_absorbs_rounding() -> None:
    schedule = valid_schedule()
    _times(_op(schedule, "AH-0-OP-X1"), 50.004, 150.0)
    assert check_schedule(small_case(), schedule) == []


def test_cli_reports_valid_and_invalid(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    case_dir = tmp_path / "small"
    small_case().write(case_dir)
    good = tmp_path / "good.json"
    valid_schedule().write(good)
    assert run_check_schedule(case_dir, good) == 0
    assert "✓ valid: 7 operations, makespan 510 s" in capsys.readouterr().out

    broken = valid_schedule()
    broken.transports.pop(2)
    bad = tmp_path / "bad.json"
    broken.write(bad)
    assert run_check_schedule(case_dir, bad) == 1
    assert "[transport-missing] AH-1:" in capsys.readouterr().out
