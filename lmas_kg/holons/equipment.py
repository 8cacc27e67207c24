"""Assembly equipment holon (figure 36c): INIT -> IDLE (init); IDLE -> IN_MOTION (move(),
transport(), or travelling empty to a pick-up) -> IDLE (arrived); IDLE -> SETUP (its station
is set up); SETUP <-> IN_PROCESS (operations); SETUP -> IDLE (dissolve()).

A unit starts its planned move when `equipment_can_move.rq` holds (it is free, its station
has called it, the planned start is reached) and enters the station's cell when
`cell_free_for.rq` holds (no earlier station still there; otherwise it waits at the cell).
A transporter drives empty to the pick-up of its next transport as soon as it is free.
"""

from __future__ import annotations

from lmas_kg.holons import station as station_rules
from lmas_kg.holons import subassembly
from lmas_kg.holons.bus import (
    EmptyTravelDone,
    MoveArrived,
    PlannedTimeReached,
    SimulationStarted,
    StateChanged,
)
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.sparql import render
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge.query_files import bound, dbl, iri

EPS = 1e-9
EQUIPMENT_IDLE = state_iri("equipment", "IDLE")
EQUIPMENT_SETUP = state_iri("equipment", "SETUP")
STATION_IN_SETUP = state_iri("station", "IN_SETUP")
STATION_RESOLVED = state_iri("station", "RESOLVED")


def try_move(system: HolonSystem, move: str) -> None:
    if move in system.started:
        return
    m = system.local.moves[move]
    if m.start > system.now + EPS or system.writer.current.get(m.unit_holon) != EQUIPMENT_IDLE:
        return  # cheap pre-check of two of the rule's conditions
    ok = system.ask(
        "equipment_can_move",
        unit=iri(m.unit),
        holon=iri(m.unit_holon),
        move=iri(move),
        station=iri(m.station),
        now=dbl(system.now + EPS),
    )
    if not ok:
        return
    system.started.add(move)
    st = system.local.stations[m.station]
    if m.from_cell == m.to_cell:
        try_arrive(system, move)
        return
    system.fire(
        m.unit_holon,
        "equipment",
        "IN_MOTION",
        f"move() to {st.id}",
        expected="IDLE",
        effects=[
            ("record_start", {"activity": iri(move)}),
            ("clear_location", {"thing": iri(m.unit)}),
        ],
    )
    system.world.move(move)


def try_arrive(system: HolonSystem, move: str) -> None:
    m = system.local.moves[move]
    st = system.local.stations[m.station]
    if not system.ask("cell_free_for", station=iri(m.station)):
        system.waiting_arrivals.setdefault(st.cell, []).append(move)
        return
    params = {
        "unit": iri(m.unit),
        "station": iri(m.station),
        "cell": iri(st.cell),
        "move": iri(move),
    }
    if m.from_cell == m.to_cell:
        system.update("join_station_in_place", t=dbl(system.now), **params)
    else:
        system.fire(
            m.unit_holon,
            "equipment",
            "IDLE",
            f"arrived at {st.id}",
            expected="IN_MOTION",
            effects=[("join_station", params)],
        )
    system.world.arrived(move)
    station_rules.try_setup(system, m.station)


def next_transport(system: HolonSystem, unit: str) -> str | None:
    for t in system.local.unit_transports.get(unit, []):
        if t not in system.started:
            return t
    return None


def leave_setup(system: HolonSystem, station: str, cause: str) -> None:
    """Every unit of `station` still in SETUP goes IDLE: the station is formed anew or
    dissolved before its setup ends."""
    for r in system.store.select(render("station_members", station=iri(station))):
        if bound(r, "state") == EQUIPMENT_SETUP:
            system.fire(bound(r, "holon"), "equipment", "IDLE", cause)


def position_transporter(system: HolonSystem, unit: str) -> None:
    """A free transporter drives empty to the pick-up cell of its next transport."""
    t = next_transport(system, unit)
    if t is None or not system.running:
        return
    holon = system.local.unit_holon[unit]
    if system.writer.current.get(holon) != EQUIPMENT_IDLE:
        return
    target = system.local.transports[t].from_cell
    here = system.world.where.get(unit)
    if here == target:
        subassembly.try_transport(system, t)
        return
    system.fire(
        holon,
        "equipment",
        "IN_MOTION",
        "travel empty to the next pick-up",
        expected="IDLE",
        effects=[("clear_location", {"thing": iri(unit)})],
    )
    system.world.travel_empty(unit, here, target)


def travel_done(system: HolonSystem, unit: str, cell: str) -> None:
    holon = system.local.unit_holon[unit]
    system.fire(
        holon,
        "equipment",
        "IDLE",
        "at the pick-up",
        expected="IN_MOTION",
        effects=[("set_location", {"thing": iri(unit), "cell": iri(cell)})],
    )


def register(system: HolonSystem) -> None:
    def planned(e: PlannedTimeReached) -> None:
        if e.what == "move":
            try_move(system, e.subject)

    def changed(e: StateChanged) -> None:
        local = system.local
        if e.kind == "station" and e.to_state == STATION_IN_SETUP:
            for move in local.stations[local.station_of_holon[e.holon]].moves:
                try_move(system, move)
        elif e.kind == "station" and e.to_state == STATION_RESOLVED:
            st = local.station_of_holon.get(e.holon)  # None: a station the plan dropped
            if st is not None:
                for move in system.waiting_arrivals.pop(local.stations[st].cell, []):
                    try_arrive(system, move)
        elif e.kind == "equipment" and e.to_state == EQUIPMENT_IDLE:
            unit = local.holon_unit.get(e.holon)
            if unit is None:
                return
            for move in local.unit_moves.get(unit, []):
                if move not in system.started:
                    try_move(system, move)
                    break
            if unit in local.unit_transports:
                position_transporter(system, unit)

    def started(_: SimulationStarted) -> None:
        for unit in system.local.unit_transports:
            position_transporter(system, unit)

    system.subscribe(PlannedTimeReached, planned)
    system.subscribe(StateChanged, changed)
    system.subscribe(SimulationStarted, started)
    system.subscribe(MoveArrived, lambda e: try_arrive(system, e.move))
    system.subscribe(EmptyTravelDone, lambda e: travel_done(system, e.transporter, e.cell))
