"""The curl examples of the README's service section work as written against a live server:
every `sh` block between `<!-- api` and `<!-- /api -->` is run, in order, in one bash session
with `LMAS` pointing at the server; what each subsection's blocks print is checked on its own
(the live control one starts a paced run and changes it while it runs)."""

from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess

import pytest

from support.paths import ROOT
from support.server import start_server

README = ROOT / "README.md"


#: printed before each subsection's blocks, so that their output can be told apart
MARK = "=== readme: "


def api_section() -> str:
    text = README.read_text(encoding="utf-8")
    return text[text.index("<!-- api") : text.index("<!-- /api -->")]


def blocks() -> list[tuple[str, str]]:
    """Every `sh` block of the section, with the `###` heading it is under."""
    found, heading = [], ""
    for m in re.finditer(r"^### ([^\n]+)$|^```sh\n(.*?)^```", api_section(), re.DOTALL | re.M):
        if m.group(1) is not None:
            heading = m.group(1)
        else:
            found.append((heading, m.group(2)))
    return found


def by_heading(out: str) -> dict[str, str]:
    """The output of a run of the blocks, split at the marks: heading -> what it printed."""
    parts: dict[str, str] = {}
    for chunk in out.split("\n" + MARK)[1:]:
        heading, _, printed = chunk.partition("\n")
        parts[heading] = parts.get(heading, "") + printed + "\n"
    return parts


@pytest.mark.skipif(shutil.which("curl") is None, reason="curl is not installed")
def test_curl_examples_of_the_readme(tmp_path):
    found = blocks()
    assert len(found) >= 8
    srv = start_server(tmp_path, plan_time_limit_s=5)
    work = tmp_path / "work"
    work.mkdir()
    (work / "examples").symlink_to(ROOT / "examples")
    try:
        script = "set -euo pipefail\n" + "\n".join(
            f"printf '\\n%s\\n' {shlex.quote(MARK + heading)}\n"
            + block.replace("LMAS=http://127.0.0.1:8000", f"LMAS={srv.url}")
            for heading, block in found
        )
        run = subprocess.run(
            ["bash", "-c", script], cwd=work, capture_output=True, text=True, timeout=300
        )
        out = run.stdout
        assert run.returncode == 0, run.stderr + out
        live_control(by_heading(out)["Live control: changing the plan while it runs"])
        assert '"examples":["pump-c1"]' in out
        assert "HTTP/1.1 202" in out and "location: /jobs/" in out.lower()
        assert '"status":"done"' in out  # the job, after the sleep
        assert '"violations":[' in out and "invalid-input" in out  # the rejected knowledge
        assert re.search(r"\D200\n", out)  # the saved schedule loaded again
        assert re.search(r"\D403\n", out)  # the refused update
        assert re.search(r"\D304\n", out)  # the snapshot with its own ETag
        assert '"state":"PAUSED"' in out and "sd:Service" in out
        problems = re.findall(r'problems/([a-z-]+)"', out)
        assert set(problems) == {"invalid-input", "illegal-transition"}, problems
        assert (work / "holontology.ttl").stat().st_size > 10_000
        assert (work / "execution.json").stat().st_size > 1_000
    finally:
        srv.stop()


def live_control(out: str) -> None:
    """What the live control blocks print: the order accepted during the run and planned
    into it (`auto`, the mode it chose), the run going on, the holon commands and the
    refused one, the cancel, the equipment changes recorded."""
    assert out.startswith('{"state":"running"'), out[:200]
    assert re.match(r"[^\n]*\D202\n", out), out[:300]  # the order, accepted at once
    job = re.search(r'\n(\w+) (\{"mode": "auto".*)\n', out)
    assert job and job[1] == "done", out
    assert json.loads(job[2])["chosen"] in ("insert", "replan")
    state = re.search(r'\{"state":"(\w+)","time_s":([\d.]+)', out[job.end() :])
    assert state and state[1] == "running" and float(state[2]) > 0  # not reset
    assert '"OrderHolon":{' in out
    assert '"id":"OH-ORDER_3-AH-2"' in out and '"state":"IN_REPLAN"' in out
    refused = re.search(r'(\{"type":[^{\n]*illegal-transition[^\n]*)\n409\n', out)
    assert refused and json.loads(refused[1])["state"] == "PLANNED", out
    assert '"order":"ORDER_3"' in out and '"removed":["AH-2"]' in out and "alice" in out
    assert len(re.findall(r"(?<!\d)202$", out, re.M)) == 3  # the order, the unit, the window
    changes = re.findall(r'"kind":"(added|maintenance)"', out)
    assert changes == ["added", "maintenance"] and "maintenance crew" in out
