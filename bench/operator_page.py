"""The operator page under a factory-sized floor: frame rate of the floor map and push latency
of transitions, measured in headless Chromium against a real `lmas serve` running h9.

1. Live: h9 (seed 0) planned, then executed paced; the page follows it (server-sent events,
   the map drawn every animation frame). Frame intervals come from requestAnimationFrame
   timestamps in the page; push latency is the page's receipt time of each transition minus
   the wall time the server committed it (same machine, same clock).
2. Every unit moving: the same page, its map given h9's model with one move per mover
   spanning the measured window (every one of h9's units and transporters travels at once),
   drawn every frame.

Writes `bench/results/operator_page.md` and `.json`.

    .venv/bin/python bench/operator_page.py [--case h9] [--speed 20] [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from support.browser import open_page  # noqa: E402
from support.server import start_server, wait_job  # noqa: E402

OUT = ROOT / "bench" / "results" / "operator_page.md"

# Frame intervals (ms) over `seconds`, and how many movers were moving at each frame.
MEASURE_FRAMES = """
async (seconds) => {
  const map = window.lmasFloor;
  const moving = (t) => map.model.movers.filter((m) =>
    m.moves.some((x) => x.start_s <= t && t < x.end_s && (x.from_cell[0] !== x.to_cell[0] ||
      x.from_cell[1] !== x.to_cell[1]))).length;
  const gaps = [], counts = [];
  let last = null;
  const end = performance.now() + 1000 * seconds;
  await new Promise((done) => {
    const step = (now) => {
      if (last !== null) gaps.push(now - last);
      last = now;
      counts.push(moving(Number(document.querySelector('#sim-time').textContent)));
      if (now < end) requestAnimationFrame(step); else done();
    };
    requestAnimationFrame(step);
  });
  return { gaps, counts, movers: map.model.movers.length };
}
"""

# A second map beside the live one, given h9's model with every mover on one long move across
# the floor, drawn every frame at a clock advancing at `speed`: frame intervals and movers
# moving at each frame, as above.
ALL_MOVING = """
async ([seconds, speed]) => {
  const model = JSON.parse(JSON.stringify(window.lmasFloor.model));
  const g = model.grid;
  model.movers.forEach((m, i) => {
    const to = [(m.start_cell[0] + 1 + i) % g.width, (m.start_cell[1] + 2 + i) % g.height];
    m.moves = [{ kind: "move", from_cell: m.start_cell, to_cell: to, start_s: 0,
                 end_s: 1e6, carrying: null, station: null }];
  });
  const box = document.createElement("div");
  document.querySelector("#floor").append(box);
  const map = FloorMap.create(box, model);
  const gaps = [], counts = [];
  let last = null, t0 = null;
  const end = performance.now() + 1000 * seconds;
  await new Promise((done) => {
    const step = (now) => {
      if (t0 === null) t0 = now;
      if (last !== null) gaps.push(now - last);
      last = now;
      map.draw(1 + ((now - t0) / 1000) * speed);
      counts.push(model.movers.length);
      if (now < end) requestAnimationFrame(step); else done();
    };
    requestAnimationFrame(step);
  });
  box.remove();
  return { gaps, counts, movers: model.movers.length };
}
"""


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


def frame_figures(sample: dict[str, Any]) -> dict[str, Any]:
    gaps = sample["gaps"]
    return {
        "frames": len(gaps),
        "fps_mean": round(1000 * len(gaps) / sum(gaps), 1) if gaps else 0.0,
        "frame_ms_p50": round(percentile(gaps, 0.5), 2),
        "frame_ms_p95": round(percentile(gaps, 0.95), 2),
        "frame_ms_max": round(max(gaps), 2) if gaps else None,
        "moving_mean": round(statistics.fmean(sample["counts"]), 1) if sample["counts"] else 0,
        "moving_max": max(sample["counts"]) if sample["counts"] else 0,
        "movers": sample["movers"],
    }


def measure(case: str, speed: float, seconds: float, plan_s: int) -> dict[str, Any]:
    srv = start_server(Path(tempfile.mkdtemp(prefix="lmas-page-bench-")), plan_time_limit_s=plan_s)
    try:
        with srv.client() as c:
            r = c.post("/knowledge/generate", json={"case": case, "seed": 0})
            r.raise_for_status()
            job = c.post("/jobs").json()
            assert wait_job(c, job["id"], timeout_s=plan_s * 4 + 60)["status"] == "done"
        with open_page(srv.url + "/", width=1600, height=1200) as page:
            page.wait_for_selector("#floor-svg")
            page.fill("#speed", str(speed))
            page.click("#sim-start")
            page.wait_for_function("window.lmasPushLatencies.length > 0")
            live = frame_figures(page.evaluate(MEASURE_FRAMES, seconds))
            every = frame_figures(page.evaluate(ALL_MOVING, [seconds, speed]))
            latencies = page.evaluate("window.lmasPushLatencies.slice()")
        ms = [1000 * x for x in latencies]
        push = {
            "transitions": len(ms),
            "p50_ms": round(percentile(ms, 0.5), 1),
            "p95_ms": round(percentile(ms, 0.95), 1),
            "max_ms": round(max(ms), 1) if ms else None,
        }
        return {"case": case, "speed": speed, "seconds": seconds, "live": live,
                "all_moving": every, "push": push}  # fmt: skip
    finally:
        srv.stop()


def report(r: dict[str, Any]) -> str:
    rows = [
        "| run | frames | mean fps | frame p50 [ms] | frame p95 [ms] | max [ms] "
        "| movers moving (mean / max of all) |",
        "|---|---|---|---|---|---|---|",
    ]
    runs = (("live paced run", r["live"]), ("every unit moving (second map)", r["all_moving"]))
    for name, f in runs:
        rows.append(
            f"| {name} | {f['frames']} | {f['fps_mean']} | {f['frame_ms_p50']} | "
            f"{f['frame_ms_p95']} | {f['frame_ms_max']} | {f['moving_mean']} / "
            f"{f['moving_max']} of {f['movers']} |"
        )
    p = r["push"]
    return "\n".join(
        [
            "# The operator page: floor map frame rate and push latency",
            "",
            f"Generated by `bench/operator_page.py`: case {r['case']} (seed 0) planned and "
            f"executed paced at {r['speed']} simulated s per wall s by `lmas serve`; headless "
            f"Chromium (Debian's) on the same machine, {r['seconds']} s per measurement. "
            f"Machine: 2 cores shared with other work, Python {platform.python_version()}.",
            "",
            *rows,
            "",
            f"Push latency (server commit of a transition to its receipt in the page, "
            f"{p['transitions']} transitions): p50 {p['p50_ms']} ms, p95 {p['p95_ms']} ms, "
            f"max {p['max_ms']} ms.",
            "",
        ]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", default="h9")
    parser.add_argument("--speed", type=float, default=20.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--plan-time-limit", type=int, default=10)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    result = measure(args.case, args.speed, args.seconds, args.plan_time_limit)
    text = report(result)
    print(text)
    args.out.write_text(text, encoding="utf-8")
    args.out.with_suffix(".json").write_text(json.dumps(result, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
