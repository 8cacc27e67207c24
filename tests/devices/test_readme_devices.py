"""The README's "Connecting equipment" commands work as written: every `sh` block between
`<!-- devices` and `<!-- /devices -->` is run in one bash session against a test broker (its
URL in place of the README's `127.0.0.1:1883`), `lmas` being the checkout's."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from support.broker import Broker
from support.paths import ROOT

README_URL = "MQTT=mqtt://127.0.0.1:1883"


def device_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("<!-- devices") : text.index("<!-- /devices -->")]
    return re.findall(r"^```sh\n(.*?)^```", section, re.DOTALL | re.M)


def test_the_readme_runs_the_fleet_and_a_run_against_it(tmp_path: Path, broker: Broker):
    found = device_blocks()
    assert len(found) == 1 and README_URL in found[0]
    work = tmp_path / "work"
    work.mkdir()
    (work / "tests").symlink_to(ROOT / "tests")
    script = "set -euo pipefail\n" + found[0].replace(README_URL, f"MQTT={broker.url}")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    run = subprocess.run(
        ["bash", "-c", script], cwd=work, env=env, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr + run.stdout
    record = json.loads((work / "run-vda5050" / "execution.json").read_text(encoding="utf-8"))
    assert record["operations"] and all(o["end_s"] is not None for o in record["operations"])
    assert record["executed_completion_s"] >= record["planned_completion_s"]
