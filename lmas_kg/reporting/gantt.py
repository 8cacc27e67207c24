"""Gantt charts of a schedule: one row per station and per transporter (the completion graph)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Rectangle

from lmas_kg.planning.schedule import Schedule


def _rows(schedule: Schedule) -> list[str]:
    stations = [s.id for s in schedule.stations]
    transporters = sorted({t.transporter for t in schedule.transports})
    return stations + transporters


def gantt_png(
    schedule: Schedule, path: Path, *, executed: Schedule | None = None, title: str = ""
) -> Path:
    """Draw the plan (and, if given, what was executed, as thin bars below) to a PNG."""
    rows = _rows(schedule if executed is None else executed) or _rows(schedule)
    index = {name: i for i, name in enumerate(rows)}
    height = max(3.0, 0.45 * len(rows) + 1.5)
    fig, ax = plt.subplots(figsize=(14, height))
    colours = plt.get_cmap("tab20")
    assemblies = sorted({o.assembly for o in schedule.operations})
    colour_of = {a: colours(i % 20) for i, a in enumerate(assemblies)}

    def bar(
        row: str, start: float, end: float, offset: float, thickness: float, **style: Any
    ) -> None:
        if row in index:
            span = [(start, max(end - start, 1.0))]
            ax.broken_barh(span, (index[row] + offset, thickness), **style)

    def draw(s: Schedule, offset: float, thickness: float, alpha: float) -> None:
        for st in s.stations:
            bar(
                st.id,
                st.setup_start_s,
                st.ready_s,
                offset,
                thickness,
                facecolors="lightgrey",
                alpha=alpha,
            )
        for op in s.operations:
            bar(
                op.station,
                op.start_s,
                op.end_s,
                offset,
                thickness,
                alpha=alpha,
                facecolors=colour_of.get(op.assembly, "grey"),
                edgecolor="black",
                linewidth=0.3,
            )
        for t in s.transports:
            bar(
                t.transporter,
                t.start_s,
                t.end_s,
                offset,
                thickness,
                alpha=alpha,
                facecolors=colour_of.get(t.assembly, "grey"),
            )

    draw(schedule, -0.4, 0.5 if executed is not None else 0.8, 1.0)
    if executed is not None:
        draw(executed, 0.12, 0.28, 0.7)
    ax.set_yticks(range(len(rows)), rows)
    ax.invert_yaxis()
    ax.set_xlabel("time [s]")
    ax.grid(axis="x", linestyle=":", linewidth=0.5)
    handles = [Rectangle((0, 0), 1, 1, color=colour_of[a]) for a in assemblies]
    if handles:
        ax.legend(handles, assemblies, loc="upper right", fontsize=7, ncol=min(6, len(handles)))
    makespan = schedule.makespan_s or 0.0
    subtitle = "plan (thick) vs executed (thin)" if executed is not None else "plan"
    ax.set_title(title or f"{schedule.case}: {subtitle}, makespan {makespan:.1f} s")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
