"""Station holon (figure 36e; R6-R14): form, execute, dissolve.

Formation: at the first planned move of its units the station holon goes INIT ->
IN_SETUP and calls its units (setup()); when `station_can_setup.rq` holds (every planned
unit arrived and joined) the physical setup runs, then the station is IDLE and its units
SETUP. It executes what its order holons start (IDLE <-> IN_PROCESS). It dissolves
(IDLE -> RESOLVED, units SETUP -> IDLE) when `station_can_dissolve.rq` holds: no
operation left and the planned dissolve time reached.
"""

from __future__ import annotations

from lmas_kg.holons.bus import PlannedTimeReached, SetupDone, StateChanged
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge.query_files import dbl, iri

EPS = 1e-9
STATION_IDLE = state_iri("station", "IDLE")
EQUIPMENT_SETUP = state_iri("equipment", "SETUP")


def form(system: HolonSystem, station: str) -> None:
    st = system.local.stations[station]
    system.fire(st.holon, "station", "IN_SETUP", "setup(): calls its units", expected="INIT")


def try_setup(system: HolonSystem, station: str) -> None:
    st = system.local.stations[station]
    if station in system.started:
        return
    if system.ask("station_can_setup", station=iri(station), holon=iri(st.holon)):
        system.started.add(station)
        system.world.setup(station)


def setup_done(system: HolonSystem, station: str) -> None:
    st = system.local.stations[station]
    system.fire(st.holon, "station", "IDLE", "operate(): setup done", expected="IN_SETUP")
    for unit_holon in st.member_holons:
        if system.writer.current.get(unit_holon) == EQUIPMENT_SETUP:
            continue  # an operator's resetup: its units stayed in the station
        system.fire(unit_holon, "equipment", "SETUP", f"setup() in {st.id}", expected="IDLE")


def try_dissolve(system: HolonSystem, station: str) -> None:
    st = system.local.stations[station]
    if (
        st.dissolve > system.now + EPS
        or system.writer.current.get(st.holon, STATION_IDLE) != STATION_IDLE
    ):
        return  # cheap pre-check of two of the rule's conditions (as the writer last wrote)
    now = dbl(system.now + EPS)
    if not system.ask("station_can_dissolve", station=iri(station), holon=iri(st.holon), now=now):
        return
    system.fire(st.holon, "station", "RESOLVED", "operations_to_execute == 0", expected="IDLE")
    system.world.dissolve(station)
    for unit_holon in st.member_holons:
        system.fire(unit_holon, "equipment", "IDLE", f"dissolve() of {st.id}", expected="SETUP")


def register(system: HolonSystem) -> None:
    def planned(e: PlannedTimeReached) -> None:
        if e.what == "formation":
            form(system, e.subject)
        elif e.what == "dissolve":
            try_dissolve(system, e.subject)

    def changed(e: StateChanged) -> None:
        if e.kind == "station" and e.to_state == STATION_IDLE:
            station = system.local.station_of_holon.get(e.holon)
            if station is not None:
                try_dissolve(system, station)

    system.subscribe(PlannedTimeReached, planned)
    system.subscribe(StateChanged, changed)
    system.subscribe(SetupDone, lambda e: setup_done(system, e.station))
