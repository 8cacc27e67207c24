"""An interactive, self-contained Gantt page of plan vs execution (inline SVG and a few
lines of JavaScript; works offline): hover a bar for its times, zoom with the buttons or
the mouse wheel, show or hide the plan and the execution."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from lmas_kg.planning.schedule import Schedule

ROW_H = 26
LEFT = 90
PALETTE = [
    "#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1",
    "#ff9da7", "#9c755f", "#bab0ac", "#1f77b4", "#2ca02c", "#d62728", "#9467bd",
]  # fmt: skip


def _bars(s: Schedule, which: str) -> list[dict[str, Any]]:
    out = []
    for st in s.stations:
        out.append({"row": st.id, "a": st.setup_start_s, "b": st.ready_s, "k": "setup",
                    "label": f"{st.id} setup", "w": which})  # fmt: skip
    for o in s.operations:
        out.append({"row": o.station, "a": o.start_s, "b": o.end_s, "k": o.assembly,
                    "label": o.id, "w": which})  # fmt: skip
    for t in s.transports:
        out.append({"row": t.transporter, "a": t.start_s, "b": t.end_s, "k": t.assembly,
                    "label": f"transport {t.assembly} {list(t.from_cell)}->{list(t.to_cell)}",
                    "w": which})  # fmt: skip
    return out


def gantt_html(schedule: Schedule, path: Path, *, executed: Schedule | None = None,
               title: str = "") -> Path:  # fmt: skip
    rows = [s.id for s in schedule.stations] + sorted({t.transporter for t in schedule.transports})
    index = {r: i for i, r in enumerate(rows)}
    bars = _bars(schedule, "plan") + (_bars(executed, "exec") if executed else [])
    assemblies = sorted({o.assembly for o in schedule.operations})
    colour = {a: PALETTE[i % len(PALETTE)] for i, a in enumerate(assemblies)} | {"setup": "#bbb"}
    end = max([b["b"] for b in bars] + [1.0])
    parts = []
    for b in bars:
        if b["row"] not in index:
            continue
        y = index[b["row"]] * ROW_H + (3 if b["w"] == "plan" else 16)
        h = 12 if b["w"] == "plan" else 7
        what = "plan" if b["w"] == "plan" else "executed"
        tip = f"{b['label']} ({what}): {b['a']:.1f} - {b['b']:.1f} s"
        parts.append(
            f'<rect class="{b["w"]}" data-a="{b["a"]}" data-b="{b["b"]}" y="{y}" height="{h}" '
            f'fill="{colour.get(b["k"], "#888")}"><title>{html.escape(tip)}</title></rect>'
        )
    labels = "".join(
        f'<text x="4" y="{i * ROW_H + 17}">{html.escape(r)}</text>' for i, r in enumerate(rows)
    )
    legend = " ".join(
        f'<span style="background:{colour[a]}">&nbsp;&nbsp;</span> {html.escape(a)}'
        for a in assemblies
    )
    heading = html.escape(
        title or f"{schedule.case}: plan (upper, thick) vs executed (lower, thin)"
    )
    height = len(rows) * ROW_H + 30
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{heading}</title>
<style>body{{font:13px sans-serif;margin:12px}} svg{{border:1px solid #ccc}}
text{{font-size:11px}} rect.exec{{stroke:#000;stroke-width:.3}} .axis text{{fill:#555}}</style>
</head><body><h3>{heading}</h3>
<div>makespan planned {schedule.makespan_s or 0:.1f} s{
        "" if executed is None else f", executed {executed.makespan_s or 0:.1f} s"
    }
 &nbsp; <button id="zin">zoom +</button><button id="zout">zoom &minus;</button>
 <label><input type="checkbox" id="showplan" checked> plan</label>
 <label><input type="checkbox" id="showexec" checked> executed</label></div>
<div>{legend}</div>
<div style="overflow-x:auto"><svg id="g" height="{height}" width="1200">
<g>{labels}</g><g id="axis" class="axis"></g><g id="bars">{"".join(parts)}</g></svg></div>
<script>
const END={json.dumps(end)}, LEFT={LEFT}, H={height};
let width=1200;
const svg=document.getElementById('g');
function draw(){{
  svg.setAttribute('width', width);
  const k=(width-LEFT-10)/END;
  for (const r of document.querySelectorAll('#bars rect')) {{
    const a=+r.dataset.a, b=+r.dataset.b;
    r.setAttribute('x', LEFT+a*k); r.setAttribute('width', Math.max(1,(b-a)*k));
  }}
  const axis=document.getElementById('axis'); axis.innerHTML='';
  const step=Math.pow(10, Math.floor(Math.log10(END/(width/120))));
  const nice=[1,2,5,10].map(m=>m*step).find(s=>END/s<=width/90)||step*10;
  for (let t=0;t<=END;t+=nice){{
    const x=LEFT+t*k;
    axis.innerHTML+=`<line x1="${{x}}" x2="${{x}}" y1="0" y2="${{H-20}}" stroke="#eee"/>`+
      `<text x="${{LEFT+t*k+2}}" y="${{H-6}}">${{t}} s</text>`;
  }}
}}
document.getElementById('zin').onclick=()=>{{width*=1.5;draw();}};
document.getElementById('zout').onclick=()=>{{width=Math.max(600,width/1.5);draw();}};
svg.addEventListener('wheel',e=>{{if(!e.ctrlKey)return;e.preventDefault();
  width=Math.max(600,width*(e.deltaY<0?1.2:1/1.2));draw();}});
for (const [id,cls] of [['showplan','plan'],['showexec','exec']])
  document.getElementById(id).onchange=e=>{{for(const r of document.querySelectorAll('rect.'+cls))
    r.style.display=e.target.checked?'':'none';}};
draw();
</script></body></html>
"""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
