"""The claims machinery on synthetic tables whose verdicts are known, and the claims' data."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from mjxswarm import claims, metrics, presets, sweep
from mjxswarm.claims import Claim, check_claim

RNG = np.random.default_rng(0)


def normal(mean, sd, n=40, seed=0):
    return np.random.default_rng(seed).normal(mean, sd, n)


def claim(kind, strong=False, metric="tasks_per_min"):
    extra = dict(c="s:c", d="s:d") if kind == "ratio_greater" else {}
    return Claim("t", "test", "q", kind, metric, "s:a", "s:b", strong=strong, **extra)


def test_an_ordering_that_holds_and_one_that_is_reversed():
    a, b = normal(12, 1.5, seed=1), normal(10, 1.5, seed=2)
    r = check_claim(claim("greater"), [a, b])
    assert r["verdict"] == "holds" and r["p"] < 1e-4 and r["robustness"] > 0.95
    assert r["diff_ci_low"] < r["diff"] < r["diff_ci_high"] and r["diff_ci_low"] > 0
    assert r["effect"] > 0.7                     # P(A > B)
    assert check_claim(claim("greater"), [b, a])["verdict"] == "reversed"


def test_an_ordering_that_does_not_hold_on_equal_distributions():
    a, b = normal(10, 1.5, seed=3), normal(10, 1.5, seed=4)
    r = check_claim(claim("greater"), [a, b])
    assert r["verdict"] in ("fails",) and r["p"] > 0.05


def test_strong_words_need_twenty_percent():
    a, b = normal(11, 0.5, seed=5), normal(10, 0.5, seed=6)   # significant but ~10 %
    assert check_claim(claim("greater"), [a, b])["verdict"] == "holds"
    assert check_claim(claim("greater", strong=True), [a, b])["verdict"] == "fails"
    c = normal(6, 0.5, seed=7)                                 # 45 % lower
    assert check_claim(claim("greater", strong=True), [a, c])["verdict"] == "holds"


def test_equivalence_holds_for_equal_distributions_and_fails_for_different_or_too_noisy():
    a, b = normal(10, 1.0, seed=8), normal(10, 1.0, seed=9)
    assert check_claim(claim("equivalent"), [a, b])["verdict"] == "holds"
    far = normal(12, 1.0, seed=10)
    assert check_claim(claim("equivalent"), [a, far])["verdict"] == "reversed"
    # no significant difference, but too noisy to show equivalence within the margin
    noisy_a, noisy_b = normal(10, 6, n=8, seed=11), normal(10, 6, n=8, seed=12)
    r = check_claim(claim("equivalent"), [noisy_a, noisy_b])
    assert r["p"] > 0.05 and r["verdict"] == "fails"


def test_unequal_variances_are_found_and_equal_ones_are_not():
    low, high = normal(10, 0.8, seed=13), normal(10, 2.0, seed=14)
    r = check_claim(claim("lower_sd"), [low, high])
    assert r["verdict"] == "holds" and r["effect"] < 0.6 and r["effect_ci_high"] < 1
    assert check_claim(claim("lower_sd"), [high, low])["verdict"] == "reversed"
    same = check_claim(claim("lower_sd"), [normal(10, 1.0, seed=15), normal(10, 1.0, seed=16)])
    assert same["verdict"] == "fails"


def test_not_greater_and_ratio_of_ratios():
    a, b = normal(10, 1, seed=17), normal(10, 1, seed=18)
    assert check_claim(claim("not_greater"), [a, b])["verdict"] == "holds"
    assert check_claim(claim("not_greater"), [a + 2, b])["verdict"] == "reversed"
    # 9/10 against 6/10: the first ratio is larger
    groups = [normal(9, 1, seed=19), normal(10, 1, seed=20), normal(6, 1, seed=21), normal(10, 1, seed=22)]
    r = check_claim(claim("ratio_greater"), groups)
    assert r["verdict"] == "holds" and r["effect"] == pytest.approx(1.5, rel=0.1)


def test_too_few_runs_give_no_verdict():
    assert check_claim(claim("greater"), [[1.0, 2.0], [1.0, 2.0]])["verdict"] == "n/a"


def test_evaluate_marks_missing_settings_and_counts():
    table = pd.DataFrame({"label": ["a"] * 40 + ["b"] * 40,
                          "tasks_per_min": np.concatenate([normal(12, 1, seed=23), normal(10, 1, seed=24)])})
    cs = [Claim("x", "s", "q", "greater", "tasks_per_min", "t:a", "t:b"),
          Claim("y", "s", "q", "greater", "tasks_per_min", "t:a", "t:zz"),
          Claim("z", "s", "q", "greater", "workload_gini", "t:a", "t:b")]
    df = claims.evaluate({"t": table}, cs, n_boot=50)
    assert df.verdict.tolist() == ["holds", "n/a", "n/a"]
    assert claims.count(df) == (1, 1)


def _sweep_labels(name):
    sw = sweep.load(sweep.resolve_file(name))
    return sw, set(sw.labels)


def test_every_claims_setting_exists_in_a_sweep_file_and_matches_the_presets():
    for c in claims.CLAIMS:
        assert c.kind in claims.KINDS
        for ref in c.settings:
            name, label = ref.split(":")
            sw, labels = _sweep_labels(name)
            assert label in labels, (c.id, ref)
            assert c.metric in metrics.metric_names(sw.config), (c.id, c.metric)
            if name == "paper":      # the paper sweep's labels are the presets
                p = sw.params[list(sw.labels).index(label)]
                assert p == presets.get("fig" + label).params, ref
    ids = [c.id for c in claims.CLAIMS]
    assert len(ids) == len(set(ids))
    assert set(claims.sweeps_needed()) == {"paper", "claims_spawn_one_side", "claims_public_probabilistic",
                                           "claims_robots3", "claims_robots6"}


def test_extra_sweeps_set_what_they_say():
    side = sweep.load(sweep.resolve_file("claims_spawn_one_side"))
    assert np.all(side.params.spawn_side_share == np.float32(0.9))
    for n in (3, 6):
        assert sweep.load(sweep.resolve_file(f"claims_robots{n}")).config.n_robots == n
    prob = sweep.load(sweep.resolve_file("claims_public_probabilistic"))
    assert sorted(np.unique(prob.params.steepness).tolist()) == [10, 30, np.inf]


def test_compare_settings_z_scores():
    ours = pd.DataFrame({"label": ["a"] * 40 + ["b"] * 40,
                         "tasks_per_min": np.r_[normal(10, 1, seed=25), normal(10, 1, seed=26)],
                         "distance_per_task": np.r_[normal(0.4, 0.04, seed=27), normal(0.4, 0.04, seed=28)]})
    theirs = ours.copy()
    theirs.loc[theirs.label == "b", "tasks_per_min"] += 3
    s = claims.compare_settings(ours, theirs).set_index("label")
    assert s.loc["a", "agree"] and not s.loc["b", "agree"]
    assert s.loc["b", "tasks_per_min_z"] < -5


@pytest.mark.slow
def test_claims_cli_on_the_paper_sweep(tmp_path):
    """The whole report as a user runs it: every sweep run, the table and counts printed."""
    out = subprocess.run([sys.executable, "-m", "mjxswarm.claims", str(tmp_path)],
                         capture_output=True, text=True, timeout=3000)
    assert out.returncode == 0, out.stderr
    assert "claims hold on our runs" in out.stdout and "settings agree with the original" in out.stdout
    df = pd.read_csv(tmp_path / "claims" / "claims.csv")
    assert len(df) == len(claims.CLAIMS) and (df.verdict != "n/a").all()
    assert (tmp_path / "claims" / "claims.md").read_text().count("\n|") > len(claims.CLAIMS)


# docs/fidelity.md "The shipped models on held-out seeds": Config.calibrated() on seed 3
# (measured again 2026-12-18: 14, 26 there were the runs before git 662fb34 changed them)
CALIBRATED_SEED3_AGREE, CALIBRATED_SEED3_SAME = 13, 27


@pytest.mark.slow
def test_claims_of_the_calibrated_model_on_a_held_out_seed(tmp_path):
    """The shipped calibrated model (Config.calibrated()) on seed 3, which the calibration
    (seed 1) never saw: the report runs, and its settings agree with the original's at
    least as often as docs/fidelity.md reports for this seed. Compiled as users' programs
    are (docs/fidelity.md's counts were): the session's faster-compiling XLA flags change
    last bits, and over 180-s runs the runs themselves."""
    from conftest import users_env
    out = subprocess.run([sys.executable, "-m", "mjxswarm.claims", str(tmp_path), "--model",
                          "calibrated", "--seed", "3", "--quiet"], env=users_env(),
                         capture_output=True, text=True, timeout=5400)
    assert out.returncode == 0, out.stderr
    settings = pd.read_csv(tmp_path / "claims" / "settings.csv")
    assert len(settings) == 18 and int(settings.agree.sum()) >= CALIBRATED_SEED3_AGREE
    df = pd.read_csv(tmp_path / "claims" / "claims.csv")
    both = (df.verdict != "n/a") & (df.verdict_original != "n/a")
    assert int((df.verdict[both] == df.verdict_original[both]).sum()) >= CALIBRATED_SEED3_SAME


def _claims_sweep(name, runs, seed, changes):
    """The sweep claims.load_results runs for `name` (default model, `changes`)."""
    import dataclasses
    sw = sweep.load(sweep.resolve_file(name), runs=runs, seed=seed)
    return dataclasses.replace(sw, config=claims.model_config(sw.config, "default", changes))


def test_an_interrupted_report_resumes_its_sweeps_and_refuses_one_made_otherwise(
        tmp_path, capsys):
    """Rerunning an interrupted report goes on from the sweeps' finished chunks (the
    same runs as an uninterrupted one); an unfinished sweep made with another seed is
    refused in one message, its chunks left as they were, not discarded or mixed in."""
    import json
    import shutil
    name, changes = "claims_robots3", {"horizon_s": 6.4}
    folder = tmp_path / name
    sweep.run(_claims_sweep(name, 2, 0, changes), tmp_path, chunk_size=1, quiet=True)
    whole = pd.read_parquet(folder / "runs.parquet")
    chunks = sorted((folder / "chunks").glob("chunk_*.parquet"))
    assert len(chunks) == 6

    def interrupt():   # what a run stopped after its fourth chunk leaves
        for f in ("manifest.json", "runs.parquet", "summary.csv", "figure.png"):
            (folder / f).unlink(missing_ok=True)
        for c in sorted((folder / "chunks").glob("chunk_*.parquet"))[4:]:
            c.unlink()

    interrupt()
    saved = tmp_path / "saved_chunks"
    shutil.copytree(folder / "chunks", saved)
    with pytest.raises(ValueError, match=r"unfinished run of sweep claims_robots3.*seed"):
        claims.load_results(tmp_path, [name], runs=2, seed=1, config_changes=changes)
    assert sorted(p.name for p in (folder / "chunks").iterdir()) == \
        sorted(p.name for p in saved.iterdir())     # nothing discarded
    capsys.readouterr()
    got = claims.load_results(tmp_path, [name], runs=2, seed=0, config_changes=changes)[name]
    assert "resuming sweep claims_robots3 (4 finished chunk file(s) there)" in capsys.readouterr().out
    execution = json.loads((folder / "manifest.json").read_text())["execution"]
    assert execution["chunks_resumed"] == 4 and execution["chunks_run"] == 2
    pd.testing.assert_frame_equal(got, whole)
    # the finished folder is read, not run again, and only for what it was made with
    for kw, words in ((dict(runs=3, seed=0), "runs 2 there, 3 asked"),
                      (dict(runs=2, seed=1), "seed 0 there, 1 asked")):
        with pytest.raises(ValueError, match=words):
            claims.load_results(tmp_path, [name], config_changes=changes, **kw)


def test_claims_cli_ends_on_sigterm_in_one_line_saying_how_to_go_on(tmp_path):
    """SIGTERM while the report runs its sweeps: exit 143, one line, no traceback, and the
    advice fits the command (rerun it: there is no --resume flag)."""
    import signal
    import time
    p = subprocess.Popen([sys.executable, "-m", "mjxswarm.claims", str(tmp_path), "--runs", "3"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    plan = tmp_path / "paper" / "chunks" / "plan.json"
    deadline = time.monotonic() + 300
    while not plan.exists() and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert plan.exists(), "the report never started its first sweep"
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 143, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == ("terminated: the finished sweeps and their finished "
                                           "chunks are saved; rerun the same command to continue")
