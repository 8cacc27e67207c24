"""A real server: `lmas serve` (uvicorn) in a subprocess on a free loopback port, with an
on-disk store in a temporary folder, and the small inputs the API tests send it."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from lmas_kg.knowledge.case import FILES
from support.paths import ROOT, TINY


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def case_files(folder: Path = TINY, *, without_orders: bool = True) -> dict:
    files = {name: json.loads((folder / name).read_text(encoding="utf-8")) for name in FILES}
    if without_orders:
        files["customer_order.json"] = {
            "orders": [],
            "optimization": files["customer_order.json"].get("optimization", {}),
        }
    return files


def tiny_order(order_id: str = "ORDER_1", quantity: int = 2) -> dict:
    return {
        "orders": [
            {
                "id": order_id,
                "customer": "ACME",
                "items": [{"assembly_type": "ASM_A", "quantity": quantity}],
                "earliest_start_s": 0.0,
                "latest_finish_s": 10000.0,
                "priority": 1,
            }
        ],
        "optimization": {"objective": "makespan", "time_limit_s": 3},
    }


@dataclass
class Server:
    url: str
    store: Path
    env: dict[str, str]
    process: subprocess.Popen
    log: Path
    token: str | None = None
    headers: dict[str, str] = field(default_factory=dict)

    def client(self, **kwargs) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=60, headers=self.headers, **kwargs)

    def kill(self) -> None:
        """SIGKILL: no shutdown handler runs (a crash)."""
        with contextlib.suppress(ProcessLookupError):
            self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=30)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.kill()


def start_server(tmp: Path, *, store: Path | None = None, **settings: object) -> Server:
    """`lmas serve` with `LMAS_<SETTING>` variables; waits until it answers."""
    port = free_port()
    store = store or tmp / "store"
    env = {
        **os.environ,
        "LMAS_STORE": str(store),
        "LMAS_HOST": "127.0.0.1",
        "LMAS_PORT": str(port),
        "LMAS_PLAN_TIME_LIMIT_S": "5",
        "LMAS_PLAN_THREADS": "1",
    }
    for key, value in settings.items():
        env[f"LMAS_{key.upper()}"] = str(value)
    log = tmp / f"server-{port}.log"
    process = subprocess.Popen(
        [sys.executable, "-m", "lmas_kg.cli", "serve", "--log-level", "warning"],
        cwd=ROOT,
        env=env,
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
    )
    token = settings.get("token")
    server = Server(
        f"http://127.0.0.1:{port}",
        store,
        env,
        process,
        log,
        token=None if token is None else str(token),
        headers={} if token is None else {"Authorization": f"Bearer {token}"},
    )
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the server exited:\n{log.read_text()}")
        try:
            if httpx.get(server.url + "/simulation", timeout=2).status_code == 200:
                return server
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    server.kill()
    raise RuntimeError(f"the server did not start:\n{log.read_text()}")


def wait_job(client: httpx.Client, job_id: str, timeout_s: float = 60) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"/jobs/{job_id}").json()
        if job["status"] not in ("queued", "running"):
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish: {job}")


def planned_tiny(client: httpx.Client) -> None:
    """The tiny case put, its order planned (the plan in force)."""
    assert client.put("/knowledge", json=case_files()).status_code == 200
    wait_job(client, client.post("/orders", json=tiny_order()).json()["job"]["id"])


def paced_tiny_run(client: httpx.Client, *, speed: float = 20, past_s: float = 60) -> list[dict]:
    """The tiny case planned and run paced at `speed` until past `past_s`; the events so far."""
    planned_tiny(client)
    assert client.post("/simulation/start", json={"speed": speed}).json()["state"] == "running"
    wait_for(lambda: client.get("/simulation").json()["time_s"] > past_s)
    events: list[dict] = client.get("/events", params={"limit": 10000}).json()
    return events


def wait_for(predicate, timeout_s: float = 30, interval: float = 0.1):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError("condition not met in time")
