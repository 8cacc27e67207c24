"""Schemathesis against the live server's OpenAPI schema (its CLI, bounded): examples,
coverage (schema-derived positive and negative values, wrong methods), fuzzing and stateful
sequences over the API links. Every response must be no 5xx, have a documented status,
content type and headers, match its response schema, and every schema-violating request
must be refused.

Bounds: at most 30 examples per operation and a time budget (`LMAS_SCHEMATHESIS_SECONDS`,
default 35 s; the run repeats fuzzing until it is spent). Left out: `POST
/knowledge/generate` (it generates and loads a benchmark case of hundreds of operations:
a long job, not an input check). Not checked: `positive_data_acceptance` — the seven
files' content is typed loosely in the schema on purpose (the domain checks it, SHACL
included, and lists every violation), so schema-valid content is often a 422 by design.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from reliability_support import case_files, order, start_server, wait_for, wait_job

BUDGET_S = int(os.environ.get("LMAS_SCHEMATHESIS_SECONDS", "35"))
SEED = os.environ.get("LMAS_SCHEMATHESIS_SEED", "8")


def _st() -> str:
    found = shutil.which("st", path=str(Path(sys.executable).parent)) or shutil.which("st")
    if found is None:
        pytest.skip("schemathesis is not installed (.venv/bin/pip install schemathesis)")
    return found


@pytest.mark.slow
def test_schemathesis_finds_no_5xx_and_every_response_matches_the_schema(tmp_path):
    st = _st()
    srv = start_server(tmp_path, sparql_timeout_s=2, plan_time_limit_s=1)
    try:
        with srv.client() as c:  # a case, a plan and an execution, so ids resolve
            assert c.put("/knowledge", json=case_files()).status_code == 200
            r = c.post("/orders", json=order("ORDER_1", 2))
            assert wait_job(c, r.json()["job"]["id"])["status"] == "done"
            c.post("/simulation/start", json={"paced": False})
            wait_for(lambda: c.get("/simulation").json()["state"] == "finished")
        cmd = [
            st,
            "run",
            f"{srv.url}/openapi.json",
            "--max-examples",
            "30",
            "--max-time",
            str(BUDGET_S),
            "--workers",
            "1",
            "--checks",
            "all",
            "--exclude-checks",
            # DELETE /orders/{id} cancels an order: the order stays readable, CANCELLED
            # with its change record (docs/service.md), as a cancelled order does in a MES
            "positive_data_acceptance,use_after_free",
            "--exclude-path",
            "/knowledge/generate",
            "--exclude-path",  # an event stream does not end: no answer to check
            "/events/stream",
            "--generation-database",
            "none",
            "--seed",
            SEED,
            "--request-timeout",
            "30",
            "--no-color",
        ]
        run = subprocess.run(
            cmd, cwd=tmp_path, capture_output=True, text=True, timeout=BUDGET_S + 180
        )
        report = run.stdout + run.stderr
        assert run.returncode == 0, report[-12000:]
        tested = re.search(r"Tested:\s+(\d+)", report)
        assert tested and int(tested.group(1)) >= 25, report[-3000:]
        assert httpx.get(srv.url + "/simulation", timeout=30).status_code == 200
    finally:
        srv.stop()
