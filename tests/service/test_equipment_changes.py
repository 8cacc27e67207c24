"""Equipment changes while the factory runs (issue 14, item 6): a unit added, a unit out for
a maintenance window, returned early; planned live from the state, recorded in the graph.

The tiny execution case (tests/fixtures/execution_tiny: rt1_1, rt1_2, rt2_1, one
transporter; ST_1 needs rt1 + rt2, ST_2 one rt1) and its schedule (SH_2 with rt1_2 stands
idle from 60, SH_1 with rt1_1 and rt2_1 works until 490).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lmas_kg.knowledge.loading import load_case, read_case
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.knowledge.violations import InvalidInput
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.equipment_changes import changes, windows
from lmas_kg.service.errors import Conflict, NotFound
from lmas_kg.service.facade import Service
from lmas_kg.service.run_case import (
    MaintenanceWindow,
    RunError,
    UnitArrival,
    parse_maintenance,
    run_schedule,
)
from lmas_kg.simulation.record import ExecutionRecord
from support.live import CASE, LIVE, SCHEDULE, audit, start_planned, tiny_files

NEW_UNIT = {"id": "rt2_2", "equipment_type": "rt2", "location": [0, 0]}


def run(**changes_: object) -> tuple[KnowledgeStore, ExecutionRecord]:
    store = KnowledgeStore()
    case = load_case(store, CASE)
    record = run_schedule(store, case, Schedule.read(SCHEDULE), live=LIVE, **changes_)  # type: ignore[arg-type]
    return store, record


@pytest.fixture(scope="module")
def unchanged() -> ExecutionRecord:
    return run()[1]


def busy(record: ExecutionRecord, unit: str) -> list[tuple[float, float]]:
    """When `unit` moved or stood in a station, in the executed record."""
    ex = record.executed
    spans = [(m.start_s, m.end_s) for m in ex.equipment_moves if m.equipment == unit]
    return spans + [(s.setup_start_s, s.dissolve_s) for s in ex.stations if unit in s.equipment]


def test_a_unit_added_mid_run_is_planned_with_and_used(unchanged):
    store, record = run(units=[UnitArrival("new.json", NEW_UNIT, 100.0)])
    audit(store, record, unchanged, 100.0)
    assert "rt2_2" in {u.id for u in read_case(store).equipment}
    assert busy(record, "rt2_2")  # a second ST_1 station: the work is done earlier
    assert record.executed_completion_s < unchanged.executed_completion_s
    (replan,) = record.extra["live_replans"]
    assert replan["equipment"] == ["rt2_2 added"] and replan["orders"] == []
    (change,) = changes(store)
    assert (change["kind"], change["unit"], change["at_s"]) == ("added", "rt2_2", 100.0)


def test_a_maintenance_window_mid_run_keeps_the_unit_idle_in_it(unchanged):
    store, record = run(maintenance=[MaintenanceWindow("rt1_2", 100.0, 700.0)])
    audit(store, record, unchanged, 100.0)
    # SH_2 (idle, nothing frozen) dissolves once the planner has answered (charge 5 s)
    for start, end in busy(record, "rt1_2"):
        assert end <= 100.0 + LIVE["charge_s"] + 0.2 or start >= 700.0, (start, end)
    assert [r["equipment"] for r in record.extra["live_replans"]] == [
        ["rt1_2 out until 700 s"], ["rt1_2 back"]]  # fmt: skip
    assert windows(store)["rt1_2"].until_s == 700.0


def test_a_unit_returned_early_is_planned_with_again(unchanged):
    store, record = run(maintenance=[MaintenanceWindow("rt1_2", 100.0, 300.0)])
    audit(store, record, unchanged, 100.0)
    spans = busy(record, "rt1_2")
    assert all(e <= 105.2 or s >= 300.0 for s, e in spans)
    assert any(s >= 300.0 for s, _ in spans)  # back at work after the window


def test_taking_out_the_last_unit_a_station_needs_finds_no_plan():
    with pytest.raises(RunError, match="missing 1 x rt2"):
        run(maintenance=[MaintenanceWindow("rt2_1", 100.0, 700.0)])


@pytest.mark.parametrize(
    ("text", "says"),
    [("rt1_2@100", "UNIT@FROM-UNTIL"), ("rt1_2@300-200", "FROM < UNTIL"), ("@1-2", "UNIT@")],
)
def test_bad_maintenance_options_say_what_is_wrong(text, says):
    with pytest.raises(RunError, match=says):
        parse_maintenance(text)


# -- the service ------------------------------------------------------------------------


def done(svc: Service, answer: dict) -> None:
    assert answer["job"] is not None
    job = svc.wait_for_job(answer["job"], 60)
    assert job.status == "done", job.error


def finish(svc: Service) -> Schedule:
    sim = svc.simulation
    sim.set_time(100_000.0)
    executed = Schedule.from_json(svc.execution_record()["executed"])
    assert check_schedule(read_case(svc.store), executed, allow_spares=True) == []
    assert {o.assembly for o in executed.operations} == {"AH-0", "AH-1"}
    return executed


def test_service_maintenance_then_return_during_a_run(service: Service):
    start_planned(service)
    service.simulation.set_time(100.0)  # paused at 100
    done(service, service.start_maintenance("rt1_2", {"until_s": 5000.0}, requested_by="t"))
    view = service.equipment()
    unit = next(u for u in view["units"] if u["id"] == "rt1_2")
    assert unit["maintenance"] == {"from_s": 100.0, "until_s": 5000.0}
    assert unit["available"] is False
    service.simulation.set_time(300.0)
    done(service, service.end_maintenance("rt1_2", requested_by="t"))
    assert [c["kind"] for c in service.equipment()["changes"]] == ["maintenance", "returned"]
    assert windows(service.store)["rt1_2"].until_s == 300.0
    executed = finish(service)
    for s in executed.stations:
        if "rt1_2" in s.equipment:
            assert s.dissolve_s <= 100.1 or s.setup_start_s >= 300.0, s


def test_service_window_end_gives_the_unit_work_again(service: Service):
    start_planned(service)
    service.simulation.set_time(100.0)
    done(service, service.start_maintenance("rt1_2", {"until_s": 300.0}, requested_by="t"))
    executed = finish(service)  # the clock's wake-up at 300 re-plans with rt1_2 back
    spans = [(s.setup_start_s, s.dissolve_s) for s in executed.stations if "rt1_2" in s.equipment]
    assert all(e <= 100.1 or s >= 300.0 for s, e in spans)
    assert any(s >= 300.0 for s, _ in spans)


def test_service_unit_added_during_a_run_gets_a_holon(service: Service):
    start_planned(service)
    service.simulation.set_time(100.0)
    answer = service.add_equipment(NEW_UNIT, requested_by="t")
    assert answer["unit"] == NEW_UNIT and answer["change"]["kind"] == "added"
    done(service, answer)
    unit = next(u for u in service.equipment()["units"] if u["id"] == "rt2_2")
    assert unit["added"] and unit["state"] == "IDLE" and unit["cell"] == [0, 0]
    executed = finish(service)
    assert any("rt2_2" in s.equipment for s in executed.stations)


def test_maintenance_before_a_run_is_part_of_the_next_plan(service: Service):
    service.put_knowledge(tiny_files())
    answer = service.start_maintenance("rt1_2", {"until_s": 400.0}, requested_by="t")
    assert answer["job"] is None  # no plan yet: the change is part of the next one
    assert service.wait_for_job(service.plan_now().id, 60).status == "done"
    moves = [m for m in service.schedule().equipment_moves if m.equipment == "rt1_2"]
    assert all(m.start_s >= 400.0 for m in moves)


def test_bad_equipment_changes_are_refused_and_nothing_changes(service: Service):
    start_planned(service)
    service.simulation.set_time(100.0)
    plan_before = service.schedule().to_json()

    def refused(error: type[Exception], call, *args) -> Exception:
        with pytest.raises(error) as err:
            call(*args, requested_by="t")
        return err.value

    def where(exc: Exception) -> list[tuple[str, str, str]]:
        assert isinstance(exc, InvalidInput)
        return [(v.file, v.location, v.rule) for v in exc.violations]

    add = service.add_equipment
    assert where(refused(InvalidInput, add, NEW_UNIT | {"equipment_type": "rtX"})) == [
        ("assembly_equipment.json", "/equipment_type", "id-resolves")]  # fmt: skip
    assert where(refused(InvalidInput, add, NEW_UNIT | {"id": "rt1_1"})) == [
        ("assembly_equipment.json", "/id", "id-unique")]  # fmt: skip
    assert where(refused(InvalidInput, add, NEW_UNIT | {"location": [9, 9]})) == [
        ("assembly_equipment.json", "/location", "cell-in-grid")]  # fmt: skip
    start = service.start_maintenance
    assert refused(NotFound, start, "rt9", {"until_s": 500.0}).rule == "equipment"
    assert where(refused(InvalidInput, start, "rt1_2", {"until_s": 50.0})) == [
        ("maintenance", "/until_s", "window-order")]  # fmt: skip
    assert where(refused(InvalidInput, start, "rt1_2", {"from_s": 10.0, "until_s": 500.0})) == [
        ("maintenance", "/from_s", "window-not-past")]  # fmt: skip
    assert where(refused(InvalidInput, start, "T_1", {"until_s": 500.0})) == [
        ("maintenance", "/", "station-equipment")]  # fmt: skip
    too_few = refused(Conflict, start, "rt2_1", {"until_s": 500.0})
    assert isinstance(too_few, Conflict) and too_few.rule == "too-few-units"
    assert "rt2" in too_few.message and "X_1" in too_few.message
    assert refused(Conflict, service.end_maintenance, "rt1_2").rule == "not-in-maintenance"
    assert service.equipment()["changes"] == []
    assert [u.id for u in read_case(service.store).equipment] == [
        "rt1_1", "rt1_2", "rt1_SPARE_1", "rt2_1", "T_1"]  # fmt: skip
    assert service.schedule().to_json() == plan_before


def test_lmas_run_with_equipment_changes(tmp_path: Path, capsys):
    from lmas_kg.cli.main import main

    unit = tmp_path / "unit.json"
    unit.write_text(json.dumps(NEW_UNIT))
    out = tmp_path / "out"
    argv = ["run", str(CASE), "--schedule", str(SCHEDULE), "-o", str(out), "--threads", "1",
            "--replan-limit", "2", "--charge-s", "5", "--add-unit", f"{unit}@t=100",
            "--maintenance", "rt1_1@150-900"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "units  at 100.0 s    rt2_2 added: replan" in printed
    assert "rt1_1 out until 900 s" in printed
    record = json.loads((out / "execution.json").read_text())
    assert [r["equipment"] for r in record["live_replans"]] == [
        ["rt2_2 added"], ["rt1_1 out until 900 s"], ["rt1_1 back"]]  # fmt: skip
    assert main([*argv[:-1], "rt1_1@soon"]) == 1
    assert "UNIT@FROM-UNTIL" in capsys.readouterr().err
