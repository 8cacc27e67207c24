"""Concurrency: 50 concurrent clients against a real server on an on-disk store, each
submitting an order (some retried with the same Idempotency-Key after giving up on the
first answer, some repeated after an answer) while reading snapshots, orders, jobs and
SPARQL. Every order is stored exactly once with its job, every retry is answered with the
first request's job, nothing answers 5xx, no write is lost. The load is
`bench/reliability.py`'s (which also measures the latencies); here only correctness."""

from __future__ import annotations

import importlib.util
import sys

import pytest

from reliability_support import ROOT, case_files, order_violations, select, start_server

_spec = importlib.util.spec_from_file_location(
    "lmas_bench_reliability", ROOT / "bench" / "reliability.py"
)
bench = importlib.util.module_from_spec(_spec)
sys.modules["lmas_bench_reliability"] = bench
_spec.loader.exec_module(bench)

CLIENTS = 50


class _Endpoint:
    def __init__(self, url: str) -> None:
        self.url = url

    def select(self, query: str):
        return select(self.url, query)


@pytest.mark.slow
def test_fifty_concurrent_clients_orders_stored_exactly_once(tmp_path):
    srv = start_server(tmp_path, plan_time_limit_s=1)
    try:
        with srv.client() as c:
            assert c.put("/knowledge", json=case_files()).status_code == 200
        result = bench.run_load(srv.url, clients=CLIENTS, orders=1, seed=1)

        assert not result.server_errors(), result.server_errors()
        # a request without an answer is only a first attempt the client gave up on
        assert all(s.endpoint == "POST /orders" for s in result.samples if s.status == 0)
        assert len(result.answers) == CLIENTS and result.replays >= CLIENTS // 2
        assert {s.endpoint for s in result.samples} >= {
            "GET /snapshot",
            "POST /sparql",
            "POST /orders",
        }
        assert bench.verify(srv.url, result) == []
        bad, stored = order_violations(_Endpoint(srv.url), operations_per_assembly=3)
        assert bad == [] and len(stored) == CLIENTS
    finally:
        srv.stop()
