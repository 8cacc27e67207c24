"""Reliability under load: concurrent clients submitting orders (some retried with the same
Idempotency-Key, as a client does after a lost answer) while reading snapshots, orders,
jobs and SPARQL, against a real `lmas serve` on an on-disk store.

Checks what must hold (no 5xx, every order stored exactly once with its job, every retry
answered with the first request's job) and writes p50/p95 latencies per endpoint to
`bench/results/reliability.md`. `tests/reliability/test_concurrency.py` runs the same load
and asserts the correctness only.

    .venv/bin/python bench/reliability.py [--clients 50] [--orders 1] [--url URL]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from lmas_kg.knowledge.case import FILES

ROOT = Path(__file__).resolve().parent.parent
TINY = ROOT / "tests" / "fixtures" / "execution_tiny"
OUT = ROOT / "bench" / "results" / "reliability.md"
SPARQL_QUERIES = (
    # the holons' states (the execution graph)
    "PREFIX hol: <https://w3id.org/lmas-kg/hollonto#> "
    "SELECT ?h ?s WHERE { ?h hol:hasState ?s } LIMIT 200",
    # the orders of the knowledge graph
    "PREFIX flermo: <https://w3id.org/lmas-kg/flermo#> "
    "SELECT (COUNT(?o) AS ?n) WHERE { ?o a flermo:CustomerOrder }",
)


# -- the case and the orders --------------------------------------------------------------


def tiny_case() -> dict[str, Any]:
    """The tiny case of the test fixtures, without orders."""
    files = {n: json.loads((TINY / n).read_text(encoding="utf-8")) for n in FILES}
    files["customer_order.json"] = {"orders": [], "optimization": {"time_limit_s": 1}}
    return files


def order_body(order_id: str) -> dict[str, Any]:
    return {
        "orders": [
            {
                "id": order_id,
                "customer": "load test",
                "items": [{"assembly_type": "ASM_A", "quantity": 1}],
                "earliest_start_s": 0.0,
                "latest_finish_s": 100000.0,
                "priority": 1,
            }
        ],
        "optimization": {"objective": "makespan", "time_limit_s": 1},
    }


# -- the load --------------------------------------------------------------------------------


@dataclass
class Sample:
    endpoint: str
    status: int  # 0: no answer (a client-side timeout or a dropped connection)
    seconds: float


@dataclass
class LoadResult:
    samples: list[Sample] = field(default_factory=list)
    #: Idempotency-Key -> (order id, job ids of every 2xx answer for it)
    answers: dict[str, tuple[str, list[str]]] = field(default_factory=dict)
    replays: int = 0
    problems: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    def server_errors(self) -> list[Sample]:
        return [s for s in self.samples if s.status >= 500]


def _client(
    url: str,
    n: int,
    orders: int,
    rng: random.Random,
    result: LoadResult,
    lock: threading.Lock,
    headers: dict[str, str],
    start: threading.Barrier,
) -> None:
    samples: list[Sample] = []
    answers: dict[str, tuple[str, list[str]]] = {}
    problems: list[str] = []
    replays = 0

    def call(c: httpx.Client, endpoint: str, method: str, path: str, **kw) -> httpx.Response | None:
        t0 = time.perf_counter()
        try:
            r = c.request(method, path, **kw)
        except httpx.TimeoutException:
            samples.append(Sample(endpoint, 0, time.perf_counter() - t0))
            return None
        samples.append(Sample(endpoint, r.status_code, time.perf_counter() - t0))
        return r

    def read(c: httpx.Client) -> None:
        what = rng.randrange(3)
        if what == 0:
            r = call(c, "GET /snapshot", "GET", "/snapshot")
            if r is not None and r.status_code == 200 and "holons" not in r.json():
                problems.append("a snapshot without holons")
        elif what == 1:
            q = rng.choice(SPARQL_QUERIES)
            call(
                c,
                "POST /sparql",
                "POST",
                "/sparql",
                data={"query": q},
                headers={"Accept": "application/sparql-results+json"},
            )
        else:
            call(c, "GET /orders", "GET", "/orders")

    with httpx.Client(base_url=url, timeout=120, headers=headers) as c:
        start.wait()
        for k in range(orders):
            oid, key = f"C{n:03d}-{k}", f"load-{n:03d}-{k}"
            body = order_body(oid)
            answers[key] = (oid, [])
            read(c)
            # every third order: the first attempt gives up after 50 ms (its answer is
            # lost) and the client retries with the same key, as it should
            lost_first = (n + k) % 3 == 0
            attempts = 0
            while True:
                attempts += 1
                timeout = 0.05 if lost_first and attempts == 1 else 120
                r = call(
                    c,
                    "POST /orders",
                    "POST",
                    "/orders",
                    json=body,
                    timeout=timeout,
                    headers={"Idempotency-Key": key},
                )
                if r is None:
                    continue
                if r.status_code != 202:
                    problems.append(f"{key}: {r.status_code} {r.text[:300]}")
                    break
                job = r.json()["job"]["id"]
                answers[key][1].append(job)
                replays += bool(r.json()["replayed"])
                if r.json()["orders"] != [oid]:
                    problems.append(f"{key}: the answer names {r.json()['orders']}")
                break
            # and every other client repeats a request that was answered (a retry after a
            # timeout on the client's side that the server did not notice)
            if n % 2 == 0:
                r = call(
                    c,
                    "POST /orders",
                    "POST",
                    "/orders",
                    json=body,
                    headers={"Idempotency-Key": key},
                )
                if r is not None and r.status_code == 202:
                    answers[key][1].append(r.json()["job"]["id"])
                    replays += bool(r.json()["replayed"])
                    if not r.json()["replayed"]:
                        problems.append(f"{key}: a repeated request was not a replay")
            read(c)
            if answers[key][1]:
                call(c, "GET /jobs/{id}", "GET", f"/jobs/{answers[key][1][0]}")
            call(c, "GET /orders/{id}", "GET", f"/orders/{oid}")
            read(c)
    with lock:
        result.samples += samples
        result.answers.update(answers)
        result.problems += problems
        result.replays += replays


def run_load(
    url: str, *, clients: int = 50, orders: int = 1, seed: int = 0, token: str | None = None
) -> LoadResult:
    """`clients` concurrent clients, each with its own connection, submitting `orders`
    orders and reading in between; returns every request's status and latency."""
    headers = {} if token is None else {"Authorization": f"Bearer {token}"}
    result = LoadResult()
    lock = threading.Lock()
    start = threading.Barrier(clients)
    threads = [
        threading.Thread(
            target=_client,
            args=(url, n, orders, random.Random(seed * 1000 + n), result, lock, headers, start),
        )
        for n in range(clients)
    ]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    result.wall_s = time.perf_counter() - t0
    return result


def verify(url: str, result: LoadResult, *, already: set[str] = frozenset()) -> list[str]:
    """What must hold after the load: every order stored exactly once, with the job every
    answer for its key named, that job recorded; no 5xx; no lost write."""
    bad = list(result.problems)
    bad += [f"{s.endpoint}: {s.status}" for s in result.server_errors()]
    with httpx.Client(base_url=url, timeout=120) as c:
        ids = [o["id"] for o in c.get("/orders").json()]
        jobs = {j["id"]: j for j in c.get("/jobs").json()}
        expected = {oid for oid, _ in result.answers.values()}
        if len(ids) != len(set(ids)):
            bad.append("an order is listed twice")
        if set(ids) != expected | set(already):
            bad.append(
                f"orders missing: {sorted(expected - set(ids))}, "
                f"unexpected: {sorted(set(ids) - expected - set(already))}"
            )
        q = (
            "PREFIX flermo: <https://w3id.org/lmas-kg/flermo#> "
            "PREFIX dcterms: <http://purl.org/dc/terms/> "
            "SELECT ?id (COUNT(DISTINCT ?o) AS ?n) (COUNT(DISTINCT ?a) AS ?assemblies) "
            "WHERE { ?o a flermo:CustomerOrder ; dcterms:identifier ?id . "
            "OPTIONAL { ?a flermo:forOrder ?o } } GROUP BY ?id"
        )
        r = c.post("/sparql", data={"query": q}, headers={"Accept": "application/json"})
        rows = r.json()["results"]["bindings"]
        for row in rows:
            if row["n"]["value"] != "1" or row["assemblies"]["value"] != "1":
                bad.append(
                    f"order {row['id']['value']}: {row['n']['value']} nodes, "
                    f"{row['assemblies']['value']} assemblies"
                )
        for key, (oid, answered) in result.answers.items():
            if not answered:
                bad.append(f"{key}: never accepted")
                continue
            if len(set(answered)) != 1:
                bad.append(f"{key}: answered with different jobs {answered}")
            job = jobs.get(answered[0])
            if job is None or oid not in job["orders"]:
                bad.append(f"{key}: job {answered[0]} is not recorded with {oid}")
            order = c.get(f"/orders/{oid}")
            if order.status_code != 200 or order.json()["job"] != answered[0]:
                bad.append(f"{key}: GET /orders/{oid} -> {order.status_code} {order.text[:200]}")
        keyed = [j for j in jobs.values() if j["orders"] and j["orders"][0] in expected]
        if len(keyed) != len(result.answers):
            bad.append(f"{len(keyed)} jobs for {len(result.answers)} keys")
    return bad


# -- the figures ------------------------------------------------------------------------------


def percentile(values: list[float], p: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return float("nan")
    k = (len(ordered) - 1) * p
    lo, hi = int(k), min(int(k) + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (k - lo)


def latency_table(result: LoadResult) -> list[dict[str, Any]]:
    by: dict[str, list[Sample]] = defaultdict(list)
    for s in result.samples:
        by[s.endpoint].append(s)
    rows = []
    for endpoint in sorted(by):
        answered = [s.seconds for s in by[endpoint] if s.status]
        statuses: dict[int, int] = defaultdict(int)
        for s in by[endpoint]:
            statuses[s.status] += 1
        rows.append(
            {
                "endpoint": endpoint,
                "requests": len(by[endpoint]),
                "statuses": dict(sorted(statuses.items())),
                "p50_ms": 1000 * percentile(answered, 0.50),
                "p95_ms": 1000 * percentile(answered, 0.95),
                "max_ms": 1000 * max(answered, default=float("nan")),
                "mean_ms": 1000 * statistics.fmean(answered) if answered else float("nan"),
            }
        )
    return rows


def markdown(
    result: LoadResult, rows: list[dict[str, Any]], bad: list[str], clients: int, orders: int
) -> str:
    lines = [
        "# Reliability under load",
        "",
        f"Generated by `bench/reliability.py`: {clients} concurrent clients (one thread and "
        f"one connection each) against `lmas serve` on an on-disk store, the tiny case of "
        f"`tests/fixtures/execution_tiny`. Each client submits {orders} order(s) (every third "
        "first attempt gives up after 50 ms and is retried with the same `Idempotency-Key`; "
        "every other client repeats an answered request) and reads snapshots, order lists, "
        "its job, its order and SPARQL queries in between. Planning jobs run meanwhile "
        "(1 s limit). Machine: "
        f"{os.cpu_count()} cores shared with other work, Python {platform.python_version()}.",
        "",
        f"Wall time {result.wall_s:.1f} s, {len(result.samples)} requests, "
        f"{result.replays} answered as replays; status 0 = the client gave up waiting.",
        "",
        "| endpoint | requests | statuses | p50 [ms] | p95 [ms] | max [ms] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        statuses = ", ".join(f"{k}: {v}" for k, v in r["statuses"].items())
        lines.append(
            f"| `{r['endpoint']}` | {r['requests']} | {statuses} | {r['p50_ms']:.0f} | "
            f"{r['p95_ms']:.0f} | {r['max_ms']:.0f} |"
        )
    lines += [
        "",
        "`POST /orders` is serialised on purpose (an order is validated against the whole "
        "stored case, SHACL included, and stored with its job record in one transaction), "
        "so its latency is the queue of the other clients' orders (about 0.3-0.6 s of "
        "validation each). Reads do not wait for that queue (the route thread pool has 128 "
        "threads, so waiting submissions cannot take them all) but share the server's one "
        "Python interpreter with the validation, which is what their p95 is made of. A "
        "SPARQL query runs in a forked worker (at most 4 at once); the fork waits for the "
        "store's write lock, which an order holds while it is validated.",
        "",
        "Correctness: "
        + (
            "every order stored exactly once with its job, no 5xx, every retry "
            "answered with the first request's job."
            if not bad
            else "FAILED: " + "; ".join(bad[:20])
        ),
        "",
    ]
    return "\n".join(lines)


# -- a server of our own ---------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn_server(
    store: Path, *, root: Path = ROOT, **settings: object
) -> tuple[subprocess.Popen[bytes], str]:
    """`lmas serve` of the checkout at `root` (its own packages first on the path) on a free
    loopback port, with `LMAS_<SETTING>` variables; waits until it answers."""
    port = _free_port()
    env = {
        **os.environ,
        "LMAS_STORE": str(store),
        "LMAS_PORT": str(port),
        "LMAS_HOST": "127.0.0.1",
        "LMAS_PLAN_TIME_LIMIT_S": "1",
        "LMAS_PLAN_THREADS": "1",
        "PYTHONPATH": os.pathsep.join([str(root), str(root / "api")]),
    }
    env.update({f"LMAS_{k.upper()}": str(v) for k, v in settings.items()})
    process = subprocess.Popen(
        [sys.executable, "-m", "lmas_kg.cli", "serve", "--log-level", "warning"],
        cwd=root,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError("the server exited")
        try:
            if httpx.get(url + "/simulation", timeout=2).status_code == 200:
                return process, url
        except httpx.HTTPError:
            time.sleep(0.2)
    process.kill()
    raise RuntimeError("the server did not start")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--orders", type=int, default=1, help="orders per client")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--url", help="a running server with the tiny case loaded (else: spawn one)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    process = None
    with tempfile.TemporaryDirectory() as tmp:
        url = args.url
        if url is None:
            process, url = spawn_server(Path(tmp) / "store")
            r = httpx.put(url + "/knowledge", json=tiny_case(), timeout=60)
            r.raise_for_status()
        try:
            result = run_load(url, clients=args.clients, orders=args.orders, seed=args.seed)
            bad = verify(url, result)
        finally:
            if process is not None:
                process.terminate()
                process.wait(60)
    rows = latency_table(result)
    text = markdown(result, rows, bad, args.clients, args.orders)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(text)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
