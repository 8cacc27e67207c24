"""The station slots a CP-SAT slot model chooses from (docs/planning.md, §0 and §3).

A slot is an optional station instance of a fixed type with its candidate cells. The
pool of the main model holds every kept station, then per station type as many slots as
the hint uses plus one; the exact model's pool holds one slot per operation a type can
do, each with every allowed cell.
"""

from __future__ import annotations

from dataclasses import dataclass

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.instance import Instance, Solution
from lmas_kg.planning.problem import TICKS_PER_S


@dataclass
class Slot:
    index: int
    kind: str
    cells: tuple[Cell, ...]
    frozen_id: str | None = None


def candidate_kinds(inst: Instance, hint: Solution | None, top: int) -> dict[str, set[str]]:
    """Per open operation: its `top` fastest station types, plus the one the hint uses."""
    out: dict[str, set[str]] = {}
    for o in inst.problem.open_operations:
        ranked = sorted(inst.p[o.id], key=lambda k: (inst.p[o.id][k], k))
        keep = set(ranked[:top])
        if hint is not None and o.id in hint.op_station:
            keep.add(hint.stations[hint.op_station[o.id]].kind)
        out[o.id] = keep
    return out


def slot_pool(
    inst: Instance,
    hint: Solution | None,
    extra_per_kind: int = 1,
    kinds_for: dict[str, set[str]] | None = None,
) -> list[Slot]:
    """Candidate station instances: every standing/past station, then per station type as
    many as the hint uses plus `extra_per_kind` (bounded by how many could coexist)."""
    prob = inst.problem
    slots: list[Slot] = []
    for fs in prob.state.stations.values():
        slots.append(Slot(len(slots), fs.station_type, (fs.cell,), fs.id))
    used: dict[str, int] = {}
    if hint is not None:
        for s in hint.stations:
            if s.frozen_id is None:
                used[s.kind] = used.get(s.kind, 0) + 1
    demand: dict[str, int] = {}
    for o in prob.open_operations:
        for k in inst.p[o.id]:
            if kinds_for is None or k in kinds_for[o.id]:
                demand[k] = demand.get(k, 0) + 1
    for kind in prob.buildable_kinds:
        if kind.id not in demand:
            continue
        fit = min((inst.capacity.get(e, 0) // n for e, n in kind.needs), default=inst.concurrency)
        n = used.get(kind.id, 0) + extra_per_kind
        n = max(used.get(kind.id, 0), min(n, demand[kind.id], max(fit, 1) + 2))
        for _ in range(n):
            slots.append(Slot(len(slots), kind.id, tuple(inst.cluster)))
    return slots


def map_hint(inst: Instance, slots: list[Slot], sol: Solution) -> dict[int, int] | None:
    """Station index in `sol` -> slot index (same type, in order of setup)."""
    by_kind: dict[str, list[int]] = {}
    for s in slots:
        if s.frozen_id is None:
            by_kind.setdefault(s.kind, []).append(s.index)
    frozen_slot = {s.frozen_id: s.index for s in slots if s.frozen_id is not None}
    out: dict[int, int] = {}
    order = sorted(range(len(sol.stations)), key=lambda i: (sol.stations[i].setup, i))
    taken: dict[str, int] = {}
    for i in order:
        st = sol.stations[i]
        if st.frozen_id is not None:
            out[i] = frozen_slot[st.frozen_id]
            continue
        lst = by_kind.get(st.kind, [])
        j = taken.get(st.kind, 0)
        if j >= len(lst) or st.cell not in inst.cluster:
            return None
        out[i] = lst[j]
        taken[st.kind] = j + 1
    return out


def exact_slot_pool(inst: Instance) -> list[Slot]:
    """One slot per operation a station type can do (never fewer than an optimum needs:
    a station holds at least one operation), each with every allowed cell."""
    prob = inst.problem
    demand: dict[str, int] = {}
    for o in prob.open_operations:
        for k in inst.p[o.id]:
            demand[k] = demand.get(k, 0) + 1
    slots: list[Slot] = []
    for kind in prob.buildable_kinds:
        for _ in range(demand.get(kind.id, 0)):
            slots.append(Slot(len(slots), kind.id, tuple(prob.allowed_cells)))
    return slots


def exact_in_ticks(inst: Instance) -> bool:
    """Are all durations whole ticks (so the exact model's bound bounds the problem)?"""
    prob = inst.problem

    def whole(x: float) -> bool:
        return abs(x * TICKS_PER_S - round(x * TICKS_PER_S)) < 1e-6

    times = [t for o in prob.operations for _, t in o.options]
    times += [k.setup_s for k in prob.station_kinds] + [o.release_s for o in prob.operations]
    times += [u.release_s for u in (*prob.units, *prob.transporters)]
    dmax = prob.rows + prob.cols
    for v in {u.speed_m_s for u in (*prob.units, *prob.transporters)}:
        times += [d * prob.cell_size_m / v for d in range(dmax + 1)]
    if len({t.speed_m_s for t in prob.transporters}) > 1:
        return False
    return all(whole(t) for t in times)
