"""The shop-floor map's model (lmas_kg/reporting/floor.py) on the tiny case, run for real:
the stations of the plan, positions on the L-paths, the initial cells, what is under way in
a run still going, a local fix's failure, and `lmas run`'s floor.html."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.reporting.floor import along_l_path, floor_model, position_at, record_floor_model
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.record import build_record
from support.floor import POSITIONS, URL, on_l_path, run
from support.paths import TINY, TINY_SCHEDULE


@pytest.fixture(scope="module")
def tiny_run():
    case, record = run()
    return case, record, record_floor_model(case, record)


@pytest.mark.parametrize("case", POSITIONS["cases"], ids=lambda c: c["name"])
def test_position_at_the_shared_cases(case):
    got = position_at(case["moves"], case["start_cell"], case["t"])
    assert got == pytest.approx(tuple(case["expected"]), abs=1e-12)


def test_every_station_of_the_plan_is_in_the_model_with_its_plan_times(tiny_run):
    _, record, model = tiny_run
    plan = {s["id"]: s for s in record["schedule"]["stations"]}
    got = {s["id"]: s for s in model["stations"]}
    assert set(got) == set(plan)
    for ident, s in plan.items():
        m = got[ident]
        assert m["cell"] == s["cell"] and m["equipment"] == s["equipment"]
        times = ("setup_start_s", "ready_s", "dissolve_s")
        assert [m[k] for k in times] == [s[k] for k in times]
        assert m["failed_units"] == [] and m["abandoned"] is False
        planned_ops = sorted(
            o["id"] for o in record["schedule"]["operations"] if o["station"] == ident
        )
        assert sorted(o["id"] for o in m["operations"]) == planned_ops
    assert model["horizon_s"] == 590.0 and model["now_s"] is None and model["failures"] == []
    assert {a["id"]: a["done_s"] for a in model["assemblies"]} == {"AH-0": 360.0, "AH-1": 590.0}


def test_the_grid_names_every_cell_and_the_resource_area(tiny_run):
    _, _, model = tiny_run
    grid = model["grid"]
    assert (grid["width"], grid["height"]) == (4, 4) and len(grid["cells"]) == 16
    kinds = {tuple(c["cell"]): c["kind"] for c in grid["cells"]}
    assert kinds[(0, 0)] == "resource" and grid["resource_area"] == [[0, 0]]
    assert set(kinds.values()) == {"resource", "allowed"}  # no station_cells: all but [0, 0]


def test_a_unit_in_the_middle_of_a_move_is_on_its_l_path(tiny_run):
    _, _, model = tiny_run
    seen = 0
    for mover in model["movers"]:
        for m in mover["moves"]:
            if m["from_cell"] == m["to_cell"] or m["end_s"] <= m["start_s"]:
                continue
            mid = (m["start_s"] + m["end_s"]) / 2
            p = position_at(mover["moves"], mover["start_cell"], mid)
            assert on_l_path(m["from_cell"], m["to_cell"], p), (mover["id"], m, p)
            assert p == along_l_path(m["from_cell"], m["to_cell"], 0.5)
            seen += 1
    assert seen >= 5  # three unit moves, an empty trip and a transport


def test_at_time_zero_everything_is_at_its_initial_cell(tiny_run):
    case, _, model = tiny_run
    start = {u.id: u.location for u in case.equipment}
    assert {m["id"] for m in model["movers"]} == set(start)
    for mover in model["movers"]:
        assert mover["start_cell"] == list(start[mover["id"]])
        assert position_at(mover["moves"], mover["start_cell"], 0.0) == start[mover["id"]]
    assert all(a["appear_s"] > 0 for a in model["assemblies"])  # none on the floor yet


def test_the_transporter_drives_empty_to_its_pick_up_and_carries_the_assembly(tiny_run):
    _, record, model = tiny_run
    assert record["executed"]["empty_trips"] == [
        {
            "transporter": "T_1",
            "from_cell": [0, 0],
            "to_cell": [1, 1],
            "start_s": 0.0,
            "end_s": 10.0,
        }
    ]
    (t1,) = [m for m in model["movers"] if m["kind"] == "transporter"]
    assert [(m["kind"], m["carrying"]) for m in t1["moves"]] == [
        ("empty", None),
        ("transport", "AH-0"),
    ]
    (a0,) = [a for a in model["assemblies"] if a["id"] == "AH-0"]
    assert a0["start_cell"] == [1, 1] and a0["appear_s"] == 50.0
    for t in (270.0, 273.0, 275.0, 280.0):
        assert position_at(a0["moves"], a0["start_cell"], t) == position_at(
            t1["moves"], t1["start_cell"], t
        )


def test_without_an_execution_only_the_initial_positions():
    store = KnowledgeStore()
    case = load_case(store, TINY)
    plan = Schedule.read(TINY_SCHEDULE).to_json()
    model = floor_model(case, plan, None)
    assert model["stations"] == [] and model["assemblies"] == [] and model["failures"] == []
    assert all(m["moves"] == [] for m in model["movers"])
    assert model["horizon_s"] == 590.0  # the plan's makespan
    assert floor_model(case, None, None)["horizon_s"] == 0.0


def test_a_run_still_going_shows_the_past_and_what_is_under_way():
    store = KnowledgeStore()
    case = load_case(store, TINY)
    plan = Schedule.read(TINY_SCHEDULE)
    store_schedule(store, plan)
    ex = Execution(store, case)
    ex.run(5.0)
    record = build_record(ex, plan).to_json()
    model = record_floor_model(case, record, now_s=ex.now)
    movers = {m["id"]: m for m in model["movers"]}
    (move,) = movers["rt1_1"]["moves"]
    assert move["under_way"] and (move["start_s"], move["end_s"]) == (0.0, 20.0)  # the plan's end
    assert position_at(movers["rt1_1"]["moves"], [0, 0], 5.0) == (0.5, 0.0)
    assert movers["rt2_1"]["moves"] == []  # its move starts at 10: not in the model yet
    (trip,) = movers["T_1"]["moves"]
    assert trip["kind"] == "empty" and trip["end_s"] == 10.0  # 10 m at 1 m/s
    assert model["stations"] == [] and model["assemblies"] == [] and model["now_s"] == 5.0
    ex.run(30.0)  # SH_1 in setup, SH_2 still forming
    record = build_record(ex, plan).to_json()
    model = record_floor_model(case, record, now_s=ex.now)
    (sh1,) = model["stations"]
    assert (sh1["id"], sh1["setup_start_s"], sh1["ready_s"], sh1["dissolve_s"]) == (
        "SH_1", 20.0, 50.0, 490.0,
    )  # fmt: skip
    ex.run(275.0)  # AH-0 on its way to SH_2, AH-1's first operation running at SH_1
    record = build_record(ex, plan).to_json()
    model = record_floor_model(case, record, now_s=ex.now)
    carried = next(a for a in model["assemblies"] if a["id"] == "AH-0")
    assert position_at(carried["moves"], carried["start_cell"], 275.0) == (2.0, 1.0)
    sh1 = next(s for s in model["stations"] if s["id"] == "SH_1")
    running = next(o for o in sh1["operations"] if o["id"] == "AH-1-OP-X_1")
    assert running["under_way"] and running["end_s"] == 370.0


def test_a_local_fix_shows_the_failure_and_the_re_formed_station():
    case, record = run("rt1_1@AH-0-OP-X_1:LOCAL_FIX")
    model = record_floor_model(case, record)
    assert model["failures"] == [{"unit": "rt1_1", "at_s": 150.0, "station": "SH_1"}]
    stations = {s["id"]: s for s in model["stations"]}
    assert stations["SH_1"]["failed_units"] == ["rt1_1"] and stations["SH_1"]["failed_s"] == 150.0
    assert stations["SH_1"]["continued_as"] == "SH_1-R1"
    again = stations["SH_1-R1"]
    assert again["re_formed_from"] == "SH_1" and again["failed_units"] == []
    spare = next(m for m in model["movers"] if m["id"] == "rt1_SPARE_1")
    assert spare["moves"][0]["station"] == "SH_1-R1"
    assert position_at(spare["moves"], spare["start_cell"], 170.0) == (1.0, 1.0)


def _tiny_copy(tmp_path: Path, animation: bool) -> Path:
    folder = tmp_path / "tiny"
    shutil.copytree(TINY, folder)
    orders = json.loads((folder / "customer_order.json").read_text())
    orders["optimization"]["animation"] = animation
    (folder / "customer_order.json").write_text(json.dumps(orders))
    return folder


@pytest.mark.parametrize(
    ("animation", "flag", "written"),
    [(False, True, True), (True, False, True), (False, False, False)],
)
def test_lmas_run_writes_floor_html_with_the_animation(tmp_path, animation, flag, written):
    from lmas_kg.cli.main import main

    case_dir, out = _tiny_copy(tmp_path, animation), tmp_path / "out"
    args = ["run", str(case_dir), "--schedule", str(TINY_SCHEDULE), "-o", str(out)]
    assert main(args + (["--animation"] if flag else [])) == 0
    assert (out / "gantt.html").exists()
    page = out / "floor.html"
    assert page.exists() == written
    if not written:
        return
    text = page.read_text(encoding="utf-8")
    embedded = re.search(r'<script type="application/json" id="floor-model">(.*?)</script>', text)
    assert embedded is not None
    model = json.loads(embedded.group(1))
    assert {s["id"] for s in model["stations"]} == {"SH_1", "SH_2", "SH_3"}
    assert "window.FloorMap" in text
    assert URL.findall(text) == []  # nothing to fetch: self-contained
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", text)
