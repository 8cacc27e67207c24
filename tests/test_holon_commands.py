"""The holons' operator services (R35, R37; thesis figures 36 and 45) on the tiny case:
each accepted in a state that allows it, with its effect on the execution, and refused in
one that does not.

The tiny plan: SH_1 (ready 50) runs AH-0-OP-X_1 50-150, AH-0-OP-X_2 150-270,
AH-1-OP-X_1 270-370, AH-1-OP-X_2 370-490; SH_2 (setup 40-60, IDLE from 60) runs
AH-0-OP-X_3 280-360; SH_3 runs AH-1-OP-X_3 510-590."""

from __future__ import annotations

import pytest

from lmas_kg.holons import hms
from lmas_kg.holons.sparql import render
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.simulation.engine import Execution
from lmas_kg.simulation.record import build_record
from support.paths import TINY_SCHEDULE

# a paused or held operation runs later or longer than planned: the rules about the plan's
# durations and its completion do not apply to the executed record then
TIMING = {"duration", "makespan"}


def holon(ident: str) -> str:
    return ns.instance_iri("holon", ident)


def state(ex: Execution, ident: str) -> str | None:
    return hms.snapshot(ex.store)[holon(ident)].state


def allows(ex: Execution, ident: str) -> list[str]:
    view = hms.snapshot(ex.store)[holon(ident)]
    return hms.holon_allows(ex.system, hms.KIND_OF_CLASS[view.kind], view.holon, view.state)


def executed(ex: Execution) -> dict[str, tuple[float | None, float | None]]:
    rows = ex.store.select(render("executed_operations"))

    def num(term: object) -> float | None:
        return None if term is None else float(term.value)  # type: ignore[attr-defined]

    return {r["id"].value: (num(r.get("start")), num(r.get("end"))) for r in rows}


def record_violations(ex: Execution) -> set[str]:
    record = build_record(ex, Schedule.read(TINY_SCHEDULE))
    return {v.rule for v in check_schedule(ex.case, record.executed)}


def finish(ex: Execution) -> None:
    ex.run()
    assert ex.finished and state(ex, "OH-ORDER_1-AH-0") == state(ex, "OH-ORDER_1-AH-1") == "DONE"


def test_the_command_table_follows_the_state_models(tiny_execution):
    table = hms.command_table(tiny_execution.store)
    assert table["StationHolon"] == {
        "IDLE": ["pause", "replan"],
        "IN_PROCESS": ["pause"],
        "PAUSED": ["unpause"],
        "IN_REPLAN": ["resetup", "update_schedule"],
    }
    assert table["AssemblyEquipmentHolon"] == {
        "IN_MOTION": ["abort"], "SETUP": ["abort"], "IN_PROCESS": ["abort"],
    }  # fmt: skip
    assert table["OrderHolon"]["IN_PROCESS"] == ["pause", "replan"]
    assert table["OrderHolon"]["PAUSED"] == ["unpause", "replan"]
    assert table["OrderHolon"]["IN_REPLAN"] == ["update_schedule"]
    assert "PLANNED" in table["OrderHolon"] and "pause" not in table["OrderHolon"]["PLANNED"]


def test_station_pause_suspends_its_running_operation_and_unpause_resumes_it(tiny_execution):
    ex = tiny_execution
    ex.run(until=200.0)  # AH-0-OP-X_2 runs 150-270 on SH_1
    assert allows(ex, "SH-SH_1") == ["pause"]
    hms.pause_station(ex.system, "SH_1")
    assert state(ex, "SH-SH_1") == "PAUSED" and state(ex, "OH-ORDER_1-AH-0") == "IN_PROCESS"
    assert allows(ex, "SH-SH_1") == ["unpause"]
    ex.run(until=300.0)
    assert state(ex, "SH-SH_1") == "PAUSED"
    assert executed(ex)["AH-0-OP-X_2"][1] is None  # its processing clock stands still
    hms.unpause_station(ex.system, "SH_1")
    assert state(ex, "SH-SH_1") == "IN_PROCESS"
    finish(ex)
    assert executed(ex)["AH-0-OP-X_2"] == pytest.approx((150.0, 270.0 + 100.0))
    assert record_violations(ex) <= TIMING


def test_an_idle_station_paused_starts_nothing_until_unpaused(tiny_execution):
    ex = tiny_execution
    ex.run(until=100.0)
    assert state(ex, "SH-SH_2") == "IDLE"
    hms.pause_station(ex.system, "SH_2")
    ex.run(until=400.0)
    assert executed(ex)["AH-0-OP-X_3"] == (None, None)  # planned 280
    hms.unpause_station(ex.system, "SH_2")
    assert state(ex, "SH-SH_2") in ("IDLE", "IN_PROCESS")
    finish(ex)
    assert executed(ex)["AH-0-OP-X_3"] == pytest.approx((400.0, 480.0))
    assert record_violations(ex) <= TIMING


def test_station_replan_holds_new_work_and_update_schedule_releases_it(tiny_execution):
    ex = tiny_execution
    ex.run(until=100.0)
    assert allows(ex, "SH-SH_2") == ["pause", "replan"]
    hms.replan_station(ex.system, "SH_2")
    assert state(ex, "SH-SH_2") == "IN_REPLAN"
    assert allows(ex, "SH-SH_2") == ["resetup", "update_schedule"]
    ex.run(until=300.0)
    assert executed(ex)["AH-0-OP-X_3"] == (None, None)
    hms.update_station_schedule(ex.system, "SH_2")
    assert state(ex, "SH-SH_2") in ("IDLE", "IN_PROCESS")
    finish(ex)
    assert executed(ex)["AH-0-OP-X_3"] == pytest.approx((300.0, 380.0))
    assert record_violations(ex) <= TIMING


def test_station_resetup_takes_its_setup_time_again_then_goes_on(tiny_execution):
    ex = tiny_execution
    ex.run(until=100.0)
    hms.replan_station(ex.system, "SH_2")
    ex.run(until=400.0)
    hms.resetup_station(ex.system, "SH_2")  # SH_2's setup takes 20 s (40-60)
    assert state(ex, "SH-SH_2") == "IN_SETUP" and allows(ex, "SH-SH_2") == []
    assert state(ex, "AEH-rt1_2") == "SETUP"  # its unit stays in the station
    ex.run(until=410.0)
    assert state(ex, "SH-SH_2") == "IN_SETUP"
    finish(ex)
    station = ex.world.stations[ns.instance_iri("station", "SH_2")]
    assert station.resetups == [pytest.approx((400.0, 420.0))]  # ready again at 420
    assert (station.setup_start, station.ready) == (40.0, 60.0)  # the formation's
    assert executed(ex)["AH-0-OP-X_3"] == pytest.approx((420.0, 500.0))
    assert record_violations(ex) <= TIMING


def test_order_update_schedule_ends_its_replan(tiny_execution):
    ex = tiny_execution
    ex.run(until=100.0)
    hms.replan(ex.system, "AH-0")
    assert allows(ex, "OH-ORDER_1-AH-0") == ["update_schedule"]
    hms.update_schedule(ex.system, "AH-0")
    assert state(ex, "OH-ORDER_1-AH-0") == "PLANNED"
    finish(ex)


def test_commands_a_state_does_not_allow_are_not_offered(tiny_execution):
    ex = tiny_execution
    ex.start()
    assert allows(ex, "SH-SH_1") == []  # INIT
    assert allows(ex, "OH-ORDER_1-AH-0") == ["replan"]  # PLANNED: not pause
    assert allows(ex, "AEH-rt1_1") == []  # IDLE: nothing to abort
    ex.run(until=5.0)
    assert state(ex, "AEH-rt1_1") == "IN_MOTION" and allows(ex, "AEH-rt1_1") == ["abort"]
    ex.run(until=200.0)
    assert allows(ex, "SH-SH_1") == ["pause"]  # IN_PROCESS: no replan, no resetup
    assert allows(ex, "AEH-rt1_1") == ["abort"]
    hms.pause(ex.system, "AH-0")
    # paused by its order holon: only the order's unpause resumes it
    assert state(ex, "SH-SH_1") == "PAUSED" and allows(ex, "SH-SH_1") == []
    hms.unpause(ex.system, "AH-0")
    assert state(ex, "SH-SH_1") == "IN_PROCESS"


def test_an_order_unpause_leaves_a_station_the_operator_paused_paused(tiny_execution):
    ex = tiny_execution
    ex.run(until=200.0)
    hms.pause_station(ex.system, "SH_1")
    hms.pause(ex.system, "AH-0")
    assert allows(ex, "SH-SH_1") == []  # it holds an operation of a paused order
    hms.unpause(ex.system, "AH-0")
    assert state(ex, "SH-SH_1") == "PAUSED" and allows(ex, "SH-SH_1") == ["unpause"]
    ex.run(until=250.0)
    hms.unpause_station(ex.system, "SH_1")
    finish(ex)
    assert executed(ex)["AH-0-OP-X_2"] == pytest.approx((150.0, 270.0 + 50.0))
    assert record_violations(ex) <= TIMING
