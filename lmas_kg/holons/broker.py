"""Broker holon: configure holons from the schedule in the plan graph (figure 39).

It creates every holon in the execution graph (one SPARQL update), reads each holon's
local schedule back from the graph, brings the operational holons to their starting
states (order holons, one per assembly, INIT -> PLANNABLE -> PLANNED; units,
sub-assemblies and parts INIT -> IDLE) and asks the clock to wake holons at their planned
times.
"""

from __future__ import annotations

from lmas_kg.holons.bus import PlannedTimeReached
from lmas_kg.holons.context import (
    HolonSystem,
    LocalMove,
    LocalOperation,
    LocalSchedules,
    LocalStation,
    LocalTransport,
)
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge.namespaces import HOL
from lmas_kg.knowledge.query_files import bound, iri, number


def read_local_schedules(system: HolonSystem) -> LocalSchedules:
    local = LocalSchedules()
    for r in system.select("equipment_holons"):
        local.unit_holon[bound(r, "unit")] = bound(r, "unitHolon")
    for r in system.select("local_stations"):
        st = bound(r, "station")
        if st not in local.stations:
            local.stations[st] = LocalStation(
                st, bound(r, "id"), bound(r, "holon"), bound(r, "cell"),
                number(r, "setupStart"), number(r, "ready"), number(r, "dissolve"),
            )  # fmt: skip
            local.station_of_holon[bound(r, "holon")] = st
        if r["unit"] is None:
            continue
        local.stations[st].members.append(bound(r, "unit"))
        local.stations[st].member_holons.append(bound(r, "unitHolon"))
        local.unit_holon[bound(r, "unit")] = bound(r, "unitHolon")
    for r in system.select("local_operations"):
        op = LocalOperation(
            bound(r, "op"), bound(r, "id"), bound(r, "station"), bound(r, "stationHolon"),
            bound(r, "cell"), bound(r, "assembly"), bound(r, "sub"), bound(r, "subHolon"),
            bound(r, "order"), bound(r, "orderHolon"), number(r, "start"), number(r, "end"),
        )  # fmt: skip
        local.ops[op.iri] = op
        local.stations[op.station].ops.append(op.iri)
        local.assembly_ops.setdefault(op.assembly, []).append(op.iri)
        local.assembly_of_holon[op.order_holon] = op.assembly
        local.sub_of_holon[op.sub_holon] = op.sub
        local.assembly_of_sub[op.sub] = op.assembly
    for r in system.select("local_moves"):
        m = LocalMove(
            bound(r, "move"), bound(r, "unit"), bound(r, "unitHolon"), bound(r, "station"),
            bound(r, "from"), bound(r, "to"), number(r, "start"), number(r, "end"),
        )  # fmt: skip
        local.moves[m.iri] = m
        local.unit_moves.setdefault(m.unit, []).append(m.iri)
        local.stations[m.station].moves.append(m.iri)
        local.unit_holon[m.unit] = m.unit_holon
    for r in system.select("local_transports"):
        t = LocalTransport(
            bound(r, "transport"), bound(r, "unit"), bound(r, "unitHolon"), bound(r, "sub"),
            bound(r, "subHolon"), bound(r, "assembly"), bound(r, "from"), bound(r, "to"),
            number(r, "start"), number(r, "end"),
        )  # fmt: skip
        local.transports[t.iri] = t
        local.unit_transports.setdefault(t.unit, []).append(t.iri)
        local.sub_transports.setdefault(t.sub, []).append(t.iri)
        local.unit_holon[t.unit] = t.unit_holon
    local.holon_unit = {h: u for u, h in local.unit_holon.items()}
    return local


def configure(system: HolonSystem) -> None:
    """Create and configure every holon from the plan graph; register planned wake-ups."""
    system.update("configure_holons")
    local = system.local  # filled in place: the rule modules hold this object
    local.__dict__.update(read_local_schedules(system).__dict__)
    for kind, cls, steps in (
        (
            "order",
            "OrderHolon",
            (("PLANNABLE", "init()"), ("PLANNED", "plan(): schedule received")),
        ),
        ("equipment", "AssemblyEquipmentHolon", (("IDLE", "init()"),)),
        ("sub-assembly", "SubAssemblyHolon", (("IDLE", "init()"),)),
        ("part", "PartHolon", (("IDLE", "init()"),)),
    ):
        init = iri(state_iri(kind, "INIT"))
        rows = system.select("holons_in_state", **{"class": iri(HOL + cls), "state": init})
        for row in rows:
            for to, cause in steps:
                system.fire(bound(row, "holon"), kind, to, f"broker: {cause}")
    clock, publish = system.clock, system.bus.publish
    for op in local.ops.values():
        clock.at(op.start, publish, PlannedTimeReached("operation", op.iri))
    for st in local.stations.values():
        starts = [local.moves[m].start for m in st.moves] or [st.setup_start]
        clock.at(min(starts), publish, PlannedTimeReached("formation", st.iri))
        clock.at(st.dissolve, publish, PlannedTimeReached("dissolve", st.iri))
    for m in local.moves.values():
        clock.at(m.start, publish, PlannedTimeReached("move", m.iri))
    for t in local.transports.values():
        clock.at(t.start, publish, PlannedTimeReached("transport", t.iri))
