"""The wheel ships every subpackage and the MJCF models (models/ -> mjxswarm.models)."""
from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _declared():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_pyproject_lists_every_subpackage_and_the_models():
    cfg = _declared()
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "mjxswarm").rglob("__init__.py")
             if "__pycache__" not in p.parts}
    declared = set(cfg["packages"])
    assert found <= declared, f"add to [tool.setuptools] packages: {sorted(found - declared)}"
    assert cfg["package-dir"]["mjxswarm.models"] == "models"
    assert "*.xml" in cfg["package-data"]["mjxswarm.models"]
    assert {"arena.xml", "epuck.xml", "event.xml"} <= {p.name for p in (ROOT / "models").glob("*.xml")}


def test_models_are_importable_as_package_data():
    from importlib import resources
    names = {p.name for p in resources.files("mjxswarm.models").iterdir()}
    assert {"arena.xml", "epuck.xml", "event.xml"} <= names


@pytest.mark.slow
def test_wheel_contains_models(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
                   check=True)
    wheel = next(tmp_path.glob("mjxswarm-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("arena.xml", "epuck.xml", "event.xml", "__init__.py"):
        assert f"mjxswarm/models/{f}" in names
    assert "mjxswarm/physics/mjx.py" in names and "mjxswarm/render.py" in names
    for f in ("paper.toml", "fig3_4_fixed.toml", "pso_public.toml", "pso_private_adaptive.toml"):
        assert f"mjxswarm/sweeps/{f}" in names
