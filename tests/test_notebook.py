"""notebooks/paper_figures.ipynb, executed as a researcher would open it with no results yet:
it must run the sweep itself (quick mode: 3 runs x 10 s), draw every figure pair and print
the paper's claims beside checks computed from the runs it wrote."""
from __future__ import annotations

import os
import re
from pathlib import Path

import nbformat
import pandas as pd
from nbclient import NotebookClient

from mjxswarm import presets

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "paper_figures.ipynb"
CHECK = re.compile(r"ours: N/T\((\d[a-f])\) >?> N/T\((\d[a-f])\): Δ (\S+) \[(\S+), (\S+)\], p = (\S+): "
                   r"(holds|fails|reversed) \(original: (holds|fails|reversed|n/a)\)")


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def test_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


def test_notebook_runs_sweep_and_draws_every_figure(tmp_path, monkeypatch):
    results = tmp_path / "paper"
    monkeypatch.setenv("MJXSWARM_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MJXSWARM_RESULTS", str(results))
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("MJXSWARM_TEST_XLA_FLAGS", ""))  # conftest.py
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()

    assert not [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
                if o.output_type == "error"]
    runs = pd.read_parquet(results / "runs.parquet")        # the sweep it ran
    assert len(runs) == len(presets.NAMES) * 3
    means = runs.groupby("label")["tasks_per_min"].mean()   # labels "3a" ... "9d"
    checked = 0
    for figure in presets.FIGURES:
        cell, = [c for c in nb.cells if c.source == f'show("{figure}")']
        assert any("image/png" in o.get("data", {}) for o in cell.outputs), figure
        text = _text(cell)
        assert text.count("Paper: ") >= 2 and "ours: " in text and "not checkable" not in text
        # claims are tested on these runs: the difference is the runs' means', inside its
        # interval, and the verdict follows the sign of a significant difference
        for a, b, diff, lo, hi, p, verdict, theirs in CHECK.findall(text):
            assert abs(float(diff) - (means[a] - means[b])) <= 5e-3 * max(1, abs(means[a])), (a, b, diff)
            assert float(lo) <= float(diff) <= float(hi)
            if verdict == "holds":
                assert float(p) < 0.05 and float(diff) > 0
            checked += 1
    assert checked >= 10
    counts = _text(nb.cells[-1])
    assert re.search(r"\d+ of \d+ claims hold on these runs; \d+ of \d+ on the original's", counts)


CUSTOM = NOTEBOOK.parent / "custom_strategy.ipynb"


def test_custom_strategy_notebook_writes_a_strategy_and_tunes_it(monkeypatch):
    """notebooks/custom_strategy.ipynb (quick mode: 3 robots, 20 s): a response rule of its
    own in Config, tuned by mjxswarm.pso.minimize over evaluate_fn, compared with 3a, with
    tasks done in the comparison (at 6 s no task could finish: S3 alone lasts 7.7 s)."""
    nb = nbformat.read(CUSTOM, as_version=4)
    assert all(not c.outputs for c in nb.cells if c.cell_type == "code")
    monkeypatch.setenv("MJXSWARM_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("MJXSWARM_TEST_XLA_FLAGS", ""))  # conftest.py
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(CUSTOM.parent)}}).execute()
    assert not [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
                if o.output_type == "error"]
    text = "".join(_text(c) for c in nb.cells if c.cell_type == "code")
    found = re.search(r"best: theta = (\S+) px, slope k = (\S+);", text)
    assert found, text
    theta, slope = float(found.group(1)), float(found.group(2))
    assert 3.0 <= theta <= 20.0 and 0.5 <= slope <= 20.0          # inside the search box
    assert "paired difference" in text and "n = 4" in text
    rates = [float(x) for x in re.findall(r"N/T +(\S+) ± ", text)]
    assert len(rates) == 2 and max(rates) > 0, text
