"""Order holon (figures 36a, 40, 45): drives the execution of its assembly's operations, one
holon per assembly (its individual order route, thesis 7.1.5; a customer order has as many
as it has assemblies, `hms.order_holons`).

An operation starts only when `order_ready_operations.rq` says so: its station IDLE, its
sub-assembly in place, its parts in place, never before the planned start (SA12). The
holon re-asks whenever something that condition watches changes: the planned start is
reached, a station becomes IDLE, a sub-assembly arrives, the order holon is unpaused.
"""

from __future__ import annotations

from collections.abc import Iterable

from lmas_kg.holons import part
from lmas_kg.holons.bus import PlannedTimeReached, ProcessingDone, StateChanged
from lmas_kg.holons.context import HolonSystem, LocalOperation
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge.query_files import bound, dbl, iri, iris

EPS = 1e-9
STATION_IDLE = state_iri("station", "IDLE")
SUB_IDLE = state_iri("sub-assembly", "IDLE")
ORDER_PLANNED = state_iri("order", "PLANNED")
ORDER_IN_PROCESS = state_iri("order", "IN_PROCESS")


def next_unstarted(system: HolonSystem, ops: Iterable[str]) -> list[str]:
    """The first not yet started of `ops` (planned order), if its planned start is reached:
    the only one of them `order_ready_operations.rq` could accept now."""
    for op in ops:
        if op not in system.started:
            return [op] if system.local.ops[op].start <= system.now + EPS else []
    return []


def may_start(system: HolonSystem, op: LocalOperation) -> bool:
    """A cheap pre-check of four of `order_ready_operations.rq`'s conditions, from the local
    schedule and the states the writer last wrote (a holon it has not written yet is left to
    the query): the planned start reached, the station IDLE, the sub-assembly IDLE, the
    order holon PLANNED or IN_PROCESS."""
    current = system.writer.current
    return (
        op.start <= system.now + EPS
        and current.get(op.station_holon, STATION_IDLE) == STATION_IDLE
        and current.get(op.sub_holon, SUB_IDLE) == SUB_IDLE
        and current.get(op.order_holon, ORDER_PLANNED) in (ORDER_PLANNED, ORDER_IN_PROCESS)
    )


def candidate_row(op: LocalOperation) -> str:
    """One row of `order_ready_operations.rq`'s `$candidates`: the operation and its
    neighbours as the local schedule names them."""
    terms = (
        op.iri, op.station, op.cell, op.station_holon,
        op.assembly, op.sub, op.sub_holon, op.order_holon,
    )  # fmt: skip
    return f"({iris(terms)})"


def try_start(system: HolonSystem, candidates: Iterable[str]) -> None:
    held, ops = system.held_stations, system.local.ops
    todo = [
        c
        for c in candidates
        if c not in system.started and ops[c].station not in held and may_start(system, ops[c])
    ]
    if not todo:
        return
    rows = system.select(
        "order_ready_operations",
        candidates=" ".join(candidate_row(ops[c]) for c in todo),
        now=dbl(system.now + EPS),
    )
    for row in rows:
        start_operation(system, bound(row, "op"))


def start_operation(system: HolonSystem, op_iri: str) -> None:
    op = system.local.ops[op_iri]
    system.started.add(op_iri)
    if system.writer.current.get(op.order_holon) == ORDER_PLANNED:
        system.fire(op.order_holon, "order", "IN_PROCESS", f"planned and running: {op.id}")
    system.fire(
        op.station_holon,
        "station",
        "IN_PROCESS",
        f"execute {op.id}",
        expected="IDLE",
        effects=[
            ("record_start", {"activity": iri(op_iri)}),
            ("set_location", {"thing": iri(op.sub), "cell": iri(op.cell)}),
        ],
    )
    rows = system.select("operation_participants", op=iri(op_iri))
    participants = [(bound(r, "holon"), bound(r, "role")) for r in rows]
    system.participants[op_iri] = participants
    for holon, role in participants:
        if role == "unit":
            system.fire(holon, "equipment", "IN_PROCESS", f"execute {op.id}", expected="SETUP")
        else:
            part.under_process(system, holon, op.id)
    system.world.process(op_iri)


def finish_operation(system: HolonSystem, op_iri: str) -> None:
    op = system.local.ops[op_iri]
    system.fire(
        op.station_holon,
        "station",
        "IDLE",
        f"{op.id} done",
        expected="IN_PROCESS",
        effects=[("record_end", {"activity": iri(op_iri)})],
    )
    for holon, role in system.participants.pop(op_iri, []):
        if role == "unit":
            system.fire(holon, "equipment", "SETUP", f"{op.id} done", expected="IN_PROCESS")
        else:
            part.assemble(system, holon, op.id)
    ops = system.local.assembly_ops[op.assembly]
    if all(o in system.started for o in ops) and system.ask(
        "assembly_done", assembly=iri(op.assembly)
    ):
        system.fire(op.sub_holon, "sub-assembly", "ASSEMBLED", f"assemble(): {op.id} was the last")
        system.fire(op.order_holon, "order", "DONE", f"all operations done ({op.id} last)")
    try_start(system, next_unstarted(system, ops))


def register(system: HolonSystem) -> None:
    local = system.local

    def planned(e: PlannedTimeReached) -> None:
        if e.what == "operation":
            try_start(system, [e.subject])

    def changed(e: StateChanged) -> None:
        if e.kind == "station" and e.to_state == STATION_IDLE:
            st = local.station_of_holon.get(e.holon)
            if st is not None:
                try_start(system, next_unstarted(system, local.stations[st].ops))
        elif e.kind == "sub-assembly" and e.to_state == SUB_IDLE:
            sub = local.sub_of_holon.get(e.holon)
            if sub is not None:
                try_start(
                    system, next_unstarted(system, local.assembly_ops[local.assembly_of_sub[sub]])
                )
        elif e.kind == "order" and (
            (e.to_state == ORDER_IN_PROCESS and e.from_state != ORDER_PLANNED)
            or e.to_state == ORDER_PLANNED
        ):
            assembly = local.assembly_of_holon.get(e.holon)
            if assembly is not None:
                try_start(system, next_unstarted(system, local.assembly_ops[assembly]))

    system.subscribe(PlannedTimeReached, planned)
    system.subscribe(StateChanged, changed)
    system.subscribe(ProcessingDone, lambda e: finish_operation(system, e.operation))
