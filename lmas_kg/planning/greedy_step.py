"""What the list schedulers of `greedy` reuse between the operations of a step and between
steps, so that a step costs about the ready operations, not operations x station types x
cells (docs/planning.md, §2).

A step of a Giffler-Thompson scheduler weighs, for every ready operation, every station
type that can do it: a standing station of that type, or a new one formed from units at a
cell. Most of that does not change from one operation or one step to the next:

- `Changes`: a version per equipment type (its units' holders, availability, positions
  and their stations' times) and one for the cells (stations formed or dissolved); a
  result per station type (the units a new station would take, the cells it may use) is
  cached with the versions it read and reused while they hold;
- `shapes`: equal operations (same release, same durations) of assemblies at the same
  place and time have the same options;
- `soonest`: an option's end has a lower bound per station type that costs almost
  nothing; types whose bound is above the end of an option already known are not
  weighed (the result is the same as weighing them all: same option, same ties);
- `Places`: the cluster's cells ordered by distance from each origin once per run, their
  free times once per station type while nothing changes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar, cast

import numpy as np

from lmas_kg.knowledge.case import Cell
from lmas_kg.planning.instance import Instance
from lmas_kg.planning.problem import Operation

INF = float("inf")
T = TypeVar("T")

# an option for an operation: ((end, start), how: ("old", station index, *transport) or
# ("new", type, cell, setup start, units, stations dissolved, *transport))
Option = tuple[tuple[int, int], tuple[Any, ...]]
# a new station's units: (when the last is there, the units, the stations dissolved for them)
Formation = tuple[int, list[str], set[int]]


@dataclass
class GStation:
    """A station as a list scheduler sees it (ticks)."""

    kind: str
    cell: Cell
    setup: int
    ready: int
    free_at: int
    accepts: bool = True
    dissolve: int | None = None  # set when dissolved
    frozen_id: str | None = None
    units: list[str] = field(default_factory=list)


def shapes(inst: Instance) -> dict[str, int]:
    """Each operation's shape: operations with the same release and the same durations by
    station type share one."""
    index: dict[tuple[int, tuple[tuple[str, int], ...]], int] = {}
    return {
        o: index.setdefault((inst.release[o], tuple(inst.p[o].items())), len(index)) for o in inst.p
    }


def alive_cells(stations: list[GStation]) -> dict[Cell, int]:
    """The cells that hold a standing station, and its index."""
    return {g.cell: i for i, g in enumerate(stations) if g.dissolve is None}


def sooner(a: Option | None, b: Option | None) -> Option | None:
    """The candidate with the smaller key; `a` on ties."""
    return b if a is None or (b is not None and b[0] < a[0]) else a


class Standing:
    """The standing stations that accept work, by type in the order they were formed, and
    when the first of each type is free."""

    def __init__(self, stations: list[GStation]) -> None:
        self._by_kind: dict[str, list[int]] = {}
        self._free: dict[str, int] = {}
        for i, g in enumerate(stations):
            if g.dissolve is None and g.accepts:
                self._by_kind.setdefault(g.kind, []).append(i)
                t = max(g.free_at, g.ready)
                self._free[g.kind] = min(self._free.get(g.kind, t), t)

    def of(self, kind_id: str) -> list[int]:
        return self._by_kind.get(kind_id, [])

    def starts(self, kinds: KindVectors) -> np.ndarray:
        """Per type, when its first standing station is free (inf: none stands)."""
        return kinds.vector({k: float(t) for k, t in self._free.items()})


class KindVectors:
    """The station types as positions of vectors: per operation its durations (inf where a
    type cannot do it) and each type's place in `inst.p[op]` (the order ties go by)."""

    def __init__(self, inst: Instance, penalty: float) -> None:
        self.inst = inst
        self.names = sorted({k for kinds in inst.p.values() for k in kinds})
        self.index = {k: i for i, k in enumerate(self.names)}
        self.setup = np.array([inst.setup[k] for k in self.names], dtype=float)
        # a new station's end counts its setup times the formation penalty (`greedy`)
        self.penalty = np.array([int(penalty * inst.setup[k]) for k in self.names], float)
        self._durations: dict[str, np.ndarray] = {}
        self._places: dict[str, dict[int, int]] = {}

    def vector(self, values: dict[str, float]) -> np.ndarray:
        """`values` by type as a vector, inf where a type has none."""
        out = np.full(len(self.names), INF)
        for k, v in values.items():
            out[self.index[k]] = v
        return out

    def durations(self, op: str) -> np.ndarray:
        if op not in self._durations:
            self._durations[op] = self.vector({k: float(p) for k, p in self.inst.p[op].items()})
            self._places[op] = {self.index[k]: i for i, k in enumerate(self.inst.p[op])}
        return self._durations[op]

    def place(self, op: str, kind: int) -> int:
        return self._places[op][kind]


def lower_bounds(
    kinds: KindVectors, ops: list[str], bases: list[int], starts: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Per operation (rows) a lower bound of its end on a standing and on a new station of
    each type: `starts` holds per type a lower bound of the start on either, `bases` per
    operation its release or its assembly's free time, whichever is later."""
    p = np.stack([kinds.durations(o) for o in ops])
    b = np.array(bases, dtype=float)[:, None]
    on_new = np.maximum(b, starts[1]) + p + kinds.penalty
    return np.stack((np.maximum(b, starts[0]) + p, on_new), axis=1)


def soonest(
    kinds: KindVectors,
    op: str,
    lower: np.ndarray,
    on_standing: Callable[[str], Option | None],
    on_new: Callable[[str], Option | None],
) -> Option | None:
    """The option with the smallest (end, start) for `op` over its station types, each
    type's standing station before a new one and the first type on a tie, as trying them
    all in `inst.p[op]`'s order would give.

    `lower` (`lower_bounds`' row for `op`) bounds each option's end from below: the
    option of the smallest bound is tried first, then only those whose bound is not above
    its end."""
    capable = kinds.durations(op) < INF
    tried: dict[tuple[int, int], Option | None] = {}

    def option(part: int, ki: int) -> Option | None:
        if (part, ki) not in tried:
            name = kinds.names[ki]
            tried[part, ki] = on_standing(name) if part == 0 else on_new(name)
        return tried[part, ki]

    known, work = INF, np.where(capable, lower, INF)
    while work.flat[j := int(work.argmin())] < INF:
        part, ki = divmod(j, len(kinds.names))
        found = option(part, ki)
        if found is not None:
            known = found[0][0]
            break
        work.flat[j] = INF
    # when nothing was found (known is inf) every option of the operation's types is tried
    parts, kis = np.nonzero((lower <= known) & capable)
    best: Option | None = None
    for _, part, ki in sorted(
        (kinds.place(op, k), pt, k) for pt, k in zip(parts.tolist(), kis.tolist(), strict=True)
    ):
        best = sooner(best, option(part, ki))
    return best


def step_options(
    inst: Instance,
    kinds: KindVectors,
    shape: dict[str, int],
    ready_ops: list[Operation],
    assemblies: tuple[dict[str, int], dict[str, Cell | None]],
    starts: tuple[np.ndarray, np.ndarray],
    option_for: Callable[[Operation, np.ndarray], Option | None],
) -> list[tuple[Option, Operation]]:
    """Each ready operation's soonest option, `option_for(op, its lower bounds)`, weighed
    once per shape and assembly place and time (`assemblies`: when each is free, where it
    is)."""
    free, cell = assemblies
    sig = {op.id: (shape[op.id], free[op.assembly], cell[op.assembly]) for op in ready_ops}
    first = list({sig[op.id]: op for op in ready_ops[::-1]}.values())
    bases = [max(inst.release[op.id], free[op.assembly]) for op in first]
    lower = lower_bounds(kinds, [op.id for op in first], bases, starts)
    known = {sig[op.id]: option_for(op, lower[r]) for r, op in enumerate(first)}
    return [(o, op) for op in ready_ops if (o := known[sig[op.id]]) is not None]


class Ready:
    """The operations not placed yet whose predecessors all are, in the problem's order
    (assemblies, then their operations), kept as operations are placed."""

    def __init__(self, inst: Instance, done: set[str]) -> None:
        self._ops = inst.problem.operation_by_id
        self._order: dict[str, int] = {}
        self._waiting: dict[str, int] = {}
        self._next: dict[str, list[str]] = {}
        for a in inst.problem.assemblies:
            for o in a.operations:
                self._order[o] = len(self._order)
                self._waiting[o] = sum(q not in done for q in a.predecessors[o])
                for q in a.predecessors[o]:
                    self._next.setdefault(q, []).append(o)
        self._ready = {o for o in self._order if o not in done and self._waiting[o] == 0}

    def now(self) -> list[Operation]:
        return [self._ops[o] for o in sorted(self._ready, key=self._order.__getitem__)]

    def placed(self, op: str) -> None:
        self._ready.discard(op)
        for o in self._next.get(op, []):
            self._waiting[o] -= 1
            if self._waiting[o] == 0:
                self._ready.add(o)


class Changes:
    """Versions of what a station type's cached results read: its equipment types' units
    (a step bumps the types of every unit of the stations it used or dissolved) and the
    cells (a step that forms a station bumps them)."""

    def __init__(self, inst: Instance) -> None:
        prob = inst.problem
        self._types_of = {k.id: tuple(sorted({e for e, _ in k.needs})) for k in prob.station_kinds}
        self._unit_type = {u.id: u.equipment_type for u in prob.units}
        self._version: dict[str, int] = {}
        self._cells = 0
        self._cache: dict[tuple[Any, ...], tuple[tuple[int, ...], Any]] = {}

    def cached(self, key: tuple[str, str], cells: bool, compute: Callable[[], T]) -> T:
        """`compute()` for `key` = (what, station type), reused while the type's equipment
        (and, with `cells`, the cells) did not change."""
        stamp = tuple(self._version.get(e, 0) for e in self._types_of[key[1]])
        return self._reuse(key, (self._cells, *stamp) if cells else stamp, compute)

    def by_type(self, e: str, key: tuple[Any, ...], compute: Callable[[], T]) -> T:
        """`compute()` for `key`, reused while equipment type `e` did not change."""
        return self._reuse(key, (self._version.get(e, 0),), compute)

    def _reuse(self, key: tuple[Any, ...], stamp: tuple[int, ...], compute: Callable[[], T]) -> T:
        hit = self._cache.get(key)
        if hit is not None and hit[0] == stamp:
            return cast(T, hit[1])
        value = compute()
        self._cache[key] = (stamp, value)
        return value

    def after(self, stations: list[GStation], used: int, choice: tuple[Any, ...]) -> None:
        """Record a step: station `used` took an operation, by `choice` ("old", ...) or
        ("new", type, cell, setup start, units, stations dissolved, ...)."""
        formed = choice[0] == "new"
        for j in (used, *(choice[5] if formed else ())):
            for u in stations[j].units:
                e = self._unit_type[u]
                self._version[e] = self._version.get(e, 0) + 1
        if formed:
            self._cells += 1


@dataclass
class FreeCells:
    """For a new station that can be set up from `f` and dissolves `kills` for its units:
    when each cluster cell it may take is free, the soonest time, and the cells free then."""

    times: dict[Cell, int]
    soonest: int = 0
    first: set[Cell] = field(default_factory=set)


class Places:
    """Where `greedy` forms a station: the cluster cell free soonest, then the one nearest
    to the assembly, then nearest to the resource area, then the first in the cluster."""

    def __init__(self, inst: Instance, stations: list[GStation], cell_free: dict[Cell, int]):
        self.inst, self.stations, self.cell_free = inst, stations, cell_free
        prob = inst.problem
        self._ra = {c: prob.cells_apart(prob.resource_area, c) for c in inst.cluster}
        self._in_cluster = set(inst.cluster)
        self._orders: dict[Cell | None, list[Cell]] = {}
        self.alive: dict[Cell, int] = {}
        self._earliest: tuple[int, int] | None = None

    def new_step(self) -> None:
        self.alive = alive_cells(self.stations)
        cand = [
            (max(g.free_at, g.ready), i)
            for i, g in enumerate(self.stations)
            if g.dissolve is None and g.cell in self._in_cluster and g.accepts
        ]
        self._earliest = min(cand) if cand else None

    def _order_from(self, near: Cell | None) -> list[Cell]:
        if near not in self._orders:
            prob, ra = self.inst.problem, self._ra

            def key(ic: tuple[int, Cell]) -> tuple[int, int, int]:
                d = 0 if near is None else prob.cells_apart(near, ic[1])
                return (d, ra[ic[1]], ic[0])

            self._orders[near] = [c for _, c in sorted(enumerate(self.inst.cluster), key=key)]
        return self._orders[near]

    def free_cells(self, f: int, kills: set[int]) -> FreeCells:
        times: dict[Cell, int] = {}
        for c in self.inst.cluster:
            if c in self.alive and self.alive[c] not in kills:
                continue
            t = max(f, self.cell_free.get(c, 0))
            for i in kills:
                g = self.stations[i]
                if g.cell == c:
                    t = max(t, g.free_at, g.ready)
            times[c] = t
        out = FreeCells(times)
        if times:
            out.soonest = min(times.values())
            out.first = {c for c, t in times.items() if t == out.soonest}
        return out

    def pick(
        self, free: FreeCells, near: Cell | None, may_move: bool, f: int
    ) -> tuple[Cell, int, set[int]] | None:
        """(cell, when it is free, standing stations to dissolve for it); an assembly that
        cannot be moved (no transporter) stays at its cell. With every cluster cell taken,
        the standing station free soonest is dissolved for it."""
        if not may_move and near is not None:
            if near in free.times:
                return near, free.times[near], set()
        elif free.times:
            cell = next(c for c in self._order_from(near) if c in free.first)
            return cell, free.soonest, set()
        if self._earliest is None:
            return None
        t, i = self._earliest
        return self.stations[i].cell, max(f, t), {i}
