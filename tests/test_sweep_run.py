"""Running sweeps: outputs and their columns, agreement with `simulate`, independence of
chunking and device count, crash safety (kill -9, then --resume) and resume refusal.
Tiny configs (2 robots, 3 events, a few seconds) keep each compile short."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

import mjxswarm
from mjxswarm import metrics, sweep
from mjxswarm.config import PARAM_NAMES

TINY = """\
name = "tiny"
description = "tiny test sweep"
runs = 5
seed = 7
claims = ["a claim"]

[config]
horizon_s = 3
n_events = 3
n_robots = 2

[base]
steepness = 30

[[settings]]
label = "a"
theta = 5

[[settings]]
label = "b"
theta = 8
delta_theta = 0.1

[[settings]]
label = "c"
theta = 3
alpha = 1
beta = 0.2
"""

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
ENV["XLA_FLAGS"] = os.environ.get("MJXSWARM_TEST_XLA_FLAGS", "")   # the session's only (conftest.py)


def _cli(args, env=None, **kw):
    return subprocess.run([sys.executable, "-m", "mjxswarm.sweep", *map(str, args)],
                          env=env or ENV, capture_output=True, text=True, timeout=240, **kw)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny sweep run once in one chunk (15 runs) and once in 5 chunks of 3."""
    d = tmp_path_factory.mktemp("sweep")
    f = d / "tiny.toml"
    f.write_text(TINY)
    s = sweep.load(f)
    one = sweep.run(s, d / "one", chunk_size=15, quiet=True)
    five = sweep.run(s, d / "five", chunk_size=3, quiet=True)
    return d, f, s, one, five


def test_outputs_exist_with_right_columns_and_rows(tiny):
    d, f, s, m, _ = tiny
    folder = d / "one" / "tiny"
    runs = pd.read_parquet(folder / "runs.parquet")
    names = list(metrics.metric_names(s.config))
    assert list(runs.columns) == ["setting", "label", "run", "seed", *PARAM_NAMES, *names]
    assert len(runs) == 15 and runs.groupby("label").size().to_dict() == {"a": 5, "b": 5, "c": 5}
    assert sorted(zip(runs.setting, runs.run)) == [(i, r) for i in range(3) for r in range(5)]
    assert (runs.seed == 7).all() and runs.label.tolist()[:6] == ["a"] * 5 + ["b"]
    summary = pd.read_csv(folder / "summary.csv")
    assert len(summary) == 3 and summary.label.tolist() == ["a", "b", "c"]
    assert summary.runs.tolist() == [5, 5, 5]
    for n in names:
        for stat in ("mean", "std", "sem", "ci_low", "ci_high"):
            assert f"{n}_{stat}" in summary.columns
    # varying parameters are in the summary, constant ones are not
    assert {"theta", "delta_theta", "alpha", "beta"} <= set(summary.columns)
    assert "steepness" not in summary.columns
    means = runs.groupby("label")["tasks_per_min"].mean()
    assert summary.set_index("label")["tasks_per_min_mean"].to_dict() == pytest.approx(means.to_dict())
    png = (folder / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    man = json.loads((folder / "manifest.json").read_text())
    assert man["sweep"]["text"] == TINY and man["sweep"]["runs"] == 5
    for k in ("jax", "version", "devices", "git_revision"):
        assert k in man
    for k in ("wall_s", "compile_s", "arena_steps_per_s"):
        assert man["timing"][k] > 0
    assert man["timing"]["arena_steps_run"] == 15 * s.config.n_steps
    assert man["execution"]["chunks"] == 1 and m["execution"]["chunk_size"] == 15


def test_rows_equal_a_bare_simulate(tiny):
    d, f, s, _, _ = tiny
    runs = pd.read_parquet(d / "one" / "tiny" / "runs.parquet")
    bare = mjxswarm.simulate(s.config, s.params, runs=5, seed=7, labels=list(s.labels))
    assert sorted(bare.columns) == sorted(runs.columns)
    pd.testing.assert_frame_equal(runs, bare[runs.columns])


def test_one_chunk_and_five_chunks_identical(tiny):
    d = tiny[0]
    assert tiny[4]["execution"]["chunks"] == 5
    for name in ("runs.parquet", "summary.csv"):
        a, b = (d / "one" / "tiny" / name), (d / "five" / "tiny" / name)
        assert a.read_bytes() == b.read_bytes(), name


def test_resume_of_a_finished_sweep_runs_nothing_and_rewrites_the_same(tiny):
    d, f, s, _, _ = tiny
    before = (d / "five" / "tiny" / "runs.parquet").read_bytes()
    m = sweep.run(s, d / "five", resume=True, quiet=True)
    assert m["execution"]["chunks_run"] == 0 and m["execution"]["chunks_resumed"] == 5
    assert m["execution"]["chunk_size"] == 3       # the plan's, not a new automatic one
    assert (d / "five" / "tiny" / "runs.parquet").read_bytes() == before


def test_resume_refuses_a_changed_sweep(tiny):
    d, f, s, _, _ = tiny
    changed = sweep.loads(TINY.replace("theta = 8", "theta = 9"), f)
    with pytest.raises(sweep.SweepError, match="sweep file's contents"):
        sweep.run(changed, d / "five", resume=True, quiet=True)
    with pytest.raises(sweep.SweepError, match="--runs"):
        sweep.run(sweep.load(f, runs=6), d / "five", resume=True, quiet=True)
    with pytest.raises(sweep.SweepError, match="--chunk-size 4"):
        sweep.run(s, d / "five", resume=True, chunk_size=4, quiet=True)
    # the CLI says so, exits 2, and leaves the results alone
    g = d / "changed.toml"
    g.write_text(TINY.replace("runs = 5", "runs = 5\n# edited"))
    g2 = d / "five" / "tiny"
    before = (g2 / "runs.parquet").read_bytes()
    assert sweep.main([str(g), "--out", str(d / "five"), "--resume", "--quiet"]) == 2
    assert (g2 / "runs.parquet").read_bytes() == before
    assert len(list((g2 / "chunks").glob("chunk_*.parquet"))) == 5


def test_resume_refuses_other_neighbour_grid_sizes(tiny, monkeypatch):
    # the grid's sizes are the platform's plan defaults (24 camera candidates on CPUs, 16 on
    # GPUs): a run that overflows differs under other sizes, so a sweep begun under one set
    # (or, as here, on the all-pairs path: no sizes recorded) is not resumed under another
    d, f, s, _, _ = tiny
    from mjxswarm import neighbours
    monkeypatch.setattr(neighbours, "signature", lambda config, plan: "cell 0.41 m; kept 24")
    g = d / "five" / "tiny"
    before = (g / "runs.parquet").read_bytes()
    with pytest.raises(sweep.SweepError, match="neighbour grid's sizes .*: None then, "
                                               "cell 0.41 m; kept 24 now"):
        sweep.run(s, d / "five", resume=True, quiet=True)
    assert (g / "runs.parquet").read_bytes() == before
    assert len(list((g / "chunks").glob("chunk_*.parquet"))) == 5


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_one_and_four_devices_identical(tiny):
    d, f, _, _, _ = tiny
    env = {**ENV, "XLA_FLAGS": f"--xla_force_host_platform_device_count=4 {ENV['XLA_FLAGS']}"}
    r = _cli([f, "--out", d / "four", "--chunk-size", "6", "--quiet"], env=env)
    assert r.returncode == 0, r.stderr
    man = json.loads((d / "four" / "tiny" / "manifest.json").read_text())
    assert man["execution"]["devices_used"] == 4 and len(man["devices"]) == 4
    assert man["execution"]["chunks"] == 3            # 6, 6, 3 padded to 6 (and to 4 devices: 8)
    a = (d / "one" / "tiny" / "runs.parquet").read_bytes()
    assert (d / "four" / "tiny" / "runs.parquet").read_bytes() == a


SLOW = TINY.replace("horizon_s = 3", "horizon_s = 40").replace("runs = 5", "runs = 12")


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_kill_9_mid_sweep_then_resume_equals_uninterrupted(tmp_path):
    f = tmp_path / "slow.toml"
    f.write_text(SLOW)
    env = {**ENV, "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "jax_cache"),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    total = 36                                            # 3 settings x 12 runs, chunks of 1
    chunks = tmp_path / "cut" / "tiny" / "chunks"
    p = subprocess.Popen([sys.executable, "-m", "mjxswarm.sweep", str(f), "--out",
                          str(tmp_path / "cut"), "--chunk-size", "1", "--quiet"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 200
        while time.monotonic() < deadline and p.poll() is None:
            if len(list(chunks.glob("chunk_*.parquet"))) >= 3:
                break
            time.sleep(0.005)
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.wait()
    done_at_kill = len(list(chunks.glob("chunk_*.parquet")))
    assert p.returncode == -signal.SIGKILL
    assert 3 <= done_at_kill < total, done_at_kill
    assert not (tmp_path / "cut" / "tiny" / "runs.parquet").exists()

    r = _cli([f, "--out", tmp_path / "cut", "--resume", "--quiet"], env=env)
    assert r.returncode == 0, r.stderr
    man = json.loads((tmp_path / "cut" / "tiny" / "manifest.json").read_text())
    assert man["execution"]["chunks_resumed"] >= done_at_kill
    assert man["execution"]["chunks_resumed"] + man["execution"]["chunks_run"] == total
    assert not list(chunks.glob(".*.tmp"))

    r = _cli([f, "--out", tmp_path / "whole", "--chunk-size", "1", "--quiet"], env=env)
    assert r.returncode == 0, r.stderr
    cut = pd.read_parquet(tmp_path / "cut" / "tiny" / "runs.parquet")
    whole = pd.read_parquet(tmp_path / "whole" / "tiny" / "runs.parquet")
    assert len(cut) == total and not cut.duplicated(["setting", "run"]).any()
    pd.testing.assert_frame_equal(cut, whole)
    assert (tmp_path / "cut" / "tiny" / "runs.parquet").read_bytes() == \
        (tmp_path / "whole" / "tiny" / "runs.parquet").read_bytes()


def test_cli_prints_table_and_where_outputs_went(tiny, tmp_path):
    d, f, _, _, _ = tiny
    # chunks of 3: the program of the fixture's five-chunk run, loaded from the session's
    # compilation cache (tests/conftest.py) instead of compiled again; no episode GIF (its
    # rollout and drawing are tested with the provenance sweep of tests/test_outputs.py)
    args = [f, "--out", tmp_path, "--runs", "2", "--chunk-size", "3", "--no-gif"]
    r = _cli(args)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "compiled in" in out and "arena-steps/s" in out
    assert "tasks_per_min" in out and "one_minus_d_per_n" in out and "paper: a claim" in out
    for name in ("runs.parquet", "summary.csv", "figure.png", "manifest.json"):
        assert str(tmp_path / "tiny" / name) in out
    assert len(pd.read_parquet(tmp_path / "tiny" / "runs.parquet")) == 6
    assert "chunk" in r.stderr                          # the progress bar
    q = _cli([*args, "--quiet", "--overwrite"])
    assert q.returncode == 0 and q.stdout == "" and "chunk" not in q.stderr


def test_resume_without_a_plan_never_reuses_unknown_chunks(tiny, tmp_path):
    """Chunk files with no plan.json (say, copied in by hand) belong to no known sweep: a
    --resume starts over rather than mixing them in."""
    import shutil
    d, f, s, _, _ = tiny
    target = tmp_path / "tiny" / "chunks"
    shutil.copytree(d / "five" / "tiny" / "chunks", target)
    (target / "plan.json").unlink()
    other = sweep.loads(TINY.replace("theta = 8", "theta = 9"), f)
    m = sweep.run(other, tmp_path, chunk_size=3, resume=True, quiet=True)
    assert m["execution"]["chunks_run"] == 5 and m["execution"]["chunks_resumed"] == 0
    runs = pd.read_parquet(tmp_path / "tiny" / "runs.parquet")
    assert (runs[runs.label == "b"].theta == 9).all()
