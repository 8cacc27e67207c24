"""The wheel carries the knowledge files (OWL, SHACL, SPARQL, catalog) inside the package."""

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_ships_ontology_shapes_and_queries(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
    )
    wheel = next(tmp_path.glob("lmas_kg-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for expected in (
        "lmas_kg/_knowledge/holontology/holontology.ttl",
        "lmas_kg/_knowledge/holontology/catalog-v001.xml",
        "lmas_kg/_knowledge/queries/planning/planned_stations.rq",
    ):
        assert expected in names, expected
    assert any(n.startswith("lmas_kg/_knowledge/shapes/") and n.endswith(".ttl") for n in names)
    assert any(n.startswith("lmas_kg/_knowledge/queries/competency/") for n in names)
