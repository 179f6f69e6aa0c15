"""The shipped sweep files are found from any directory (mjxswarm.files)."""
from __future__ import annotations

from pathlib import Path

import pytest

from mjxswarm import files, sweep
from mjxswarm.spec import SpecError

SWEEPS = Path(__file__).resolve().parent.parent / "sweeps"


def test_default_file_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = sweep.default_sweep_file()
    assert p.name == "paper.toml" and p.is_file()
    assert sweep.resolve_file("fig5_6_adaptive") == SWEEPS / "fig5_6_adaptive.toml"


def test_missing_default_file_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(files, "sweeps_dir", lambda: None)
    with pytest.raises(SpecError, match="pass a sweep file"):
        sweep.default_sweep_file()
