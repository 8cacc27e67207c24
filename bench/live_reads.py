"""Live reads under many viewers: 50 pages reading `GET /snapshot` of a paced run, and one
page's push stream, against a real `lmas serve` on an on-disk store.

The server gets benchmark case l3 (seed 0), plans it (10 s) and executes it paced; then 50
clients (one thread and one keep-alive connection each) read `/snapshot` as a page does,
sending the ETag of the last answer as `If-None-Match`: (a) every 0.5 s for 30 s, (b) as fast
as they can for 15 s; and, for comparison in the same run, (a) and (b) again without
`If-None-Match` (every answer a full body). One more client holds `GET /events/stream`
throughout and measures each transition's push latency (received − `committed_at`, one
machine, one clock). With `--baseline DIR` the same load also runs against the server of
another checkout (e.g. the code before the live cache) for a ratio within one run.

    .venv/bin/python bench/live_reads.py [--clients 50] [--baseline DIR]

Writes bench/results/live_reads.md and .json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import random
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.synchronize import Event as EventType
from pathlib import Path
from typing import Any

import httpx
import reliability  # bench/reliability.py: the same way to start a server

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "bench" / "results" / "live_reads.md"
CASE, SEED, PLAN_LIMIT_S = "l3", 0, 10
MAX_SPEED = 20.0  # simulated s per wall s, lowered when the run would end too soon
SCENARIOS = (  # (name, seconds, seconds between a client's reads (0: at once), conditional)
    ("poll 0.5 s, If-None-Match", 30.0, 0.5, True),
    ("as fast as possible, If-None-Match", 15.0, 0.0, True),
    ("poll 0.5 s, full bodies", 30.0, 0.5, False),
    ("as fast as possible, full bodies", 15.0, 0.0, False),
)


# -- a server ----------------------------------------------------------------------------------


def spawn_server(root: Path, store: Path) -> tuple[subprocess.Popen[bytes], str]:
    """`lmas serve` of the checkout at `root` (its own packages first on the path)."""
    return reliability.spawn_server(
        store, root=root, plan_time_limit_s=PLAN_LIMIT_S, plan_threads=2
    )


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process `pid` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def prepare(url: str, window_s: float) -> dict[str, Any]:
    """Load, plan and start case l3 paced, at a speed that keeps it running `window_s`."""
    with httpx.Client(base_url=url, timeout=120) as c:
        c.post("/knowledge/generate", json={"case": CASE, "seed": SEED}).raise_for_status()
        job = c.post("/jobs").json()
        deadline = time.monotonic() + PLAN_LIMIT_S + 120
        while c.get(f"/jobs/{job['id']}").json()["status"] in ("queued", "running"):
            if time.monotonic() > deadline:
                raise RuntimeError("planning did not finish")
            time.sleep(0.5)
        result = c.get(f"/jobs/{job['id']}").json()["result"]
        makespan = float(result["makespan_s"])
        speed = min(MAX_SPEED, makespan / (1.5 * window_s))
        c.post("/simulation/start", json={"speed": speed}).raise_for_status()
        holons = len(c.get("/snapshot").json()["holons"])
    return {"makespan_s": makespan, "speed": speed, "holons": holons}


# -- the load ----------------------------------------------------------------------------------


@dataclass
class Scenario:
    name: str
    seconds: float
    latencies: list[float] = field(default_factory=list)
    statuses: Counter[int] = field(default_factory=Counter)
    bytes_received: int = 0
    wall_s: float = 0.0
    server_cpu_s: float = 0.0
    window: tuple[float, float] = (0.0, 0.0)  # wall clock (time.time()) from, to

    def row(self) -> dict[str, Any]:
        ordered = sorted(self.latencies)
        return {
            "scenario": self.name,
            "requests": sum(self.statuses.values()),
            "statuses": {str(k): v for k, v in sorted(self.statuses.items())},
            "server_errors": sum(v for k, v in self.statuses.items() if k >= 500 or k == 0),
            "p50_ms": 1000 * percentile(ordered, 0.50),
            "p95_ms": 1000 * percentile(ordered, 0.95),
            "max_ms": 1000 * (ordered[-1] if ordered else float("nan")),
            "answers_per_s": len(ordered) / self.wall_s if self.wall_s else 0.0,
            "mb_received": self.bytes_received / 1e6,
            "server_cpu_s": self.server_cpu_s,
        }


def percentile(ordered: list[float], p: float) -> float:
    if not ordered:
        return float("nan")
    k = (len(ordered) - 1) * p
    lo, hi = int(k), min(int(k) + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (k - lo)


def _page(
    url: str,
    scenario: Scenario,
    interval_s: float,
    conditional: bool,
    start: threading.Barrier,
    lock: threading.Lock,
    phase: float,
) -> None:
    """One page reading /snapshot until the scenario's time is up."""
    latencies: list[float] = []
    statuses: Counter[int] = Counter()
    received = 0
    etag: str | None = None
    with httpx.Client(base_url=url, timeout=30) as c:
        c.get("/simulation")  # the connection is open before the clock starts
        start.wait()
        t0 = time.monotonic()
        end, tick = t0 + scenario.seconds, t0 + phase * interval_s
        while True:
            if interval_s:
                delay = tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                tick += interval_s
            if time.monotonic() >= end:
                break
            headers = {"If-None-Match": etag} if conditional and etag else {}
            s0 = time.perf_counter()
            try:
                r = c.get("/snapshot", headers=headers)
            except httpx.HTTPError:
                statuses[0] += 1
                continue
            latencies.append(time.perf_counter() - s0)
            statuses[r.status_code] += 1
            received += len(r.content)
            if r.status_code == 200:
                etag = r.headers.get("etag")
    with lock:
        scenario.latencies += latencies
        scenario.statuses.update(statuses)
        scenario.bytes_received += received


def run_scenario(
    url: str, pid: int, name: str, seconds: float, interval_s: float, conditional: bool,
    clients: int,
) -> Scenario:  # fmt: skip
    scenario = Scenario(name, seconds)
    start = threading.Barrier(clients + 1)
    lock = threading.Lock()
    rng = random.Random(0)
    threads = [
        threading.Thread(
            target=_page,
            args=(url, scenario, interval_s, conditional, start, lock, rng.random()),
        )
        for _ in range(clients)
    ]
    for t in threads:
        t.start()
    start.wait()
    cpu0, t0, w0 = cpu_seconds(pid), time.monotonic(), time.time()
    for t in threads:
        t.join()
    scenario.wall_s = time.monotonic() - t0
    scenario.window = (w0, time.time())
    scenario.server_cpu_s = cpu_seconds(pid) - cpu0
    return scenario


class PushClient:
    """One page's `GET /events/stream`, read in a process of its own (the load's 50 threads
    share this one's interpreter, which would delay the reading): each transition's
    arrival, push latency and sequence number."""

    def __init__(self, url: str) -> None:
        context = multiprocessing.get_context("spawn")
        self._stop = context.Event()
        self._results, sender = context.Pipe(duplex=False)
        self._process = context.Process(
            target=_read_pushes, args=(url, sender, self._stop), daemon=True
        )
        self._process.start()
        self.connected_at = 0.0
        self.available = True
        self.transitions: list[tuple[float, float, int]] = []  # (arrival, latency, sequence)

    def close(self) -> None:
        """Stop reading and collect what was read."""
        self._stop.set()
        self.available, self.connected_at, self.transitions = self._results.recv()
        self._process.join(timeout=30)

    def summary(self, windows: dict[str, tuple[float, float]]) -> dict[str, Any]:
        """Push latency of the transitions committed after the stream was connected (the
        run before is its backlog, not a push), in all and while each scenario ran."""
        pushed = [t for t in self.transitions if t[0] - t[1] >= self.connected_at]
        seqs = [seq for _, _, seq in pushed]
        return {
            "in_order_without_gaps": seqs == list(range(seqs[0], seqs[0] + len(seqs)))
            if seqs
            else True,
            "all": _latency_summary([lat for _, lat, _ in pushed]),
            "by_scenario": {
                name: _latency_summary([lat for at, lat, _ in pushed if w0 <= at < w1])
                for name, (w0, w1) in windows.items()
            },
        }


def _read_pushes(url: str, results: Connection, stop: EventType) -> None:
    """The push client's process: read the stream in a thread until `stop`, then send
    (available, connected_at, transitions) back."""
    transitions: list[tuple[float, float, int]] = []
    state = {"available": True, "connected_at": 0.0}
    client = httpx.Client(timeout=httpx.Timeout(10, read=60))

    def read() -> None:
        try:
            with client.stream("GET", url + "/events/stream") as r:
                if r.status_code != 200:
                    state["available"] = False
                    return
                kind = None
                for line in r.iter_lines():
                    if line.startswith("event:"):
                        kind = line[6:].strip()
                    elif (
                        line.startswith("data:") and kind == "status" and not state["connected_at"]
                    ):
                        state["connected_at"] = time.time()
                    elif line.startswith("data:") and kind == "transition":
                        now = time.time()
                        data = json.loads(line[5:])
                        latency = now - float(data["committed_at"])
                        transitions.append((now, latency, int(data["sequence"])))
        except httpx.HTTPError:
            pass  # closed at the end

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    stop.wait()
    client.close()
    reader.join(timeout=10)
    results.send((state["available"], state["connected_at"], list(transitions)))


def _latency_summary(latencies: list[float]) -> dict[str, Any]:
    ordered = sorted(latencies)
    return {
        "transitions": len(ordered),
        "p50_ms": 1000 * percentile(ordered, 0.50),
        "p95_ms": 1000 * percentile(ordered, 0.95),
        "max_ms": 1000 * (ordered[-1] if ordered else float("nan")),
    }


def measure(root: Path, clients: int) -> dict[str, Any]:
    """Every scenario against the server of the checkout at `root`."""
    window = sum(s[1] for s in SCENARIOS) + 30
    with tempfile.TemporaryDirectory() as tmp:
        process, url = spawn_server(root, Path(tmp) / "store")
        try:
            setup = prepare(url, window)
            push = PushClient(url)
            time.sleep(2.0)  # connected, its backlog read
            rows, windows = [], {}
            for name, seconds, interval, conditional in SCENARIOS:
                scenario = run_scenario(
                    url, process.pid, name, seconds, interval, conditional, clients
                )
                rows.append(scenario.row())
                windows[name] = scenario.window
            push.close()
            state = httpx.get(url + "/simulation", timeout=30).json()
        finally:
            process.terminate()
            process.wait(60)
    return {
        "root": str(root),
        **setup,
        "rows": rows,
        "push": push.summary(windows) if push.available else None,
        "still_running": state["state"] == "running",
    }


# -- the figures --------------------------------------------------------------------------------


def markdown(runs: list[dict[str, Any]], clients: int) -> str:
    first = runs[0]
    lines = [
        "# Live reads under many viewers",
        "",
        f"Generated by `bench/live_reads.py`: `lmas serve` on an on-disk store with case "
        f"{CASE} (seed {SEED}, {first['holons']} holons), planned for {PLAN_LIMIT_S} s "
        f"(makespan {first['makespan_s']:.0f} s) and executed paced at "
        f"{first['speed']:.1f} simulated s per wall s. {clients} clients (one thread and one "
        "keep-alive connection each) read `GET /snapshot` as a page does, with the ETag of "
        "their last answer as `If-None-Match` (or, for comparison, without: every answer a "
        "full body); one more, in a process of its own, holds `GET /events/stream` (push "
        "latency of the transitions committed after it connected). The clients run on the same "
        f"machine: {os.cpu_count()} cores shared with the server and other work, Python "
        f"{platform.python_version()}. Latency is the client's, connection open.",
        "",
        "| server | scenario | requests | statuses | p50 [ms] | p95 [ms] | max [ms] | "
        "answers/s | MB received | server CPU [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        label = "this code" if Path(run["root"]) == ROOT else f"`{run['root']}`"
        for r in run["rows"]:
            statuses = ", ".join(f"{k}: {v}" for k, v in r["statuses"].items())
            lines.append(
                f"| {label} | {r['scenario']} | {r['requests']} | {statuses} | "
                f"{r['p50_ms']:.1f} | {r['p95_ms']:.1f} | {r['max_ms']:.0f} | "
                f"{r['answers_per_s']:.0f} | {r['mb_received']:.1f} | {r['server_cpu_s']:.1f} |"
            )
    lines += ["", "Push latency (a transition's `committed_at` to its arrival at the client):", ""]
    for run in runs:
        label = "this code" if Path(run["root"]) == ROOT else f"`{run['root']}`"
        push = run["push"]
        if push is None:
            lines.append(f"- {label}: no `GET /events/stream`.")
        else:
            lines.append(
                f"- {label}, in all: {_latency_text(push['all'])}; in sequence order without "
                f"gaps: {push['in_order_without_gaps']}."
            )
            for name, figures in push["by_scenario"].items():
                lines.append(f'  - while "{name}": {_latency_text(figures)}')
    lines += [
        "",
        "With `If-None-Match` nearly every poll is answered `304` (the snapshot changes only "
        "when the execution does); the full-body rows show the per-version cache alone (one "
        'build and one encoding per version for every client). "As fast as possible" '
        "saturates the machine (clients and server share its cores): its latency is the "
        "queue, about clients / answers per second, and the push latency measured meanwhile "
        "includes it.",
        "",
    ]
    for run in runs:
        if not run["still_running"]:
            lines.append(f"WARNING: the run of `{run['root']}` ended before the measurement did.")
    base = next((r for r in runs if Path(r["root"]) != ROOT), None)
    if base is not None:
        ours = {r["scenario"]: r for r in first["rows"]}
        theirs = {r["scenario"]: r for r in base["rows"]}
        lines.append("Ratios, the other server's figure over this code's:")
        lines.append("")
        for name, row in ours.items():
            other = theirs.get(name)
            if other and row["p95_ms"] and row["answers_per_s"]:
                lines.append(
                    f"- {name}: p95 {other['p95_ms'] / row['p95_ms']:.0f}x, answers/s "
                    f"{other['answers_per_s'] / row['answers_per_s']:.2f}x"
                )
        lines.append("")
    return "\n".join(lines)


def _latency_text(figures: dict[str, Any]) -> str:
    return (
        f"{figures['transitions']} transitions, p50 {figures['p50_ms']:.1f} ms, p95 "
        f"{figures['p95_ms']:.1f} ms, max {figures['max_ms']:.0f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--baseline", type=Path, help="also measure the server of this checkout")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    runs = [measure(ROOT, args.clients)]
    if args.baseline is not None:
        runs.append(measure(args.baseline.resolve(), args.clients))
    text = markdown(runs, args.clients)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    args.out.with_suffix(".json").write_text(
        json.dumps({"clients": args.clients, "runs": runs}, indent=2) + "\n", encoding="utf-8"
    )
    print(text)
    bad = any(r["server_errors"] for run in runs[:1] for r in run["rows"])
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
