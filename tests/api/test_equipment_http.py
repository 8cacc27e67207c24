"""Equipment changes through the real HTTP server (issue 14, item 6): a unit added and one
taken out for maintenance while a paced run runs, each planned live and recorded; bad
requests answered with problems naming the field, nothing changed."""

from __future__ import annotations

from lmas_kg.knowledge.case import Case
from lmas_kg.planning.checker import check_schedule
from lmas_kg.planning.schedule import Schedule
from support.server import (
    Server,
    paced_tiny_run,
    wait_for,
    wait_job,
)

NEW_UNIT = {"id": "rt2_2", "equipment_type": "rt2", "location": [0, 0]}


def test_equipment_changes_during_a_paced_run(server: Server):
    with server.client() as c:
        before = paced_tiny_run(c)

        bad = c.post("/equipment", json=NEW_UNIT | {"location": [9, 9]})
        assert bad.status_code == 422, bad.text
        (v,) = bad.json()["violations"]
        assert (v["file"], v["location"], v["rule"]) == (
            "assembly_equipment.json", "/location", "cell-in-grid")  # fmt: skip
        assert c.post("/equipment/rt9/maintenance", json={"until_s": 900}).status_code == 404
        late = c.post("/equipment/rt1_2/maintenance", json={"from_s": 0, "until_s": 900})
        assert late.status_code == 422 and late.json()["violations"][0]["location"] == "/from_s"
        too_few = c.post("/equipment/rt2_1/maintenance", json={"until_s": 900})
        assert too_few.status_code == 409, too_few.text
        assert c.get("/equipment").json()["changes"] == []

        added = c.post("/equipment", json=NEW_UNIT)
        assert added.status_code == 202, added.text
        assert wait_job(c, added.json()["job"])["status"] == "done"
        out = c.post(
            "/equipment/rt1_2/maintenance",
            json={"until_s": 100_000},
            headers={"X-Operator": "maintenance crew"},
        )
        assert out.status_code == 202, out.text
        assert wait_job(c, out.json()["job"])["status"] == "done"
        view = c.get("/equipment").json()
        units = {u["id"]: u for u in view["units"]}
        assert units["rt2_2"]["added"] and units["rt1_2"]["available"] is False
        assert [ch["kind"] for ch in view["changes"]] == ["added", "maintenance"]
        assert [ch["requested_by"] for ch in view["changes"]] == ["api", "maintenance crew"]
        back = c.delete("/equipment/rt1_2/maintenance")
        assert back.status_code == 202, back.text
        assert wait_job(c, back.json()["job"])["status"] == "done"
        assert c.get("/simulation").json()["state"] in ("running", "finished")
        events = c.get("/events", params={"limit": 10000}).json()
        assert events[: len(before)] == before  # not reset: the transitions before stay
        assert any(e["holon"] == "AEH-rt2_2" and e["to"] == "IDLE" for e in events)

        c.post("/simulation/pause")
        assert c.put("/simulation/time", json={"time_s": 10_000}).status_code == 200
        wait_for(lambda: c.get("/simulation").json()["state"] == "finished")
        case = Case.from_json_files(c.get("/knowledge").json())
        assert "rt2_2" in {u.id for u in case.equipment}
        executed = Schedule.from_json(c.get("/simulation/record").json()["executed"])
        assert check_schedule(case, executed, allow_spares=True) == []
        assert {o.assembly for o in executed.operations} == {"AH-0", "AH-1"}
