"""Sub-assembly holon (figure 36d): INIT -> IDLE (init); IDLE -> IN_MOVEMENT -> IDLE while
a transporter carries it (move(), requested by its order holon, figure 40); IDLE <-> PAUSED
(pause()/unpause()); IDLE -> ASSEMBLED after its assembly's last operation (assemble()).

A transport starts when `transport_ready.rq` holds: transporter and sub-assembly IDLE at the
pick-up, the operations before it executed, the planned start reached.
"""

from __future__ import annotations

from lmas_kg.holons.bus import PlannedTimeReached, ProcessingDone, StateChanged, TransportDone
from lmas_kg.holons.context import HolonSystem
from lmas_kg.holons.transitions import state_iri
from lmas_kg.knowledge.query_files import dbl, iri

EPS = 1e-9
SUB_IDLE = state_iri("sub-assembly", "IDLE")
SUB_PAUSED = state_iri("sub-assembly", "PAUSED")
EQUIPMENT_IDLE = state_iri("equipment", "IDLE")
ORDER_PLANNED = state_iri("order", "PLANNED")
ORDER_IN_PROCESS = state_iri("order", "IN_PROCESS")


def try_transport(system: HolonSystem, transport: str) -> None:
    local, current = system.local, system.writer.current
    t = local.transports[transport]
    if (
        transport in system.started
        or t.start > system.now + EPS
        or current.get(t.unit_holon, EQUIPMENT_IDLE) != EQUIPMENT_IDLE
        or current.get(t.sub_holon, SUB_IDLE) != SUB_IDLE
    ):
        return  # cheap pre-check of three of the rule's conditions (as the writer last wrote)
    ready = system.ask(
        "transport_ready",
        transport=iri(transport),
        unit=iri(t.unit),
        unitHolon=iri(t.unit_holon),
        sub=iri(t.sub),
        subHolon=iri(t.sub_holon),
        assembly=iri(t.assembly),
        orderHolon=iri(local.ops[local.assembly_ops[t.assembly][0]].order_holon),
        now=dbl(system.now + EPS),
    )
    if not ready:
        return
    system.started.add(transport)
    assembly = t.assembly.rsplit("/", 1)[-1]
    system.fire(
        t.unit_holon,
        "equipment",
        "IN_MOTION",
        f"transport() {assembly}",
        expected="IDLE",
        effects=[
            ("record_start", {"activity": iri(transport)}),
            ("clear_location", {"thing": iri(t.unit)}),
        ],
    )
    system.fire(
        t.sub_holon,
        "sub-assembly",
        "IN_MOVEMENT",
        "move(): carried to its next station",
        expected="IDLE",
        effects=[("clear_location", {"thing": iri(t.sub)})],
    )
    system.world.transport(transport)


def transport_done(system: HolonSystem, transport: str) -> None:
    t = system.local.transports[transport]
    system.fire(
        t.sub_holon,
        "sub-assembly",
        "IDLE",
        "arrived at its next station",
        expected="IN_MOVEMENT",
        effects=[("set_location", {"thing": iri(t.sub), "cell": iri(t.to_cell)})],
    )
    system.fire(
        t.unit_holon,
        "equipment",
        "IDLE",
        "drop-off done",
        expected="IN_MOTION",
        effects=[
            ("record_end", {"activity": iri(transport)}),
            ("set_location", {"thing": iri(t.unit), "cell": iri(t.to_cell)}),
        ],
    )


def register(system: HolonSystem) -> None:
    def planned(e: PlannedTimeReached) -> None:
        if e.what == "transport":
            try_transport(system, e.subject)

    def next_of(sub: str) -> None:
        for t in system.local.sub_transports.get(sub, []):
            if t not in system.started:
                try_transport(system, t)
                break

    def processed(e: ProcessingDone) -> None:
        next_of(system.local.ops[e.operation].sub)

    def changed(e: StateChanged) -> None:
        local = system.local
        if e.kind == "sub-assembly" and e.to_state == SUB_IDLE and e.from_state == SUB_PAUSED:
            next_of(local.sub_of_holon[e.holon])
        elif e.kind == "order" and e.to_state in (ORDER_PLANNED, ORDER_IN_PROCESS):
            assembly = local.assembly_of_holon.get(e.holon)
            if assembly is not None:
                next_of(local.ops[local.assembly_ops[assembly][0]].sub)

    system.subscribe(PlannedTimeReached, planned)
    system.subscribe(ProcessingDone, processed)
    system.subscribe(StateChanged, changed)
    system.subscribe(TransportDone, lambda e: transport_done(system, e.transport))
