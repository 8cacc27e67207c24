"""Part holon (figure 36b): INIT -> IDLE (init) -> PLANNED (in place: parts are at their
station from the simulation's start, table 6) -> IN_PROCESS (under_process) -> ASSEMBLED."""

from __future__ import annotations

from lmas_kg.holons.bus import SimulationStarted
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge.namespaces import HOL
from lmas_kg.knowledge.query_files import bound, iri


def under_process(system: HolonSystem, holon: str, op_id: str) -> None:
    system.fire(holon, "part", "IN_PROCESS", f"under_process(): {op_id}", expected="PLANNED")


def assemble(system: HolonSystem, holon: str, op_id: str) -> None:
    system.fire(holon, "part", "ASSEMBLED", f"assemble(): {op_id} done", expected="IN_PROCESS")


def register(system: HolonSystem) -> None:
    def in_place(_: SimulationStarted) -> None:
        rows = system.select(
            "holons_in_state",
            **{"class": iri(HOL + "PartHolon"), "state": iri(state_iri("part", "IDLE"))},
        )
        for row in rows:
            system.fire(bound(row, "holon"), "part", "PLANNED", "in place", expected="IDLE")

    system.subscribe(SimulationStarted, in_place)
