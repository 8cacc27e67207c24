"""The curl examples of the README's service section work as written against a live server:
every `sh` block between `<!-- api` and `<!-- /api -->` is run, in order, in one bash session
with `LMAS` pointing at the server."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from support.paths import ROOT
from support.server import start_server

README = ROOT / "README.md"


def api_section() -> str:
    text = README.read_text(encoding="utf-8")
    return text[text.index("<!-- api") : text.index("<!-- /api -->")]


@pytest.mark.skipif(shutil.which("curl") is None, reason="curl is not installed")
def test_curl_examples_of_the_readme(tmp_path):
    blocks = re.findall(r"```sh\n(.*?)```", api_section(), re.DOTALL)
    assert len(blocks) >= 8
    srv = start_server(tmp_path, plan_time_limit_s=5)
    work = tmp_path / "work"
    work.mkdir()
    (work / "examples").symlink_to(ROOT / "examples")
    try:
        script = "set -euo pipefail\n" + "\n".join(
            b.replace("LMAS=http://127.0.0.1:8000", f"LMAS={srv.url}") for b in blocks
        )
        run = subprocess.run(
            ["bash", "-c", script], cwd=work, capture_output=True, text=True, timeout=300
        )
        out = run.stdout
        assert run.returncode == 0, run.stderr + out
        assert '"examples":["pump-c1"]' in out
        assert "HTTP/1.1 202" in out and "location: /jobs/" in out.lower()
        assert '"status":"done"' in out  # the job, after the sleep
        assert '"violations":[' in out and "invalid-input" in out  # the rejected knowledge
        assert re.search(r"\D200\n", out)  # the saved schedule loaded again
        assert re.search(r"\D403\n", out)  # the refused update
        assert re.search(r"\D304\n", out)  # the snapshot with its own ETag
        assert '"state":"PAUSED"' in out and "sd:Service" in out
        problems = re.findall(r'problems/([a-z-]+)"', out)
        assert set(problems) <= {"invalid-input"}, problems
        assert (work / "holontology.ttl").stat().st_size > 10_000
        assert (work / "execution.json").stat().st_size > 1_000
    finally:
        srv.stop()
