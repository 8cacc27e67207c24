"""The shop-floor map's script (`floor.js`, for the operator page) and `floor.html`: one
self-contained page that replays a run's floor (the script and the model inlined; nothing
is fetched): play and pause, speed, a scrub bar over [0, horizon], the time shown."""

from __future__ import annotations

import html
import json
from functools import cache
from pathlib import Path
from typing import Any

SCRIPT = Path(__file__).with_name("floor.js")
SPEEDS = (1, 10, 30, 60, 200, 600, 2000, 6000)


@cache
def floor_script() -> str:
    """floor.js: `window.FloorMap` (docs/execution.md, "The floor map")."""
    return SCRIPT.read_text(encoding="utf-8")


def _inline_json(value: Any) -> str:
    """JSON that can sit inside a <script> element (no `</script>`, no `<!--`)."""
    return json.dumps(value, separators=(",", ":")).replace("<", "\\u003c")


def _default_speed(horizon_s: float) -> int:
    """The listed speed that replays the whole run in about a minute."""
    return min(SPEEDS, key=lambda s: abs(horizon_s / s - 60.0))


def _speed_options(chosen: int) -> str:
    return "".join(
        f'<option value="{s}"{" selected" if s == chosen else ""}>{s}x</option>' for s in SPEEDS
    )


_PAGE_SCRIPT = """
(function () {
  const model = JSON.parse(document.getElementById("floor-model").textContent);
  const map = FloorMap.create(document.getElementById("floor"), model);
  const scrub = document.getElementById("scrub");
  const play = document.getElementById("play");
  const speed = document.getElementById("speed");
  const shown = document.getElementById("time");
  const end = model.horizon_s;
  let t = 0, playing = false, last = null;
  function seek(s) {
    t = Math.max(0, Math.min(end, s));
    if (Number(scrub.value) !== t) scrub.value = t;
    shown.textContent = t.toFixed(1) + " s of " + end.toFixed(1) + " s";
    map.draw(t);
  }
  function frame(now) {
    if (!playing) return;
    if (last !== null) seek(t + (now - last) / 1000 * Number(speed.value));
    last = now;
    if (t >= end) { toggle(false); return; }
    requestAnimationFrame(frame);
  }
  function toggle(on) {
    playing = on;
    play.textContent = on ? "pause" : "play";
    last = null;
    if (on) { if (t >= end) seek(0); requestAnimationFrame(frame); }
  }
  play.addEventListener("click", () => toggle(!playing));
  scrub.addEventListener("input", () => seek(Number(scrub.value)));
  window.floorReplay = { map, seek, time: () => t };
  seek(0);
})();
"""


def floor_html(model: dict[str, Any], path: Path, *, title: str = "") -> Path:
    """Write the replay page of `model` (`floor_model`) to `path`."""
    heading = html.escape(title or f"{model['case']}: the shop floor, replayed")
    horizon = float(model["horizon_s"])
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{heading}</title>
<style>body{{font:13px sans-serif;margin:12px}} #controls{{margin:6px 0}}
#scrub{{width:min(640px,70vw);vertical-align:middle}}
#time{{font-variant-numeric:tabular-nums}}</style>
</head><body><h3>{heading}</h3>
<div id="controls"><button id="play">play</button>
 <label>speed <select id="speed">{_speed_options(_default_speed(horizon))}</select></label>
 <input type="range" id="scrub" min="0" max="{horizon}" step="any" value="0">
 <span id="time"></span></div>
<div id="floor"></div>
<script type="application/json" id="floor-model">{_inline_json(model)}</script>
<script>{floor_script()}</script>
<script>{_PAGE_SCRIPT}</script>
</body></html>
"""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
