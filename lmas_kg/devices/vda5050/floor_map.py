"""The shop floor as the vehicles' map (VDA 5050 section 6.7): a node per grid cell, edges
between neighbouring cells, positions in metres.

- Node ids: `RESOURCE_AREA` for the resource area's cell, `CELL_<row>_<col>` for the others.
  Every cell is a node, because a grid route may pass any cell.
- Positions: a node is at its cell's centre, `x = cell[0] * cell_size_m + cell_size_m / 2`,
  `y = cell[1] * cell_size_m + cell_size_m / 2`, on the map named by the shop floor's id
  (x along the first cell index, as the operator's floor map draws it).
- A move from cell A to cell B drives the Manhattan L-path, the first index first, then the
  second (the floor map's path), with a node for every cell it passes and an edge of one
  cell size between each two: its length is the planner's distance (`ShopFloor.distance_m`),
  so a vehicle at the case's speed takes the planned travel time.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

from lmas_kg.devices.vda5050.messages import Json, RouteEdge, RouteNode
from lmas_kg.knowledge.case import Cell, ShopFloor

RESOURCE_AREA = "RESOURCE_AREA"
_CELL = re.compile(r"CELL_(\d+)_(\d+)")


def _step(a: int, b: int) -> int:
    return 1 if b > a else -1


@dataclass(frozen=True)
class FloorMap:
    floor: ShopFloor

    @property
    def map_id(self) -> str:
        return self.floor.id

    def node_id(self, cell: Cell) -> str:
        self._check(cell)
        return RESOURCE_AREA if cell == self.floor.resource_area else f"CELL_{cell[0]}_{cell[1]}"

    def cell_of(self, node_id: str) -> Cell:
        """The cell of a node id of this map (ValueError for any other id)."""
        if node_id == RESOURCE_AREA:
            return self.floor.resource_area
        match = _CELL.fullmatch(node_id)
        if match is None:
            raise ValueError(f"{node_id!r} is not a node of map {self.map_id}")
        cell = (int(match[1]), int(match[2]))
        self._check(cell)
        return cell

    def position(self, cell: Cell) -> tuple[float, float]:
        size = self.floor.cell_size_m
        return cell[0] * size + size / 2, cell[1] * size + size / 2

    def cells(self) -> list[Cell]:
        return [(r, c) for r in range(self.floor.rows) for c in range(self.floor.cols)]

    def neighbours(self, cell: Cell) -> list[Cell]:
        r, c = cell
        around = ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1))
        return [n for n in around if 0 <= n[0] < self.floor.rows and 0 <= n[1] < self.floor.cols]

    def path(self, a: Cell, b: Cell) -> list[Cell]:
        """The cells of the L-path from `a` to `b`, both included."""
        self._check(a)
        self._check(b)
        cells = [a]
        while cells[-1][0] != b[0]:
            cells.append((cells[-1][0] + _step(cells[-1][0], b[0]), a[1]))
        while cells[-1][1] != b[1]:
            cells.append((b[0], cells[-1][1] + _step(cells[-1][1], b[1])))
        return cells

    def route_node(self, cell: Cell, actions: Sequence[Json] = ()) -> RouteNode:
        x, y = self.position(cell)
        return RouteNode(self.node_id(cell), x, y, self.map_id, tuple(actions))

    def edge(self, a: Cell, b: Cell) -> RouteEdge:
        start, end = self.node_id(a), self.node_id(b)
        return RouteEdge(f"{start}--{end}", start, end, self.floor.cell_size_m)

    def move(
        self, a: Cell, b: Cell, actions: Sequence[Json] = ()
    ) -> tuple[list[RouteNode], list[RouteEdge]]:
        """The nodes and edges of an order driving from `a` to `b`, `actions` at `b`
        (one node and no edge when `a` is `b`)."""
        cells = self.path(a, b)
        nodes = [self.route_node(c) for c in cells[:-1]] + [self.route_node(b, actions)]
        return nodes, [self.edge(p, q) for p, q in pairwise(cells)]

    def _check(self, cell: Cell) -> None:
        if not (0 <= cell[0] < self.floor.rows and 0 <= cell[1] < self.floor.cols):
            raise ValueError(
                f"cell {list(cell)} lies outside the {self.floor.rows} x {self.floor.cols} "
                f"shop floor {self.map_id}"
            )
