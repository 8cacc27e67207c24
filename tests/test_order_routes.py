"""One order holon per assembly (its individual order route, thesis 7.1.5): a local fix at a
station pauses only the assemblies whose next work needs it (fault isolation).

The case is the execution tests' tiny one: one order, two assemblies whose routes diverge
after SH_1 (AH-0 goes on to SH_2, AH-1 to SH_3). The floor is wider and the spare of rt1
stands far from SH_2, so that a local fix there takes longer than AH-1 has to wait for its
next operation: a pause of the whole order would delay AH-1.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from lmas_kg.disruption import parse_failure
from lmas_kg.holons.sparql import render
from lmas_kg.knowledge import namespaces as ns
from lmas_kg.knowledge.loading import load_case
from lmas_kg.knowledge.query_files import bound, iri
from lmas_kg.knowledge.store import KnowledgeStore
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from lmas_kg.service.queries import render as render_service
from lmas_kg.service.run_case import run_schedule
from support.paths import FIXTURES

SCHEDULE = FIXTURES / "execution_tiny_schedule.json"
FAILURE = "rt1_2@AH-0-OP-X_2:LOCAL_FIX"  # SH_2's unit, when AH-0 is next due there


@pytest.fixture(scope="module")
def case_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("routes") / "tiny_far_spare"
    shutil.copytree(FIXTURES / "execution_tiny", folder)
    floor = json.loads((folder / "shop_floor.json").read_text())
    (folder / "shop_floor.json").write_text(json.dumps({**floor, "cols": 12}))
    units = json.loads((folder / "assembly_equipment.json").read_text())
    for u in units:
        if u["id"] == "rt1_SPARE_1":
            u["location"] = [2, 11]  # 45 m from SH_2 at 0.5 m/s
    (folder / "assembly_equipment.json").write_text(json.dumps(units))
    return folder


def run(case_dir: Path, *failures: str):
    store = KnowledgeStore()
    case = load_case(store, case_dir)
    record = run_schedule(
        store,
        case,
        Schedule.read(SCHEDULE),
        failures=[parse_failure(f) for f in failures],
        disruption={"threads": 1},
    )
    return store, case, record


def starts(record, assembly: str) -> dict[str, float]:
    return {o.id: o.start_s for o in record.executed.operations if o.assembly == assembly}


def history(store: KnowledgeStore, holon_id: str) -> list[tuple[str, str]]:
    """(state, cause) of every transition of holon `holon_id`, oldest first."""
    rows = store.select(
        render_service("holon_history", holon=iri(ns.instance_iri("holon", holon_id)))
    )
    return [(bound(r, "to").rsplit("_", 1)[-1], str(r["cause"].value)) for r in rows]


def order_holons(store: KnowledgeStore) -> dict[str, tuple[str, str | None]]:
    """Every order holon's id -> (the IRI it controls, its state)."""
    out = {}
    for r in store.select(render("snapshot")):
        if bound(r, "class") == ns.HOL + "OrderHolon":
            out[bound(r, "id")] = (bound(r, "controls"), bound(r, "state").rsplit("_", 1)[-1])
    return out


def test_one_order_holon_per_assembly_controls_its_assembly(case_dir):
    store, _, record = run(case_dir)
    assert record.executed_completion_s is not None
    assert order_holons(store) == {
        "OH-ORDER_1-AH-0": (ns.instance_iri("assembly", "AH-0"), "DONE"),
        "OH-ORDER_1-AH-1": (ns.instance_iri("assembly", "AH-1"), "DONE"),
    }
    assert ns.instance_iri("holon", "OH-ORDER_1") not in {
        bound(r, "holon") for r in store.select(render("snapshot"))
    }


def test_a_local_fix_pauses_only_the_assembly_that_needs_the_failed_station(case_dir):
    _, _, normal = run(case_dir)
    store, case, fixed = run(case_dir, FAILURE)
    (d,) = fixed.disruptions
    assert (d["strategy"], d["station"], d["at_s"]) == ("LOCAL_FIX", "SH_2", 270.0)
    fix_done = d["at_s"] + d["handling_duration_s"]
    # AH-1's route does not need SH_2: not paused, every start as without the failure,
    # also those while the fix was under way (AH-1-OP-X_2 at 370 s)
    assert starts(fixed, "AH-1") == starts(normal, "AH-1")
    assert any(d["at_s"] < t < fix_done for t in starts(fixed, "AH-1").values())
    assert all(state != "PAUSED" for state, _ in history(store, "OH-ORDER_1-AH-1"))
    # AH-0's next operation is on SH_2: paused at the failure, resumed when the fix is done
    paused = [(s, c) for s, c in history(store, "OH-ORDER_1-AH-0") if s in ("PAUSED", "PROCESS")]
    assert paused[-2:] == [
        ("PAUSED", "pause(): station SH_2 failed"),
        ("PROCESS", "unpause(): local fix done"),
    ]
    assert starts(fixed, "AH-0")["AH-0-OP-X_3"] == pytest.approx(fix_done)
    assert starts(normal, "AH-0")["AH-0-OP-X_3"] < fix_done
    # the record is valid, every assembly done
    assert check_schedule(case, fixed.executed, allow_spares=True) == []
    assert sorted(o.id for o in fixed.executed.operations) == sorted(
        o.id for o in Schedule.read(SCHEDULE).operations
    )
    assert {state for _, state in order_holons(store).values()} == {"DONE"}
