"""`python -m mjxswarm.pso` on tiny simulator budgets: outputs, bad files, kill + resume."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjxswarm.pso import tunespec
from mjxswarm.pso.__main__ import main
from mjxswarm.spec import SpecError

REPO = Path(__file__).resolve().parents[1]

# 10 s episodes (156 steps: a task takes ~8 s to process, so some get done), 3 events,
# 3 particles x 2 runs: the simulator compiles in seconds and each iteration is ~0.1 s.
# Runs pass --no-gif: the report's 30 s episode GIF (a rollout program and its drawing)
# is checked with the sweep of tests/test_outputs.py and in tests/test_render.py.
TINY = """
name = "{name}"
strategy = "{strategy}"

[base]
preset = "{preset}"

[config]
horizon_s = 10.0
n_events = 3

[search.theta]
lower = 3.0
upper = 10.0

[search.steepness]
lower = 2.0
upper = "inf"
scale = "log"
inf_above = 300.0

[search.delta_theta]
lower = 0.001
upper = 0.3
scale = "log"
{extra}
[pso]
particles = 3
iterations = {iterations}
runs = 2
final_runs = 6
final_candidates = 2
seed = 3
"""


def write(tmp_path, name="tiny", preset="fig5b", strategy="private_adaptive", extra="",
          iterations=2):
    path = tmp_path / f"{name}.toml"
    path.write_text(TINY.format(name=name, preset=preset, strategy=strategy, extra=extra,
                                iterations=iterations))
    return path


@pytest.fixture(scope="module")
def weighted_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pso_w")
    path = write(tmp, iterations=6)
    assert main([str(path), "--out", str(tmp / "out"), "--quiet", "--no-gif"]) == 0
    return tmp / "out" / "tiny", path


def test_cli_writes_every_output_and_beats_or_matches_start(weighted_run):
    out, _ = weighted_run
    for f in ("history.parquet", "best.json", "convergence.png", "final.parquet",
              "manifest.json", "checkpoint.npz"):
        assert (out / f).stat().st_size > 0, f
    assert not (out / "front.parquet").exists()     # weighted mode has no front
    best = json.loads((out / "best.json").read_text())
    # at least as good on its objective as the starting preset, on the same seeds
    assert best["chosen"]["score"]["mean"] >= best["start"]["score"]["mean"]
    # the paper's best of the strategy is beside it, with intervals, on the same run keys
    assert best["paper_best"]["label"] in ("fig5a", "fig5b", "fig5c", "fig5d")
    assert len(best["paper_settings"]) == 4
    for key in ("chosen", "paper_best", "start"):
        for m in ("tasks_per_min", "one_minus_d_per_n"):
            s = best[key]["metrics"][m]
            assert s["ci_low"] <= s["mean"] <= s["ci_high"]
        assert best[key]["runs"] == 6
    d = best["chosen_minus_paper_best"]["score"]
    assert d["ci_low"] <= d["mean"] <= d["ci_high"]
    final = pd.read_parquet(out / "final.parquet")
    assert final["setting"].nunique() == 1           # one set of run keys for every setting
    for _, runs in final.groupby("label")["run"]:
        assert sorted(runs) == list(range(6))
    # history: every particle and its re-evaluated personal best, every iteration
    h = pd.read_parquet(out / "history.parquet")
    assert len(h) == 6 * 2 * 3
    assert set(h.columns) >= {"iteration", "particle", "role", "evaluations", "theta",
                              "steepness", "delta_theta", "tasks_per_min",
                              "one_minus_d_per_n", "fitness", "pbest_fitness"}
    assert h["setting"].is_unique                      # fresh run keys for every evaluation
    assert h["theta"].between(3, 10).all() and h["delta_theta"].between(0.001, 0.3).all()
    assert (h["steepness"] >= 2).all()
    # particle 0 started at the preset (theta 5, n 30, delta_theta 0.01)
    first = h[(h.iteration == 0) & (h.particle == 0)].iloc[0]
    assert first["theta"] == pytest.approx(5.0) and first["steepness"] == pytest.approx(30, rel=1e-5)


def test_pareto_mode_writes_front(tmp_path):
    path = write(tmp_path, name="tinyp", preset="fig9a", strategy="public",
                 extra='[search.alpha]\nlower = 0.0\nupper = 3.0\n[objective]\nmode = "pareto"\n')
    assert main([str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-gif"]) == 0
    out = tmp_path / "out" / "tinyp"
    assert (out / "front.png").stat().st_size > 0
    front = pd.read_parquet(out / "front.parquet")
    assert 1 <= len(front) <= 20 and front["non_dominated"].any()
    best = json.loads((out / "best.json").read_text())
    assert best["chosen"]["score"]["mean"] >= best["start"]["score"]["mean"]
    assert best["paper_best"]["label"].startswith("fig9")


def test_interrupted_subprocess_resumed_equals_uninterrupted(tmp_path, weighted_run):
    """Kill -9 a CLI run as soon as its first checkpoint lands, resume it, and compare
    with the uninterrupted run of the same file (the module fixture)."""
    ref_out, ref_path = weighted_run
    path = tmp_path / "tiny.toml"
    path.write_text(ref_path.read_text())      # same text: same fingerprint, same result
    out = tmp_path / "out"
    ckpt = out / "tiny" / "checkpoint.npz"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "mjxswarm.pso", str(path), "--out", str(out),
                             "--quiet"], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while not ckpt.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ckpt.exists(), proc.stderr.read().decode()
    assert not (out / "tiny" / "best.json").exists()          # it really died mid-run
    done = int(np.load(ckpt)["done"])
    assert 1 <= done < 6
    assert main([str(path), "--out", str(out), "--quiet", "--resume", "--no-gif"]) == 0
    a = json.loads((ref_out / "best.json").read_text())
    b = json.loads((out / "tiny" / "best.json").read_text())
    a["file"] = b["file"] = None
    assert a == b
    pd.testing.assert_frame_equal(pd.read_parquet(ref_out / "history.parquet"),
                                  pd.read_parquet(out / "tiny" / "history.parquet"))
    pd.testing.assert_frame_equal(pd.read_parquet(ref_out / "final.parquet"),
                                  pd.read_parquet(out / "tiny" / "final.parquet"))


def test_resume_refuses_changed_file(tmp_path, weighted_run, capsys):
    ref_out, ref_path = weighted_run
    out = ref_out.parent
    path = tmp_path / "tiny.toml"
    path.write_text(ref_path.read_text().replace("upper = 10.0", "upper = 11.0"))
    assert main([str(path), "--out", str(out), "--quiet", "--resume"]) == 2
    assert "refusing to resume" in capsys.readouterr().err


def test_resume_refuses_other_neighbour_grid_sizes(tmp_path, weighted_run, capsys, monkeypatch):
    # the checkpoint records the grid's sizes (the platform's plan defaults: 24 camera
    # candidates on CPUs, 16 on GPUs); this one was written on the all-pairs path
    ref_out, ref_path = weighted_run
    from mjxswarm import neighbours
    monkeypatch.setattr(neighbours, "signature", lambda config, plan: "cell 0.41 m; kept 24")
    before = (ref_out / "checkpoint.npz").read_bytes()
    assert main([str(ref_path), "--out", str(ref_out.parent), "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "other neighbour grid sizes" in err
    assert "none, all pairs then, cell 0.41 m; kept 24 now" in err
    assert (ref_out / "checkpoint.npz").read_bytes() == before


@pytest.mark.parametrize("edit, message", [
    (("[pso]", "[pso]\nparticle = 3"), r"tiny.toml:\d+: pso.particle: unknown key 'particle'; valid keys here: particles"),
    (('[search.theta]', '[search.thetta]'), r"tiny.toml:\d+: search.thetta: unknown key 'thetta'; valid keys here: theta, steepness"),
    (('upper = 10.0', 'upper = "ten"'), r"tiny.toml:\d+: search.theta.upper = 'ten' has the wrong type"),
    (('strategy = "private_adaptive"', 'strategy = "privat"'), r"tiny.toml:3: strategy = 'privat' is not allowed: choose one of private_fixed"),
    (('preset = "fig5b"', 'preset = "fig99"'), r"tiny.toml:6: base.preset = 'fig99' is not allowed"),
    (('preset = "fig5b"', 'preset = "fig9a"'), r"tiny.toml:6: base.preset: alpha = 1.0 in the base setting contradicts strategy 'private_adaptive'"),
    (('preset = "fig5b"', 'preset = "fig5b"\nthetta = 2'), r"tiny.toml:7: base.thetta: unknown key 'thetta'; valid keys here: preset, theta"),
    (('preset = "fig5b"', 'preset = "fig5b"\nbeta = -2'), r"tiny.toml:7: base.beta: beta=-2.0 is out of range"),
    (('lower = 0.001', 'lower = 0.0'), r"tiny.toml:\d+: search.delta_theta.*lower=0.0 is out of range for delta_theta: allowed > 0 on the log scale"),
    (('inf_above = 300.0', ''), r"search.steepness.*inf_above=None.*needed on the log scale with upper = inf"),
    (('[search.theta]', '[search.alpha]\nlower = 0.0\nupper = 1.0\n[search.theta]'), r"search.alpha: is not searched by strategy 'private_adaptive'"),
    (('n_events = 3', 'n_events = 0'), r"tiny.toml:\d+: config.n_events: n_events=0 is out of range"),
    (('runs = 2', 'runs = 0'), r"tiny.toml:\d+: pso.runs = 0 is out of range: allowed >= 1"),
    (('[pso]', '[objective]\nmode = "best"\n[pso]'), r"objective.mode = 'best' is not allowed: choose one of weighted, pareto"),
    (('name = "tiny"', 'name = "tiny" ='), r"tiny.toml:2: not valid TOML"),
])
def test_bad_files_name_key_file_line_and_nothing_runs(tmp_path, edit, message, capsys):
    text = TINY.format(name="tiny", preset="fig5b", strategy="private_adaptive", extra="",
                       iterations=2)
    assert edit[0] in text
    path = tmp_path / "tiny.toml"
    path.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(SpecError, match=message):
        tunespec.load(path)
    assert main([str(path), "--out", str(tmp_path / "out")]) == 2
    assert "error: " in capsys.readouterr().err
    assert not (tmp_path / "out").exists()                  # nothing ran


def test_shipped_files_load():
    for name in ("pso_private_adaptive", "pso_public"):
        spec = tunespec.load(REPO / "sweeps" / f"{name}.toml")
        assert spec.name == name and spec.particles == 20 and spec.runs == 40
    assert tunespec.load(REPO / "sweeps" / "pso_public.toml").mode == "pareto"
    assert len(tunespec.load(REPO / "sweeps" / "pso_public.toml").space.names) == 5


def test_log_scale_reaches_infinity():
    from mjxswarm.pso.space import Dimension
    d = Dimension("steepness", 2.0, float("inf"), "log", inf_above=300.0)
    lo, hi = d.box
    assert d.decode(lo) == pytest.approx(2.0) and np.isinf(d.decode(hi))
    assert d.decode(np.log10(30.0)) == pytest.approx(30.0)
    assert np.isinf(d.encode(np.inf) and d.decode(d.encode(np.inf)))
    inv = Dimension("steepness", 5.0, float("inf"), "inverse")
    assert inv.box == (0.0, 0.2) and np.isinf(inv.decode(0.0)) and inv.decode(0.1) == 10.0


def test_final_chunks_equal_one_simulate_call():
    """The final re-evaluation reuses the iterations' compiled batch size: same table."""
    from mjxswarm import presets, simulate
    # the TINY config with 3 x 4 runs: the batch of 12 the CLI tests already compiled
    cfg = presets.get("fig5b").config.replace(horizon_s=10.0, n_events=3)
    params = presets.batch(["fig5b", "fig9a", "fig3c"])
    ids = np.full(3, 77)
    one = simulate(cfg, params, runs=4, seed=2, settings=ids, labels=["a", "b", "c"])
    chunked = simulate(cfg, params, runs=4, seed=2, settings=ids, labels=["a", "b", "c"], batch=5)
    pd.testing.assert_frame_equal(one, chunked)


def test_too_short_episodes_are_named_in_a_warning_and_the_manifest(weighted_run):
    # TINY's 10-s episodes complete a task or two: a count too coarse to rank settings
    out, path = weighted_run
    h = pd.read_parquet(out / "history.parquet")
    manifest = json.loads((out / "manifest.json").read_text())
    spec = tunespec.load(path)
    from mjxswarm.pso.objective import MIN_TASKS_PER_RUN, cannot_rank
    first = h[h.iteration == 0]
    # the history's N/T times the horizon is the tasks per row: the median run is short
    assert np.median(first["tasks_per_min"] * spec.config.horizon_s / 60) < MIN_TASKS_PER_RUN
    (why,) = manifest["warnings"]
    assert "horizon_s = 10 s" in why and "cannot rank" in why and "180 s" in why

    def means(fit):
        return {"tasks_per_min": np.asarray(fit, float), "one_minus_d_per_n": np.zeros(len(fit))}

    many = pd.DataFrame({"tasks": [4, 6, 5, 7]})
    assert cannot_rank(spec, many, means([5.0, 6.0])) is None
    same = cannot_rank(spec, many, means([6.0, 6.0, 6.0]))
    assert "all 3 evaluated settings scored the same" in same and "task(s)" not in same
    few = cannot_rank(spec, pd.DataFrame({"tasks": [0, 1, 1, 2]}), means([5.0, 6.0]))
    assert "the median episode completed 1 task(s) in horizon_s = 10 s" in few
    assert "scored the same" not in few


def test_too_short_episodes_warn_at_the_command_line(tmp_path):
    path = write(tmp_path, iterations=1)
    with pytest.warns(UserWarning, match=r"pso tiny: the objective cannot rank the settings"):
        assert main([str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-gif"]) == 0
