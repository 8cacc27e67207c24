"""The shop floor's geometry as every engine and the checker measure it.

A cell is `(row, col)`; a trip between two cells is their Manhattan distance in cells
times the cell size, at the mover's speed (docs/planning.md, rule 4). One implementation,
so the planner and the checker can never disagree about a trip's duration.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

from lmas_kg.knowledge.case import Cell


def as_cell(cell: Sequence[int]) -> Cell:
    """A cell as a tuple (a schedule built in code or read from JSON may hold lists)."""
    return cast(Cell, tuple(cell))


def cells_apart(a: Cell, b: Cell) -> int:
    """The Manhattan distance of two cells, in cells."""
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def travel_s(a: Cell, b: Cell, speed_m_s: float, cell_size_m: float) -> float:
    """Seconds a mover at `speed_m_s` needs from cell `a` to cell `b`."""
    return cells_apart(a, b) * cell_size_m / speed_m_s
