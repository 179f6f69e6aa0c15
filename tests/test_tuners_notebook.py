"""notebooks/pso_tuning.ipynb executed as a researcher opens it without results: it runs a
smoke-sized Pareto tuning itself (quick mode), redraws the convergence, shows the front
beside the paper's settings and plots the shipped tuner comparison."""
import os
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "pso_tuning.ipynb"


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def _has_png(cell) -> bool:
    return any("image/png" in o.get("data", {}) for o in cell.outputs)


def test_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


def test_notebook_tunes_and_draws_convergence_front_and_tuners(tmp_path, monkeypatch):
    out = tmp_path / "pso_public"
    monkeypatch.setenv("MJXSWARM_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MJXSWARM_PSO_DIR", str(out))
    monkeypatch.delenv("MJXSWARM_BENCH_DIR", raising=False)   # the shipped table
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("MJXSWARM_TEST_XLA_FLAGS", ""))  # conftest.py
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    assert not [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
                if o.output_type == "error"]
    assert (out / "best.json").is_file() and (out / "front.parquet").is_file()
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert "pareto run of public, 3 particles x 3 iterations" in _text(code[0])
    assert _has_png(code[1]) and (out / "notebook_convergence.png").stat().st_size > 0
    assert _has_png(code[2]) and "minus paper's best fig9" in _text(code[2])
    assert "paper fig9a" in _text(code[2])
    assert _has_png(code[3]) and "| mjxswarm |" in _text(code[3])
