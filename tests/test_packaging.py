"""The wheel: it carries the knowledge files (OWL, SHACL, SPARQL, catalog), the example
case and the VDA 5050 schemas inside the package, installs the web layer as `lmas_api` (not
the global name `api`) and the fleet simulator as `lmas_fleet`, and an installed copy finds
all of it without the source checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from support.paths import ROOT


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
    )
    return next(out.glob("lmas_kg-*.whl"))


def test_wheel_ships_ontology_shapes_queries_and_examples(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for expected in (
        "lmas_kg/_knowledge/holontology/holontology.ttl",
        "lmas_kg/_knowledge/holontology/catalog-v001.xml",
        "lmas_kg/_knowledge/queries/planning/planned_stations.rq",
        "lmas_kg/_knowledge/examples/pump-c1/shop_floor.json",
        "lmas_kg/_knowledge/examples/pump-c1/customer_order.json",
        "lmas_kg/reporting/floor.js",  # the shop-floor map's script (GET /floor.js, floor.html)
        "lmas_kg/devices/vda5050/schemas/order.schema.json",  # VDA 5050's official schemas
        "lmas_kg/devices/vda5050/schemas/state.schema.json",
        "lmas_kg/devices/vda5050/schemas/LICENSE.txt",
        "lmas_fleet/vehicle.py",  # the fleet simulator, beside the master code
    ):
        assert expected in names, expected
    assert any(n.startswith("lmas_kg/_knowledge/shapes/") and n.endswith(".ttl") for n in names)
    assert any(n.startswith("lmas_kg/_knowledge/queries/competency/") for n in names)


def test_wheel_installs_the_web_layer_as_lmas_api_not_api(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    tops = {n.split("/", 1)[0] for n in names if "/" in n and ".dist-info" not in n}
    assert tops == {"lmas_kg", "lmas_api", "lmas_fleet"}
    assert "lmas_api/main.py" in names
    assert "lmas_api/static/app.js" in names and "lmas_api/templates/index.html" in names


def test_an_installed_copy_finds_its_examples_and_knowledge(wheel: Path, tmp_path: Path) -> None:
    target = tmp_path / "site"
    pip_install = [sys.executable, "-m", "pip", "install", "--no-deps", "-q"]
    subprocess.run(
        [*pip_install, "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    probe = f"""
import importlib.util, sys
sys.path.insert(0, {str(target)!r})
import lmas_kg, lmas_api.main
from lmas_kg.knowledge.resources import knowledge_dir
from lmas_kg.service.config import ServiceConfig
from lmas_kg.devices.vda5050.schema import SCHEMA_DIR, validate
assert SCHEMA_DIR.is_relative_to({str(target)!r}) and validate("state", {{}}), SCHEMA_DIR
assert lmas_kg.__file__.startswith({str(target)!r}), lmas_kg.__file__
assert lmas_api.main.__file__.startswith({str(target)!r}), lmas_api.main.__file__
examples = ServiceConfig().examples_dir
print(examples)
print(sorted(p.name for p in examples.iterdir()))
print(knowledge_dir("queries"))
"""
    result = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
    )
    assert result.returncode == 0, result.stderr
    examples, names, queries = result.stdout.splitlines()
    assert examples.startswith(str(target)) and "pump-c1" in names
    assert queries.startswith(str(target))
