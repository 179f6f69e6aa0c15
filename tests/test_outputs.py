"""Honest outputs (issue 13): intervals that hold their coverage at small n, NaN (with a
warning) where there are too few runs, no global side effects on import, provenance in
the manifest, figures that say what they show, progress and the HTML report."""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjxswarm import tables

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
ENV["XLA_FLAGS"] = os.environ.get("MJXSWARM_TEST_XLA_FLAGS", "")   # the session's only (conftest.py)


# ---- 2. intervals -------------------------------------------------------------------

def _coverage(draw, n: int, reps: int, true_mean: float, **kw) -> float:
    """Share of `reps` synthetic groups of n values whose summarised 95 % interval holds
    the true mean (groups through tables.summarise, as the sweep summary computes them)."""
    rng = np.random.default_rng(12345)
    x = draw(rng, (reps, n))
    df = pd.DataFrame({"g": np.repeat(np.arange(reps), n), "m": x.ravel()})
    s = tables.summarise(df, "g", ["m"], **kw)
    return float(np.mean((s["m_ci_low"] <= true_mean) & (true_mean <= s["m_ci_high"])))


@pytest.mark.parametrize("n", [3, 4, 8])
def test_interval_coverage_holds_at_small_n_on_normal_data(n):
    """2000 groups of n normal values: the default interval covers the mean 95 % of the
    time (the percentile bootstrap covered 84 % at n = 4)."""
    cov = _coverage(lambda r, s: r.normal(3.0, 2.0, s), n, 2000, 3.0)
    assert 0.935 <= cov <= 0.965, cov


def test_interval_coverage_on_skewed_counts():
    """Poisson counts at n = 10 (like tasks per run): still close to 95 %."""
    cov = _coverage(lambda r, s: r.poisson(4.0, s).astype(float), 10, 2000, 4.0)
    assert 0.925 <= cov <= 0.97, cov


def test_bca_interval_is_available_and_seeded():
    x = np.random.default_rng(0).normal(0, 1, 40)
    a = tables.bootstrap_ci(x, n_boot=2000, seed=3)
    assert a == tables.bootstrap_ci(x, n_boot=2000, seed=3)
    lo, hi = tables.t_ci(x)
    assert abs(a[0] - lo) < 0.1 and abs(a[1] - hi) < 0.1       # both near mean ± 0.32
    df = pd.DataFrame({"g": ["a"] * 40, "m": x})
    s = tables.summarise(df, "g", ["m"], method="bca", n_boot=2000, seed=3)
    assert (s["m_ci_low"].iloc[0], s["m_ci_high"].iloc[0]) == pytest.approx(a)
    with pytest.raises(ValueError, match="method"):
        tables.summarise(df, "g", ["m"], method="percentile")


def test_too_few_runs_give_nan_with_a_warning_never_zero_width():
    """`--runs 1` reported std 0.0 and a zero-width 95 % CI: now NaN, and a warning says why."""
    df = pd.DataFrame({"g": ["x"] * 4 + ["y"] * 2 + ["z"], "m": [1., 2, 3, 4, 10, 12, 5]})
    with pytest.warns(tables.SmallSampleWarning, match=r"at least 3 runs.*y \(2 runs\).*z \(1 run\)"):
        s = tables.summarise(df, "g", ["m"]).set_index("g")
    assert math.isnan(s.loc["z", "m_std"]) and math.isnan(s.loc["z", "m_sem"])
    assert s.loc["z", "m_mean"] == 5.0 and s.loc["y", "m_std"] == pytest.approx(math.sqrt(2))
    for g in ("y", "z"):
        assert math.isnan(s.loc[g, "m_ci_low"]) and math.isnan(s.loc[g, "m_ci_high"])
    assert s.loc["x", "m_ci_low"] < 2.5 < s.loc["x", "m_ci_high"]
    text = tables.format_table(s.reset_index(), ["m"])
    assert "5.000 ± n/a [n/a]" in text and "11.000 ± 1.414 [n/a]" in text
    with pytest.warns(tables.SmallSampleWarning):
        assert all(map(math.isnan, tables.mean_ci([1.0])))
    with pytest.warns(tables.SmallSampleWarning):
        assert all(map(math.isnan, tables.bootstrap_ci([1.0, 2.0])))
    with warnings.catch_warnings():
        warnings.simplefilter("error")                          # enough runs: no warning
        tables.summarise(df[df.g == "x"], "g", ["m"])


# ---- 5. no global side effects on import; typed package; the notebook extra -----------

_IMPORT_ALL = """
import importlib, os, pkgutil, sys
import matplotlib
import mjxswarm
for m in pkgutil.walk_packages(mjxswarm.__path__, "mjxswarm."):
    if not m.name.endswith("__main__"):
        importlib.import_module(m.name)
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules,
      os.environ.get("MUJOCO_GL"), os.environ.get("PYOPENGL_PLATFORM"))
"""


def test_importing_every_module_keeps_the_backend_and_the_environment():
    """`import mjxswarm.plots` called matplotlib.use("Agg"), which switched a notebook's
    backend; importing mjxswarm.render set MUJOCO_GL. Now importing any module changes
    neither (figures are Figure objects; the GL default is chosen when mujoco is loaded)."""
    env = {k: v for k, v in ENV.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    env["MPLBACKEND"] = "svg"
    out = subprocess.run([sys.executable, "-c", _IMPORT_ALL], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["svg", "False", "None", "None"], out.stdout


def test_figures_are_drawn_without_pyplot():
    import matplotlib.figure

    from mjxswarm import plots
    s = pd.DataFrame({"label": ["a", "b"], "runs": [4, 4], "m_mean": [1.0, 2.0], "m_std": [0.1, 0.2]})
    fig = plots.bar_figure(s, ["m"])
    assert isinstance(fig, matplotlib.figure.Figure)
    assert plots.figure_png(fig)[:4] == b"\x89PNG"


def test_py_typed_is_shipped():
    """pyproject names py.typed as package data: the file must exist to be shipped."""
    import tomllib
    from importlib import resources
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in cfg["tool"]["setuptools"]["package-data"]["mjxswarm"]
    assert resources.files("mjxswarm").joinpath("py.typed").is_file()


def test_notebook_extra_has_ipywidgets():
    import tomllib
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert any(d.startswith("ipywidgets") for d in extras["notebook"])
    assert any(d.startswith("scipy") for d in
               tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"])


# the user-facing API: what a researcher calls (the kernels inside sim are internal)
PUBLIC = ("mjxswarm.sim", "mjxswarm.sweep", "mjxswarm.tables", "mjxswarm.plots", "mjxswarm.io",
          "mjxswarm.presets", "mjxswarm.metrics", "mjxswarm.render", "mjxswarm.spec",
          "mjxswarm.compare", "mjxswarm.results", "mjxswarm.pso.tune",
          "mjxswarm.pso.tunespec", "mjxswarm.pso.minimize", "mjxswarm.pso.plots")
# the internal modules a user extending mjxswarm reads and calls (docs/extending.md)
INTERNAL = ("mjxswarm.camera", "mjxswarm.bitmask", "mjxswarm.ir", "mjxswarm.sensing",
            "mjxswarm.controller", "mjxswarm.comms", "mjxswarm.policy", "mjxswarm.events",
            "mjxswarm.numerics", "mjxswarm.execution", "mjxswarm.budget", "mjxswarm.files",
            "mjxswarm.geometry", "mjxswarm.config", "mjxswarm.physics", "mjxswarm.physics.planar",
            "mjxswarm.physics.mjx", "mjxswarm.physics.kinematics", "mjxswarm.camera_kernel",
            "mjxswarm.sweep.schema", "mjxswarm.sweep.plan", "mjxswarm.sweep.run",
            "mjxswarm.neighbours", "mjxswarm.pso.surrogate")


@pytest.mark.parametrize("module", PUBLIC + INTERNAL)
def test_public_functions_are_annotated(module):
    import importlib
    import inspect
    mod = importlib.import_module(module)
    names = getattr(mod, "__all__", None) or [n for n in vars(mod) if not n.startswith("_")]
    bad = []
    for n in names:
        obj = getattr(mod, n, None)
        fns = [(n, obj)] if inspect.isfunction(obj) and obj.__module__ == module else []
        if inspect.isclass(obj) and obj.__module__ == module:
            fns += [(f"{n}.{k}", v) for k, v in vars(obj).items()
                    if inspect.isfunction(v) and not k.startswith("_")]
        for name, fn in fns:
            sig = inspect.signature(fn)
            missing = [p for p, v in sig.parameters.items()
                       if v.annotation is inspect.Parameter.empty and p not in ("self", "cls")]
            if missing or sig.return_annotation is inspect.Signature.empty:
                bad.append(f"{name}({', '.join(missing)})"
                           + (" -> ?" if sig.return_annotation is inspect.Signature.empty else ""))
    assert not bad, f"{module}: annotate {bad}"


_KERNEL_CELLS = [
    "%matplotlib inline\nimport sys, warnings\nimport matplotlib\nBEFORE = matplotlib.get_backend()\n"
    "sys.modules['ipywidgets'] = None   # a notebook without the [notebook] extra",
    "import mjxswarm, mjxswarm.plots, mjxswarm.pso.plots, mjxswarm.render, mjxswarm.sweep\n"
    "print('backend', BEFORE == matplotlib.get_backend(), 'pyplot' in str(sys.modules.get('matplotlib.pyplot')))",
    "import matplotlib.pyplot as plt\nplt.plot([0, 1], [0, 1])\nplt.show()",
    "from pathlib import Path\nimport tempfile\n"
    # the provenance sweep's config and batch (SWEEP below: 2 settings x 3 runs), so that its
    # command line loads this program from the session's compilation cache (conftest.py)
    "sw = mjxswarm.sweep.loads('name = \"k\"\\nruns = 3\\n[config]\\nhorizon_s = 2\\nn_robots = 2\\n"
    "n_events = 3\\n[[settings]]\\nlabel = \"a\"\\n[[settings]]\\nlabel = \"b\"\\ntheta = 8\\n')\n"
    "m = mjxswarm.sweep.run(sw, tempfile.mkdtemp())\nprint('ran', m['sweep']['runs'])",
]


def test_in_a_notebook_plots_show_and_progress_needs_no_ipywidgets():
    """In a Jupyter kernel with the inline backend and no ipywidgets: importing our modules
    keeps the backend (the user's plt.show() draws), and a sweep's progress bar is a text
    bar, not tqdm.auto's "IProgress not found" warning."""
    import nbformat
    from nbclient import NotebookClient
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in _KERNEL_CELLS])
    NotebookClient(nb, timeout=300, kernel_name="python3").execute()
    outs = [o for c in nb.cells for o in c.outputs]
    assert not [o for o in outs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outs if o.output_type == "stream")
    assert "backend True" in text and "ran 3" in text
    assert any("image/png" in o.get("data", {}) for o in nb.cells[2].outputs)  # plt.show() drew
    assert "IProgress" not in text and "ipywidgets" not in text, text


# ---- 4. provenance: manifest and Parquet metadata --------------------------------------

SWEEP = """\
name = "prov"
description = "provenance test sweep"
runs = 3
seed = 4

[config]
horizon_s = 2
n_events = 3
n_robots = 2

[[settings]]
label = "a"
caption = "theta 5"
theta = 5

[[settings]]
label = "b"
caption = "theta 8"
theta = 8
"""

PSO = """
name = "tprov"
strategy = "private_fixed"

[base]
preset = "fig3e"

[config]
horizon_s = 2.0
n_events = 3
n_robots = 2

[search.theta]
lower = 3.0
upper = 10.0

[pso]
particles = 2
iterations = 2
runs = 2
final_runs = 3
final_candidates = 1
seed = 1
"""


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """The provenance sweep run by its command line (as a user would)."""
    d = tmp_path_factory.mktemp("prov")
    (d / "prov.toml").write_text(SWEEP)
    out = subprocess.run([sys.executable, "-m", "mjxswarm.sweep", str(d / "prov.toml"), "--out",
                          str(d / "out"), "--format", "png,pdf,svg", "--runs", "3"], env=ENV,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return d / "out" / "prov", out


@pytest.fixture(scope="module")
def pso_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("tprov")
    (d / "tprov.toml").write_text(PSO)
    out = subprocess.run([sys.executable, "-m", "mjxswarm.pso", str(d / "tprov.toml"), "--out",
                          str(d / "out"), "--no-gif"], env=ENV, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    return d / "out" / "tprov", out


def test_sweep_manifest_has_schema_command_dependencies_and_device(sweep_dir):
    from importlib import metadata
    folder, _ = sweep_dir
    man = json.loads((folder / "manifest.json").read_text())
    assert man["schema_version"] == 1 and man["kind"] == "sweep"
    argv = man["command"]["argv"]
    assert argv[1:3] == ["-m", "mjxswarm.sweep"] and argv[-2:] == ["--runs", "3"]
    deps = man["dependencies"]
    for name in ("jax", "jaxlib", "numpy", "pandas", "pyarrow", "matplotlib", "scipy", "tqdm",
                 "mujoco", "mujoco-mjx"):
        assert deps[name] == metadata.version(name), name
    assert man["device_kind"] and man["devices"]
    assert man["input"]["config"]["horizon_s"] == 2.0
    assert man["input"]["config_changed"] == {"horizon_s": 2.0, "n_events": 3, "n_robots": 2}
    assert "t-interval" in man["statistics"]["interval"]


def test_runs_parquet_carries_config_and_schema_version(sweep_dir):
    """The horizon was not in runs.parquet: now the whole Config, the fields that differ
    from the defaults and the varying parameters are in its metadata."""
    from mjxswarm import io as mio
    folder, _ = sweep_dir
    meta = mio.read_parquet_metadata(folder / "runs.parquet")
    assert meta["schema_version"] == 1 and meta["kind"] == "sweep"
    assert meta["config"]["horizon_s"] == 2.0 and meta["config_changed"]["n_robots"] == 2
    assert meta["varying_params"] == ["theta"] and meta["runs"] == 3 and meta["seed"] == 4


def test_pso_manifest_has_the_sweeps_shape(sweep_dir, pso_dir):
    a = json.loads((sweep_dir[0] / "manifest.json").read_text())
    b = json.loads((pso_dir[0] / "manifest.json").read_text())
    assert b["kind"] == "pso" and b["schema_version"] == a["schema_version"]
    shared = {"schema_version", "kind", "command", "dependencies", "device_kind", "devices",
              "git_revision", "version", "input", "statistics", "execution", "timing", "files"}
    assert shared <= set(a) and shared <= set(b)
    assert set(a["input"]) & set(b["input"]) >= {"name", "file", "text", "runs", "seed",
                                                   "config", "config_changed", "fingerprint"}
    assert b["command"]["argv"][1:3] == ["-m", "mjxswarm.pso"]
    from mjxswarm import io as mio
    meta = mio.read_parquet_metadata(pso_dir[0] / "final.parquet")
    assert meta["kind"] == "pso" and meta["config"]["horizon_s"] == 2.0 and meta["runs"] == 3


def test_results_load_returns_runs_summary_manifest_and_config(sweep_dir, pso_dir):
    from mjxswarm import results
    r = results.load(sweep_dir[0])
    assert r.kind == "sweep" and len(r.runs) == 6 and list(r.summary.label) == ["a", "b"]
    assert r.config.horizon_s == 2.0 and r.config.n_robots == 2
    assert r.manifest["input"]["name"] == "prov" and "tasks_per_min" in r.metrics
    p = results.load(pso_dir[0])
    assert p.kind == "pso" and p.config.horizon_s == 2.0 and p.best["name"] == "tprov"
    assert set(p.summary.label) == set(p.runs.label) and len(p.history)
    with pytest.raises(FileNotFoundError, match="neither"):
        results.load(sweep_dir[0] / "chunks")


# ---- 1. figures -------------------------------------------------------------------------

def _texts(fig) -> str:
    import matplotlib.text
    return "\n".join(t.get_text() for t in fig.findobj(matplotlib.text.Text))


def _summary(labels, runs, groups=None):
    rng = np.random.default_rng(0)
    d = {"label": labels, "runs": runs}
    if groups:
        d["group"] = groups
    for m in ("tasks_per_min", "one_minus_d_per_n"):
        d[f"{m}_mean"] = rng.uniform(5, 10, len(labels))
        d[f"{m}_std"] = np.where(np.asarray(runs) > 1, 1.0, np.nan)
    return pd.DataFrame(d)


def test_sweep_figure_says_what_it_shows(sweep_dir):
    """The title came from fixed file text ("40 runs x 180 s" after --runs 10): now the
    subtitle is built from the data, every panel has axis labels with units, the figure
    says what bars and error bars are with n, and the settings' captions are under it."""
    from mjxswarm import plots, sweep
    folder, _ = sweep_dir
    s = sweep.loads(SWEEP)
    summary = pd.read_csv(folder / "summary.csv")
    fig = sweep.figure(s, summary)
    text = _texts(fig)
    assert "3 runs per setting × 2 s, planar backend" in text
    assert "bars: mean; error bars: SD among runs (n = 3 runs per setting)" in text
    assert "a: theta 5" in text and "b: theta 8" in text
    for ax in fig.axes:
        assert "[" in ax.get_ylabel() and ax.get_xlabel() == "setting"
    one = plots.bar_figure(_summary(["a", "b"], [1, 1]), ["tasks_per_min"])
    assert "no error bars" in _texts(one)


def test_sweep_writes_pdf_and_svg_beside_png(sweep_dir):
    folder, out = sweep_dir                                 # run with --format png,pdf,svg
    assert (folder / "figure.png").read_bytes()[:4] == b"\x89PNG"
    assert (folder / "figure.pdf").read_bytes()[:5] == b"%PDF-"
    svg = (folder / "figure.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "3 runs per setting" in svg   # text stays text
    m = json.loads((folder / "manifest.json").read_text())
    assert m["files"]["figure_pdf"].endswith("figure.pdf") and "figure.svg" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "mjxswarm.sweep", "x.toml", "--format", "gif"],
                         env=ENV, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--format 'gif'" in bad.stderr


def test_legend_is_outside_every_panel():
    """The group legend sat over bars 3a/3b: now it is above the panels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from mjxswarm import plots
    labels = [f"{f}{c}" for f in "3579" for c in "abcd"][:14]
    groups = [f"figs. {l[0]}" for l in labels]
    fig = plots.bar_figure(_summary(labels, [5] * 14, groups), ["tasks_per_min", "one_minus_d_per_n"],
                           group="group", title="t", subtitle="s")
    FigureCanvasAgg(fig).draw()
    r = fig.canvas.get_renderer()
    legend = fig.legends[0].get_window_extent(r)
    for ax in fig.axes:
        assert not legend.overlaps(ax.get_window_extent(r))


def test_two_axis_grid_is_a_heatmap_with_annotated_cells():
    from matplotlib.image import AxesImage

    from mjxswarm import sweep
    g = sweep.loads('name = "g"\nruns = 2\n[grid]\ntheta = [3, 5, 8]\nsteepness = [10, inf]\n')
    rows = []
    for i, (t, n) in enumerate([(t, n) for t in (3, 5, 8) for n in (10, math.inf)]):
        rows.append({"setting": i, "label": g.labels[i], "theta": t, "steepness": n, "runs": 2,
                     "tasks_per_min_mean": i, "tasks_per_min_std": 0.5,
                     "one_minus_d_per_n_mean": 0.1 * i, "one_minus_d_per_n_std": 0.01})
    fig = sweep.figure(g, pd.DataFrame(rows))
    images = [a for a in fig.axes if any(isinstance(c, AxesImage) for c in a.get_children())]
    assert len(images) == 2                                   # one heatmap per metric
    text = _texts(fig)
    assert "5.00 ± 0.50" in text and "∞" in text and "θ, threshold [px]" in text


def test_pso_figures_have_integer_ticks_and_labels_that_do_not_overlap():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from mjxswarm.pso import plots as pplots
    stats = lambda m: {"mean": m, "std": 0.1, "sem": 0.05, "ci_low": m - 0.1, "ci_high": m + 0.1}
    entry = lambda label, m: {"label": label, "runs": 6, "score": stats(m),
                              "metrics": {"tasks_per_min": stats(10 + m),
                                          "one_minus_d_per_n": stats(0.5)}}
    best = {"name": "t", "mode": "pareto", "chosen": entry("front0", 1.5),
            "paper_best": entry("fig9a", 1.2), "start": entry("preset:fig9a", 1.0),
            "objective": {"weights": {"tasks_per_min": 1, "one_minus_d_per_n": 1},
                          "scales": {"tasks_per_min": 10, "one_minus_d_per_n": 1}},
            "budget": {"particles": 3, "iterations": 3, "runs_per_evaluation": 2,
                       "episode_s": 10.0, "final_runs": 6}}
    conv = pd.DataFrame({"iteration": [0, 1, 2], "best_score": [1.0, 1.2, 1.4],
                         "swarm_median_score": [0.8, 0.9, 1.0]})
    fig = pplots.convergence_figure(conv, best)
    FigureCanvasAgg(fig).draw()
    ticks = [t for t in fig.axes[0].get_xticks() if -0.5 <= t <= 2.5]
    assert ticks == [0, 1, 2]
    assert "final re-evaluation: 6 runs" in _texts(fig)
    # four paper settings almost on top of each other: their labels must not overlap
    pts = [(10.0, 0.50), (10.02, 0.501), (10.01, 0.499), (10.03, 0.5)]
    summary = pd.DataFrame({"label": [f"fig9{c}" for c in "abcd"], "kind": "paper",
                            "tasks_per_min_mean": [p[0] for p in pts],
                            "one_minus_d_per_n_mean": [p[1] for p in pts]})
    history = pd.DataFrame({"tasks_per_min": [9.0, 11.0], "one_minus_d_per_n": [0.4, 0.6]})
    fig = pplots.front_figure(history, pd.DataFrame(), summary, best)
    FigureCanvasAgg(fig).draw()
    r = fig.canvas.get_renderer()
    boxes = [a.get_window_extent(r) for a in fig.axes[0].texts if a.get_text().startswith("fig9")]
    assert len(boxes) == 4
    assert not any(boxes[i].overlaps(boxes[j]) for i in range(4) for j in range(i + 1, 4))
    legend = fig.axes[0].get_legend().get_window_extent(r)
    assert not legend.overlaps(fig.axes[0].get_window_extent(r))


# ---- 6. progress --------------------------------------------------------------------------

def test_sweep_says_what_it_is_doing(sweep_dir):
    _, out = sweep_dir
    said = out.stdout + out.stderr
    for step in ("sweep prov: 2 settings x 3 runs", "compiling the simulator for chunks of",
                 "compiled in", "arena-steps/s"):
        assert step in said, step


def test_pso_says_plan_compile_iterations_and_final_reevaluation(pso_dir):
    """The PSO printed no plan or compile step and its final re-evaluation ran silently."""
    _, out = pso_dir
    err = out.stderr
    assert "pso tprov (weighted): 2 particles, 4 evaluations x 2 runs x 2 s" in err
    assert "final re-evaluation of 3 runs each of the candidates, the start and 6 paper" in err
    assert "compiling the simulator" in err and "compiled in" in err
    assert "arena-steps/s" in err and "final re-evaluation" in err
    assert "24/24 [" in err          # (1 candidate + the start + fig3a..3f) x 3 runs


@pytest.mark.slow
def test_demo_prints_compile_and_progress():
    out = subprocess.run([sys.executable, "-m", "mjxswarm", "--runs", "1", "--seconds", "0.64"],
                         env=ENV, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    said = out.stdout + out.stderr
    assert "compiling the simulator" in said and "compiled in" in said
    assert "18/18" in said and "arena-steps/s" in said


# ---- 7. compare, report -------------------------------------------------------------------

# B: the interval camera in a smaller arena (at 2 robots and 2 s the camera alone changes
# no metric, which the zero-difference note would report)
INTERVAL_SWEEP = SWEEP.replace("n_robots = 2", "n_robots = 2\ncamera = \"interval\"\narena_size = 1.0")

def test_compare_two_folders_prints_paired_differences_and_writes_a_figure(sweep_dir, tmp_path,
                                                                          capsys):
    from mjxswarm import compare, results, sweep
    a = sweep_dir[0]
    sweep.run(sweep.loads(INTERVAL_SWEEP), tmp_path / "b", quiet=True)
    b = tmp_path / "b" / "prov"
    assert compare.main([str(a), str(b), "-o", str(tmp_path / "cmp.svg")]) == 0
    out = capsys.readouterr().out
    assert "Config: arena_size: 1.6 in A, 1.0 in B; camera: 'occlusion' in A, 'interval' in B" in out
    ra, rb = results.load(a), results.load(b)
    t = compare.paired(ra.runs, rb.runs, ["tasks_per_min"])
    d = (rb.runs.tasks_per_min - ra.runs.tasks_per_min).to_numpy()[:3]   # setting a, runs 0-2
    row = t.set_index("label").loc["a"]
    t2 = compare.paired(ra.runs, rb.runs, ["one_minus_d_per_n"]).set_index("label").loc["a"]
    assert t2["diff"] != 0 and t2["sd"] > 0           # the two folders differ
    assert row["pairs"] == 3 and row["diff"] == pytest.approx(d.mean())
    lo, hi = tables.t_ci(d)
    assert (row["ci_low"], row["ci_high"]) == pytest.approx((lo, hi), nan_ok=True)
    svg = (tmp_path / "cmp.svg").read_text()
    assert "paired difference B − A" in svg and "t-interval" in svg
    # a folder against itself: differences are zero, intervals [0, 0]
    same = compare.paired(ra.runs, ra.runs, ["tasks_per_min"])
    assert (same["diff"] == 0).all() and (same["ci_low"] == 0).all()
    assert "note: A and B are the same folder" not in out and "exactly zero" not in out
    assert compare.main([str(a), str(a), "-o", str(tmp_path / "self.svg")]) == 0
    assert "note: A and B are the same folder" in capsys.readouterr().out
    import shutil
    shutil.copytree(a, tmp_path / "copy")          # same values in another folder
    assert compare.main([str(a), str(tmp_path / "copy"), "-o", str(tmp_path / "copy.svg")]) == 0
    assert "the differences below are exactly zero" in capsys.readouterr().out
    assert compare.main([str(a), str(tmp_path / "nowhere")]) == 2


def _chromium() -> str | None:
    import shutil
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if shutil.which(name):
            return shutil.which(name)
    return None


def _headless(browser: str, url: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                           "--disable-dev-shm-usage", "--no-first-run", "--user-data-dir="
                           + str(Path(url[7:]).parent / ".chromium"), *extra, url],
                          capture_output=True, text=True, timeout=120)


def test_report_html_is_offline_and_complete(sweep_dir, pso_dir):
    for folder in (sweep_dir[0], pso_dir[0]):
        page = (folder / "report.html").read_text()
        assert "http://" not in page and "https://" not in page        # nothing to fetch
        assert page.count("src='data:image/png;base64,") >= 1
        assert "manifest.json" in page and "t-interval" in page
    assert "data:image/gif;base64," in (sweep_dir[0] / "report.html").read_text()  # episode
    assert "data:image/gif" not in (pso_dir[0] / "report.html").read_text()      # --no-gif
    page = (sweep_dir[0] / "report.html").read_text()
    assert "provenance test sweep" in page and "theta" in page
    assert "chosen setting" in (pso_dir[0] / "report.html").read_text().lower()


def test_report_renders_in_a_headless_browser(sweep_dir):
    """Chromium (the system package) opens report.html from disk with no network: the
    DOM holds the summary table, the figure and the episode decode (pixels on screen)."""
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium/chrome on PATH (Debian: apt-get install -y chromium); "
                    "report.html is checked for offline content above")
    url = "file://" + str((sweep_dir[0] / "report.html").resolve())
    dom = _headless(browser, url, "--dump-dom", "--virtual-time-budget=5000")
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert "<table" in dom.stdout and ">a<" in dom.stdout and ">b<" in dom.stdout
    assert dom.stdout.count("<img") >= 2
    shot = sweep_dir[0] / "shot.png"
    r = _headless(browser, url, f"--screenshot={shot}", "--window-size=1200,2200",
                  "--hide-scrollbars", "--virtual-time-budget=5000")
    assert r.returncode == 0 and shot.is_file(), r.stderr[-2000:]
    from PIL import Image
    px = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    # the figure's bars (matplotlib blue, 31 119 180) are drawn: the image decoded offline
    blue = (abs(px[..., 0] - 31) < 12) & (abs(px[..., 1] - 119) < 12) & (abs(px[..., 2] - 180) < 12)
    assert blue.sum() > 2000


def test_sweep_with_one_run_warns_and_reports_no_interval(tmp_path, capsys):
    """`--runs 1` reported std 0.0 and a zero-width 95 % CI; now NaN, "n/a" in the table,
    and a warning naming the settings. (In-process, with the Config and chunk size of the
    compare test's second sweep: one compiled program for both.)"""
    from mjxswarm import sweep
    s = sweep.loads(INTERVAL_SWEEP, runs=1)
    with pytest.warns(tables.SmallSampleWarning, match=r"NaN \(n/a\) for a \(1 run\), b \(1 run\); "
                                                        r"std is NaN at 1 run"):
        sweep.run(s, tmp_path, chunk_size=6)
    assert "± n/a [n/a]" in capsys.readouterr().out
    s = pd.read_csv(tmp_path / "prov" / "summary.csv")
    assert s["tasks_per_min_std"].isna().all() and s["tasks_per_min_ci_low"].isna().all()


def test_render_draws_the_run_of_an_output_folder_as_its_sweep_computes_it(sweep_dir, pso_dir,
                                                                          tmp_path, capsys):
    """`python -m mjxswarm.render FOLDER --setting L --run R` draws the episode whose
    metrics that row holds: the same GIF as from the sweep file (same Config, Params and
    run key: seed 4, setting 1, run 2), another than run 1's."""
    from mjxswarm import render
    out, _ = sweep_dir
    src = out.parent.parent / "prov.toml"
    a, b, c = (tmp_path / f"{n}.gif" for n in "abc")
    assert render.main([str(out), "--setting", "b", "--run", "2", "-o", str(a), "--size", "96"]) == 0
    said = capsys.readouterr().out
    assert "setting b, run 2 (key: seed 4, setting 1, run 2), 2 s, 2 robots" in said
    assert render.main([str(src), "--setting", "b", "--run", "2", "-o", str(b), "--size", "96"]) == 0
    assert render.main([str(src), "--setting", "b", "--run", "1", "-o", str(c), "--size", "96"]) == 0
    assert a.read_bytes() == b.read_bytes() != c.read_bytes()
    # a tuning run's folder: its final re-evaluation's rows (the chosen setting pso0)
    assert render.main([str(pso_dir[0]), "--setting", "pso0", "-o", str(c), "--size", "96"]) == 0
    assert "setting pso0, run 0 (key: seed 1" in capsys.readouterr().out
    for argv, message in (
            ([str(out), "--setting", "z"], "--setting 'z' is not in .*: its settings are a, b"),
            ([str(out), "--run", "3"], "--run 3: .* holds runs 0..2 of setting a"),
            ([str(out), "--seed", "1"], "fixes each run's key"),
            ([str(out), "--backend", "mjx"], "was run with backend 'planar'"),
            ([str(src), "--setting", "z"], "--setting 'z' is not in .*prov.toml: its settings are a, b"),
            (["fig9a", "--setting", "b"], "a preset is one setting"),
            (["fig9a", "--run", "-1"], "--run -1 is out of range")):
        assert render.main([*argv, "-o", str(c)]) == 2, argv
        assert re.search(message, capsys.readouterr().err), argv
