"""Disruptions (UC2): failure injection and the switch mechanism holon's strategies.

The case is the execution tests' tiny one with one more rt1 and one more rt2 unit (so a
reorganisation has equipment to plan with); rt1 has a spare (rt1_SPARE_1), rt2 has none.
Every run checks: the executed record is valid by planning.md (spares allowed), every
operation is executed exactly once, and every transition in the event log is allowed.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pyoxigraph as ox
import pyshacl
import pytest
import rdflib

from lmas_kg.disruption import FailureSpecError, inject_failure, parse_failure
from lmas_kg.disruption.record import build_disruption_record
from lmas_kg.holons import hms
from lmas_kg.holons.sparql import render
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.query_files import iri, render_query
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.plan_graph import store_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.run_case import run_schedule
from lmas_kg.simulation.engine import Execution
from support.paths import FIXTURES, ROOT

SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
OPTIONS = {"replan_limit_s": 2.0, "charge_s": 5.0, "threads": 1}


@pytest.fixture(scope="module")
def case_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("disruption") / "tiny_plus"
    shutil.copytree(FIXTURES / "execution_tiny", folder)
    units = json.loads((folder / "assembly_equipment.json").read_text())
    units += [
        {"id": "rt1_3", "equipment_type": "rt1", "location": [0, 0]},
        {"id": "rt2_2", "equipment_type": "rt2", "location": [0, 0]},
    ]
    (folder / "assembly_equipment.json").write_text(json.dumps(units))
    return folder


def run(case_dir: Path, *failures: str, **options):
    store = KnowledgeStore()
    case = load_case(store, case_dir)
    record = run_schedule(
        store,
        case,
        Schedule.read(SCHEDULE),
        failures=[parse_failure(f) for f in failures],
        disruption=OPTIONS | options,
    )
    return store, case, record


def audit(store, case, record) -> None:
    """The executed record is valid, no operation lost or doubled, the log is clean."""
    assert check_schedule(case, record.executed, allow_spares=True) == []
    ids = [o.id for o in record.executed.operations]
    assert sorted(ids) == sorted(o.id for o in Schedule.read(SCHEDULE).operations)
    assert record.executed_completion_s is not None
    log = store.select(render("log_illegal_transitions")) + store.select(
        render("log_broken_chains")
    )
    assert log == []
    snap = hms.snapshot(store)
    assert {v.state for v in snap.values() if v.kind == "OrderHolon"} == {"DONE"}


def disruptions_in_graph(store) -> list[dict]:
    rows = store.select(render_query("disruption/disruptions"))
    return [{k: (v.value if v is not None else None) for k, v in r.items()} for r in rows]


def test_failure_specs():
    s = parse_failure("rt1_2@AH-0-OP-A_1_9:LOCAL_FIX")
    assert (s.unit, s.operation, s.at_s, s.strategy) == (
        "rt1_2",
        "AH-0-OP-A_1_9",
        None,
        "LOCAL_FIX",
    )
    s = parse_failure("rt1_2@t=13375.5:reorganization")
    assert (s.at_s, s.strategy) == (13375.5, "REORGANIZATION")
    assert parse_failure("rt1_2@now").strategy == "AUTO"
    for bad in ("rt1_2", "@x:AUTO", "rt1_2@t=x", "rt1_2@X:SOMETHING"):
        with pytest.raises(FailureSpecError):
            parse_failure(bad)


def test_local_fix_calls_the_spare_resets_up_and_slips_the_rest(case_dir):
    store, case, rec = run(case_dir, "rt1_1@AH-0-OP-X_1:LOCAL_FIX")
    audit(store, case, rec)
    (d,) = rec.disruptions
    assert d["strategy"] == "LOCAL_FIX" and d["chosen_by"] == "operator"
    assert d["replacement"] == "rt1_SPARE_1" and d["station"] == "SH_1"
    assert d["at_s"] == 150.0  # at the end of the operation
    assert d["handling_duration_s"] == pytest.approx(20.0 + 30.0)  # spare's trip + resetup
    assert rec.executed_completion_s == pytest.approx(590.0 + 50.0)  # slipped by the repair
    stations = {s.id: s for s in rec.executed.stations}
    first, again = stations["SH_1"], stations["SH_1-R1"]
    assert first.dissolve_s == 150.0 and "rt1_1" in first.equipment
    assert again.equipment == ["rt1_SPARE_1", "rt2_1"] and again.setup_start_s == 170.0
    assert again.extra["replaced"] == {
        "unit": "rt1_1", "left_s": 150.0, "replacement": "rt1_SPARE_1", "arrived_s": 170.0
    }  # fmt: skip
    assert stations["SH_3"].equipment == ["rt1_SPARE_1"]  # it took the failed unit's place
    snap = hms.snapshot(store)
    assert snap[ns.instance_iri("holon", "AEH-rt1_1")].state == "FAILURE"
    (g,) = disruptions_in_graph(store)
    assert g["strategy"].endswith("LOCAL_FIX") and g["replacement"].endswith("rt1_SPARE_1")
    assert float(g["duration"]) == pytest.approx(50.0)


def test_reorganization_replans_from_the_state_without_the_failed_unit(case_dir):
    store, case, rec = run(case_dir, "rt1_1@AH-0-OP-X_1:REORGANIZATION")
    audit(store, case, rec)
    (d,) = rec.disruptions
    assert d["strategy"] == "REORGANIZATION" and d["handling_duration_s"] == 5.0
    assert d["charge_s"] == 5.0 and d["predicted"]["REORGANIZATION"] == rec.schedule.makespan_s
    executed = {o.id: o for o in rec.executed.operations}
    assert executed["AH-0-OP-X_1"].end_s == 150.0  # history kept
    for o in rec.schedule.operations:  # the plan in force: nothing new before the charge
        if o.id != "AH-0-OP-X_1":
            assert o.start_s >= 155.0 - 1e-6
    assert all("rt1_1" not in s.equipment for s in rec.schedule.stations if s.id != "SH_1")
    assert rec.extra["superseded"][0]["makespan_s"] == 590.0
    assert store.ask(render_query("disruption/has_superseded_plan"))
    assert rec.executed_completion_s == pytest.approx(rec.schedule.makespan_s, abs=1e-6)


def test_a_sub_assembly_carried_to_the_failing_station_leaves_from_there(case_dir):
    # AH-0 is carried SH_1 [1, 1] -> SH_2 [2, 2] over [270, 280]; rt1_2 of SH_2 fails at 275,
    # before X_3 starts there. The re-plan puts X_3 elsewhere: the record keeps the executed
    # leg to [2, 2] and carries AH-0 on from there (a chain of legs, planning/checker/transport.py).
    store, case, rec = run(case_dir, "rt1_2@t=275:REORGANIZATION")
    audit(store, case, rec)  # the chain passes the checker, spares allowed
    (d,) = rec.disruptions
    assert d["strategy"] == "REORGANIZATION"
    ops = {o.id: o for o in rec.executed.operations}
    stations = {s.id: s for s in rec.executed.stations}
    x2, x3 = ops["AH-0-OP-X_2"], ops["AH-0-OP-X_3"]
    assert x3.station != "SH_2" and stations[x3.station].cell != (2, 2)
    legs = sorted(
        (t for t in rec.executed.transports if t.assembly == "AH-0"), key=lambda t: t.start_s
    )
    assert [(tuple(t.from_cell), tuple(t.to_cell)) for t in legs] == [
        ((1, 1), (2, 2)),
        ((2, 2), tuple(stations[x3.station].cell)),
    ]
    assert (legs[0].start_s, legs[0].end_s) == (270.0, 280.0)  # executed before the failure
    assert x2.end_s <= legs[0].start_s and legs[0].end_s <= legs[1].start_s
    assert legs[1].end_s <= x3.start_s + 1e-6


def test_no_spare_falls_back_to_reorganization(case_dir):
    store, case, rec = run(case_dir, "rt2_1@AH-0-OP-X_1:LOCAL_FIX")
    audit(store, case, rec)
    (d,) = rec.disruptions
    assert d["requested"] == "LOCAL_FIX" and d["strategy"] == "REORGANIZATION"
    assert "LOCAL_FIX impossible" in d["fallback"]
    (g,) = disruptions_in_graph(store)
    assert "LOCAL_FIX impossible" in g["cause"]


@pytest.mark.parametrize("at", [10.0, 30.0])  # moving to the station / during its setup
def test_a_failure_while_the_station_forms_is_a_resetup(case_dir, at):
    store, case, rec = run(case_dir, f"rt1_1@t={at}:LOCAL_FIX")
    audit(store, case, rec)
    (d,) = rec.disruptions
    assert d["while"] == "station forming" and d["at_s"] == at
    sh1 = next(s for s in rec.executed.stations if s.id == "SH_1")
    assert sh1.equipment == ["rt1_SPARE_1", "rt2_1"]
    spare_in = max(m.end_s for m in rec.executed.equipment_moves if m.station == "SH_1")
    assert sh1.setup_start_s == spare_in and sh1.ready_s == spare_in + 30.0
    sh1 = ns.instance_iri("holon", "SH-SH_1")
    events = store.select(render("holon_transitions", holon=iri(sh1)))
    chain = [(r["from"].value.rsplit("_", 1)[-1], r["to"].value.rsplit("#", 1)[-1]) for r in events]
    assert ("SETUP", "Station_FAILURE") in chain and ("FAILURE", "Station_IN_SETUP") in chain


@pytest.mark.parametrize(
    ("unit", "at"),
    [
        ("rt1_1", 5.0),  # SH_1: the failed unit on its way, rt2_1 not left yet
        ("rt2_1", 5.0),  # SH_1: rt2_1 not left yet, rt1_1 on its way
        ("rt1_2", 5.0),  # SH_2: its only unit on its way
        ("rt1_1", 30.0),  # SH_1: both there, setting up
        ("rt2_1", 45.0),
    ],
)
def test_reorganization_while_the_first_stations_form(case_dir, unit, at):
    store, case, rec = run(case_dir, f"{unit}@t={at}:REORGANIZATION")
    audit(store, case, rec)  # valid, every operation once, every transition allowed
    (d,) = rec.disruptions
    assert d["strategy"] == "REORGANIZATION" and d["while"] == "station forming"
    old = {s.id: s for s in Schedule.read(SCHEDULE).stations}
    failing = next(s for s in old.values() if unit in s.equipment and s.setup_start_s >= 20.0)
    executed = {s.id: s for s in rec.executed.stations}
    # the abandoned formation: only the sound units that reached it, no work, no setup
    gone = executed.get(failing.id)
    if gone is not None:
        assert gone.extra["abandoned"]["failed_units"] == [unit]
        assert unit not in gone.equipment and gone.equipment
        assert gone.setup_start_s == gone.ready_s == gone.dissolve_s >= at
        assert not [o for o in rec.executed.operations if o.station == failing.id]
    # the failed unit serves no station after the failure; new stations get new names
    for s in rec.executed.stations:
        if s.setup_start_s > at:
            assert unit not in s.equipment
        if s.id in old and s.id != failing.id and "abandoned" not in s.extra:
            assert s.station_type == old[s.id].station_type and s.cell == old[s.id].cell


@pytest.mark.parametrize(
    "failures",
    [
        # SH_2 abandoned (its only unit failed on the way), then a second re-plan: its new
        # stations must not take the id SH_2 again (that holon is RESOLVED)
        ("rt1_2@t=5:REORGANIZATION", "rt2_2@t=145:REORGANIZATION"),
        # SH_1 abandoned with rt2_1 in it; the second re-plan keeps it as it was
        ("rt1_1@t=45:REORGANIZATION", "rt1_3@t=240:REORGANIZATION"),
        ("rt2_1@t=25:LOCAL_FIX", "rt1_1@t=500:REORGANIZATION"),
    ],
)
def test_a_second_reorganization_after_an_abandoned_formation(case_dir, failures):
    store, case, rec = run(case_dir, *failures)
    audit(store, case, rec)
    assert [d["strategy"] for d in rec.disruptions] == ["REORGANIZATION", "REORGANIZATION"]
    ids = [s.id for s in rec.executed.stations]
    assert len(ids) == len(set(ids))


def test_the_only_unit_of_a_station_with_no_work_left_fails(case_dir):
    # rt1_2 fails at 300 s while SH_2 (its only unit) runs its last operation, X_3 of AH-0
    # (280-360): SA21 lets X_3 finish; nothing is left there, so no spare is called
    store, case, rec = run(case_dir, "rt1_2@t=300:LOCAL_FIX")
    audit(store, case, rec)
    (d,) = rec.disruptions
    assert d["strategy"] == "LOCAL_FIX" and d["replacement"] is None and d["at_s"] == 360.0
    sh2 = next(s for s in rec.executed.stations if s.id == "SH_2")
    assert sh2.equipment == ["rt1_2"] and sh2.extra["failed_unit"] == "rt1_2"
    assert rec.executed_completion_s == 590.0  # nothing else slips


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        ("T_1@t=5:AUTO", "T_1 is a transporter"),
        ("rt9_9@t=5:AUTO", "no equipment unit 'rt9_9'"),
        ("rt1_1@AH-7-OP-X_1:AUTO", "No planned operation 'AH-7-OP-X_1'"),
    ],
)
def test_a_failure_that_cannot_happen_is_refused(case_dir, spec, says):
    with pytest.raises(FailureSpecError, match=re.escape(says)):
        run(case_dir, spec)


def test_auto_predicts_both_and_takes_the_earlier(case_dir):
    store, case, rec = run(case_dir, "rt1_1@AH-0-OP-X_1:AUTO")
    audit(store, case, rec)
    (d,) = rec.disruptions
    assert d["chosen_by"] == "auto" and set(d["predicted"]) == {"LOCAL_FIX", "REORGANIZATION"}
    p = d["predicted"]
    assert d["strategy"] == min(p, key=lambda k: (p[k], k != "LOCAL_FIX"))
    assert rec.executed_completion_s == pytest.approx(p[d["strategy"]], abs=0.01)
    # the local fix predicted by a forward simulation is what a local fix gives, delayed by
    # the decision (the re-plan budget charged to the clock)
    _, _, lf = run(case_dir, "rt1_1@AH-0-OP-X_1:LOCAL_FIX")
    assert lf.executed_completion_s <= p["LOCAL_FIX"] <= lf.executed_completion_s + 5.0 + 1e-6
    rows = store.select(render_query("disruption/predictions"))
    assert {r["strategy"].value.rsplit("#", 1)[-1] for r in rows} == {"LOCAL_FIX", "REORGANIZATION"}
    assert "auto:" in disruptions_in_graph(store)[0]["cause"]
    # the event log with the disruption still conforms to the execution log's shape
    data = rdflib.Graph()
    for graph in (ns.EXECUTION_GRAPH, ns.ONTOLOGY_GRAPH):
        data.parse(data=store.dump_graph(graph, ox.RdfFormat.N_TRIPLES), format="nt")
    shapes = rdflib.Graph().parse(ROOT / "shapes" / "execution_log.ttl")
    conforms, _, text = pyshacl.validate(data, shacl_graph=shapes, advanced=True)
    assert conforms, text


def test_two_failures_in_one_run(case_dir):
    # a local fix of SH_1, then SH_2's unit fails; the spare is taken: no local fix possible
    store, case, rec = run(case_dir, "rt1_1@AH-0-OP-X_1:LOCAL_FIX", "rt1_2@t=200:AUTO")
    audit(store, case, rec)
    first, second = rec.disruptions
    assert first["strategy"] == "LOCAL_FIX" and first["replacement"] == "rt1_SPARE_1"
    assert second["strategy"] == "REORGANIZATION" and second["predicted"]["LOCAL_FIX"] is None
    assert len(disruptions_in_graph(store)) == 2
    snap = hms.snapshot(store)
    for unit in ("rt1_1", "rt1_2"):
        assert snap[ns.instance_iri("holon", f"AEH-{unit}")].state == "FAILURE"


def test_inject_failure_from_the_api_and_the_cli(case_dir, tmp_path):
    store = KnowledgeStore()
    case = load_case(store, case_dir)
    schedule = Schedule.read(SCHEDULE)
    store_schedule(store, schedule)
    ex = Execution(store, case)
    ex.run(until=100.0)
    inject_failure(ex, "rt1_1", at=None, strategy="LOCAL_FIX", **OPTIONS)  # now: SA21 waits
    ex.run()
    rec = build_disruption_record(ex, ex.disruptions)
    audit(store, case, rec)
    assert rec.disruptions[0]["at_s"] == 150.0 and rec.disruptions[0]["injected_at_s"] == 100.0
    # set time backwards replays the same decisions
    done = rec.executed_completion_s
    ex.set_time(120.0)
    ex.run()
    assert build_disruption_record(ex, ex.disruptions).executed_completion_s == done

    from lmas_kg.cli.main import main

    out = tmp_path / "out"
    args = ["run", str(case_dir), "--schedule", str(SCHEDULE), "-o", str(out)]
    args += ["--fail", "rt1_1@AH-0-OP-X_1:LOCAL_FIX", "--charge-s", "5", "--replan-limit", "2"]
    assert main(args) == 0
    record = json.loads((out / "execution.json").read_text())
    (d,) = record["disruptions"]
    assert {"unit", "station", "at_s", "strategy", "chosen_by", "predicted",
            "handling_duration_s", "replacement"} <= set(d)  # fmt: skip
    assert d["replacement"] == "rt1_SPARE_1"


H7 = FIXTURES / "disruption_h7"  # the generator's h7 (seed 0) and a 15 s plan of it
H7_SCHEDULE = FIXTURES / "disruption_h7_schedule.json"


def test_a_station_whose_unit_is_promised_to_a_later_kept_one_takes_no_new_work(monkeypatch):
    # rt1_4 fails at the end of AH-1-OP-A_3_9 (20 397 s). SH_26 at [0, 1] still runs
    # AH-0-OP-A_3_7 (to 20 769.3); its unit rt1_1 is also in SH_35 at [1, 0], kept by the
    # re-plan (an assembly is on its way there) with rt1_1's move to it (20 799.3) as
    # history. The planner counts units by type only: it could put new work on SH_26 past
    # 20 799.3, rt1_1 in two stations at once; in the execution rt1_1 then waits for SH_26 to
    # be RESOLVED (equipment_can_move.rq), SH_35 for rt1_1, SH_26 for work that needs SH_35:
    # the run stopped after 56 of the 107 operations.
    import lmas_kg.planning.scheduler as scheduler

    real_plan, asked = scheduler.plan, []

    def plan(case, **kw):
        answer = real_plan(case, **kw)
        asked.append((kw["state"], answer))
        return answer

    monkeypatch.setattr(scheduler, "plan", plan)
    store = KnowledgeStore()
    case = load_case(store, H7)
    schedule = Schedule.read(H7_SCHEDULE)
    rec = run_schedule(
        store,
        case,
        schedule,
        failures=[parse_failure("rt1_4@AH-1-OP-A_3_9:REORGANIZATION")],
        disruption={"replan_limit_s": 2.0, "charge_s": 10.0, "threads": 2},
    )
    ((state, answer),) = asked
    sh26, sh35 = state.stations["SH_26"], state.stations["SH_35"]
    assert "rt1_1" in sh26.equipment and "rt1_1" in sh35.equipment
    assert sh26.dissolve_s is None and not sh26.accepts_new_work
    assert sh35.accepts_new_work  # the last kept station of its units takes work
    assert check_schedule(case, answer, allow_spares=True) == []
    new_sh26 = next(s for s in answer.stations if s.id == "SH_26")
    assert new_sh26.dissolve_s == pytest.approx(20769.3, abs=0.1)
    # the run goes to the end: every operation once, valid, every order done
    assert check_schedule(case, rec.executed, allow_spares=True) == []
    ids = [o.id for o in rec.executed.operations]
    assert sorted(ids) == sorted(o.id for o in schedule.operations)
    assert rec.executed_completion_s is not None
    snap = hms.snapshot(store)
    assert {v.state for v in snap.values() if v.kind == "OrderHolon"} == {"DONE"}


def test_the_charge_never_holds_a_station_whose_successor_is_under_way():
    """SH_1 ([1, 1], rt1_1) has finished its work at 100 s and dissolves at 120; SH_2 on the
    same cell takes rt1_1 on, and rt2_1 is already travelling to it (since 90). Re-planned at
    100 s and charged 5 s: SH_2's new work moves 5 s later, SH_1 still dissolves at 120 (held
    longer it would keep the cell and rt1_1 from SH_2, and rt2_1 would wait on its way)."""
    from lmas_kg.disruption.state import shifted
    from lmas_kg.knowledge.loading import read_case
    from lmas_kg.planning.problem import PlanningState
    from lmas_kg.planning.schedule import PlannedMove, PlannedOperation, PlannedStation

    store = KnowledgeStore()
    load_case(store, FIXTURES / "execution_tiny")
    case = read_case(store)
    plan = Schedule(
        case="tiny", status="feasible", makespan_s=250.0, lower_bound_s=None, gap=None,
        solve_time_s=0.0, solver={},
        stations=[
            PlannedStation("SH_1", "ST_2", (1, 1), ["rt1_1"], 0.0, 20.0, 120.0),
            PlannedStation("SH_2", "ST_1", (1, 1), ["rt1_1", "rt2_1"], 120.0, 150.0, 250.0),
        ],
        operations=[
            PlannedOperation("AH-0-OP-X_3", "AH-0", "ORDER_1", "X_3", "SH_1", 20.0, 100.0),
            PlannedOperation("AH-1-OP-X_1", "AH-1", "ORDER_1", "X_1", "SH_2", 150.0, 250.0),
        ],
        equipment_moves=[
            PlannedMove("rt1_1", "SH_1", (0, 0), (1, 1), 0.0, 0.0),
            PlannedMove("rt2_1", "SH_2", (0, 0), (1, 1), 90.0, 120.0),
            PlannedMove("rt1_1", "SH_2", (1, 1), (1, 1), 120.0, 120.0),
        ],
    )  # fmt: skip
    state = PlanningState.from_schedule(case, plan, 100.0)
    assert set(state.stations) == {"SH_1", "SH_2"}  # SH_2: a unit is on its way
    out = shifted(plan, state, 5.0)
    stations = {s.id: s for s in out.stations}
    assert stations["SH_1"].dissolve_s == 120.0
    assert (stations["SH_2"].setup_start_s, stations["SH_2"].dissolve_s) == (120.0, 255.0)
    assert {o.id: o.start_s for o in out.operations} == {"AH-0-OP-X_3": 20.0, "AH-1-OP-X_1": 155.0}
