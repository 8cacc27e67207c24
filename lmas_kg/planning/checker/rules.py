"""The rule ids a violation can carry, and the violation itself."""

from __future__ import annotations

from dataclasses import dataclass

RULES: dict[str, str] = {
    "no-schedule": "the answer holds no schedule (status infeasible, no operations)",
    "makespan": "makespan_s equals the latest operation end",
    "coverage-missing": "every operation of every assembly instance is scheduled (rule 1)",
    "coverage-duplicate": "no operation is scheduled twice (rule 1)",
    "unknown-operation": "every scheduled operation exists in the case",
    "operation-fields": "an operation's assembly, order and type match its id",
    "unknown-station": "operations and moves name a station of the schedule",
    "station-duplicate": "station ids are unique",
    "unknown-station-type": "a station's type exists in the case",
    "capability": "an operation's station type offers its operation type (rule 1)",
    "duration": "end - start equals the capability's processing time (rule 1)",
    "assembly-overlap": "the operations of one assembly do not overlap in time (rule 2)",
    "precedence": "an assembly's operations respect its type's precedence DAG (rule 2)",
    "order-release": "no operation starts before its order's earliest_start_s (rule 6)",
    "unit-unknown": "stations and transports name equipment units of the case",
    "spare-used": "spare equipment types are not used in a plan",
    "station-equipment": "a station's units match its type's equipment list exactly (rule 3)",
    "move-missing": "every unit of a station has a move record to it (rule 3/4)",
    "move-extra": "a move record belongs to a unit of its station, once (rule 4)",
    "station-setup-start": "setup starts when the station's last unit has arrived (rule 3)",
    "station-ready": "ready_s = setup_start_s + setup_time_s (rule 3)",
    "station-window": "a station's operations start no earlier than it is ready (rule 3)",
    "station-dissolve": "a station dissolves at or after its last operation's end (rule 3)",
    "station-abandoned": "a station abandoned while forming holds no operations",
    "station-overlap": "the operations of one station do not overlap (rule 3, SA11)",
    "cell-allowed": "a station stands on an allowed station cell (inputs: station_cells)",
    "cell-shared": "stations with overlapping lifetimes never share a cell (rule 3, SA09)",
    "unit-double-booked": "a unit is in at most one station at a time (rule 4)",
    "unit-path": "a unit moves from its previous place to its station's cell (rule 4)",
    "unit-travel": "a move takes manhattan * cell_size / speed (rule 4)",
    "unit-release": "a unit leaves no earlier than it is released (rule 4)",
    "transport-missing": "a change of cell between consecutive operations is transported (5)",
    "transport-extra": "every transport carries a needed change of cell (rule 5)",
    "transport-cells": "a transport goes from the first station's cell to the next's (rule 5)",
    "transport-duration": "a transport takes distance / transporter speed (rule 5)",
    "transport-window": "a transport lies between the two operations' end and start (rule 5)",
    "transport-chain": "each leg of a chain leaves from the previous one's cell, after it (5)",
    "transporter-kind": "only transporter equipment carries sub-assemblies (rule 5, SA07)",
    "transporter-overlap": "a transporter carries one sub-assembly at a time (rule 5)",
    "transporter-empty-travel": "a transporter travels empty to each pick-up (rule 5)",
}


@dataclass(frozen=True)
class ScheduleViolation:
    """One broken rule: its id (a key of `RULES`), what it concerns, and why."""

    rule: str
    subject: str
    message: str

    def __str__(self) -> str:
        return f"[{self.rule}] {self.subject}: {self.message}"


def fmt_s(x: float) -> str:
    """A time for a message: `12.5 s`."""
    return f"{x:g} s"
