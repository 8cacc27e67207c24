"""The API tests' fixtures: one real server per module, and that server with the tiny case
planned. The helpers behind them are in `support.server`."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from support.server import Server, case_files, start_server, tiny_order, wait_job


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("server")
    srv = start_server(tmp, sparql_timeout_s=2, sparql_max_result_bytes=300_000)
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def planned_server(server: Server) -> Server:
    """The module's server with the tiny case loaded, ORDER_1 accepted and planned."""
    with server.client() as c:
        assert c.put("/knowledge", json=case_files()).status_code == 200
        r = c.post("/orders", json=tiny_order())
        assert r.status_code == 202, r.text
        wait_job(c, r.json()["job"]["id"])
    return server
