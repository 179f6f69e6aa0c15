"""The calibration against the original's runs (mjxswarm.calibrate): its z-scores are the
claims report's, its file is checked where it enters, and its loss ranks candidates."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mjxswarm import calibrate, claims, original
from mjxswarm.config import Config


def test_z_scores_equal_the_claims_reports_per_setting_z():
    labels = ("3a", "5b", "9d")
    rng = np.random.default_rng(0)
    ours = {m: rng.normal(10.0 if m == claims.NT else 0.4, 1.0, (len(labels), 40)) for m in calibrate.METRICS}
    z = calibrate.z_scores(ours, calibrate._original_stats(labels))
    table = pd.DataFrame([{"label": l, "run": r, **{m: ours[m][i, r] for m in ours}}
                          for i, l in enumerate(labels) for r in range(40)])
    theirs = original.load()
    ref = claims.compare_settings(table, theirs[theirs.label.isin(labels)]).set_index("label")
    for m in calibrate.METRICS:
        np.testing.assert_allclose(z[m], ref.loc[list(labels), f"{m}_z"], rtol=1e-10)
    # the original's own runs against themselves: z = 0 everywhere, so loss 0
    own = {m: np.stack([theirs.loc[theirs.label == l, m].to_numpy() for l in labels])
           for m in calibrate.METRICS}
    z0 = calibrate.z_scores(own, calibrate._original_stats(labels))
    assert all(np.allclose(z0[m], 0.0) for m in z0)


def test_the_shipped_calibration_file_loads_and_bad_files_are_refused(tmp_path):
    spec = calibrate.load_file("sweeps/pso_calibrate.toml")
    assert spec["names"] == ("wheel_slip",) and spec["config"].wheel_noise == "slip"
    assert spec["config"].chain_runs and spec["config"].start_poses == "world"
    assert [c.labels for c in spec["choices"]] == [("7c",), ("9c", "9d")]
    bad = {
        'model = "reference"\n[search]\nwheel_slipp = [0, 1]\n': "not a Params field",
        'model = "reference"\n[search]\nwheel_slip = [0.5, 0.1]\n': "low < high",
        'model = "reference"\n[search]\nwheel_slip = [0, 2]\n': "wheel_slip",
        'model = "nope"\n[search]\nwheel_slip = [0, 1]\n': "model",
        'model = "reference"\n': "search",
        'model = "reference"\n[search]\nwheel_slip = [0, 1]\n[[choices]]\nparam = "saturation"\n'
        'values = [25.0]\nlabels = ["3z"]\n': "3z",
        'model = "reference"\n[search]\nwheel_slip = [0, 1]\n[pso]\nparticles = 0\n': "particles",
    }
    for i, (text, message) in enumerate(bad.items()):
        f = tmp_path / f"bad{i}.toml"
        f.write_text(text)
        with pytest.raises(ValueError, match=message):
            calibrate.load_file(f)


def test_fidelity_loss_validates_and_ranks_candidates_by_their_distance_to_the_original():
    with pytest.raises(ValueError, match="values has shape"):
        calibrate.fidelity_loss(Config(), ["theta"], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="runs"):
        calibrate.fidelity_loss(Config(), ["theta"], [[5.0]], runs=1)
    cfg = Config(horizon_s=19.2)
    # 3a's theta: 5 (the paper's) against 60 (no event is ever big enough: N/T = 0, far
    # from the original's 11.6 tasks/min) on the same runs
    loss, det = calibrate.fidelity_loss(cfg, ["theta"], [[5.0], [60.0]], runs=3, labels=("3a",),
                                        return_details=True)
    assert loss.shape == (2,) and np.all((loss >= 0) & (loss <= 4.0))
    assert det["means"][claims.NT][1, 0] == 0.0 and det["means"][claims.NT][0, 0] > 0
    assert loss[1] == 4.0 and loss[0] < loss[1]


TINY = """model = "reference"
config = { wheel_noise = "slip", horizon_s = 6.4 }
seed = 1
runs = 3
[search]
wheel_slip = [0.0, 0.25]
[[choices]]
name = "pubvar56_min_range"
param = "saturation"
values = [25.0, 277.777]
labels = ["9c", "9d"]
[pso]
particles = 2
iterations = 1
final_candidates = 0
"""


def test_cli_refuses_to_replace_a_calibration(tmp_path):
    import subprocess
    import sys
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "calibration.json").write_text("{}")
    r = subprocess.run([sys.executable, "-m", "mjxswarm.calibrate", str(f), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "--overwrite" in r.stderr
    assert (tmp_path / "out" / "calibration.json").read_text() == "{}"


@pytest.mark.slow
def test_cli_calibrates_a_tiny_file_and_writes_its_outputs(tmp_path):
    import json
    import subprocess
    import sys
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    r = subprocess.run([sys.executable, "-m", "mjxswarm.calibrate", str(f), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stderr
    assert "[PSO] over wheel_slip" in r.stdout and "settings agree" in r.stdout
    res = json.loads((tmp_path / "out" / "calibration.json").read_text())["result"]
    assert 0.0 <= res["values"]["wheel_slip"] <= 0.25 and res["choices"][0]["chosen"] in (25.0, 277.777)
    assert (tmp_path / "out" / "calibration.md").exists() and (tmp_path / "out" / "manifest.json").exists()


def _fake_loss(calls, stop_after=None):
    """A cheap deterministic stand-in for fidelity_loss (the machinery under test is the
    store and the replay, not the simulation): counts its calls, and raises
    KeyboardInterrupt on call `stop_after` + 1 as a Ctrl-C would."""
    def loss(config, names, values, *, seed=1, runs=40, labels=(), overrides=(),
             return_details=False, **kw):
        if stop_after is not None and len(calls) == stop_after:
            raise KeyboardInterrupt
        calls.append(len(np.atleast_2d(values)))
        v = np.atleast_2d(np.asarray(values, np.float64))
        shift = sum(float(val) for _, val, _ in overrides) * 1e-3
        out = ((v - 0.1) ** 2).sum(1) + shift + 0.01 * len(labels)
        if not return_details:
            return out
        return out, {"agree": np.zeros(len(v), int),
                     "z": {m: np.zeros((len(v), len(labels))) for m in calibrate.METRICS}}
    return loss


def test_an_interrupted_calibration_resumes_to_the_same_result_and_refuses_another(
        tmp_path, monkeypatch):
    """Ctrl-C part way: the losses computed so far are in evaluations.npz; resumed, the
    calibration asks only the calls not made yet and ends with the uninterrupted run's
    result exactly; another calibration's file (other seed) or a damaged one is refused."""
    f = tmp_path / "tiny.toml"
    f.write_text(TINY.replace("iterations = 1", "iterations = 4"))
    spec = calibrate.load_file(f)
    fp = calibrate.fingerprint(spec, 1, 3, calibrate.PAPER_LABELS)
    quiet = lambda s: None

    calls = []
    monkeypatch.setattr(calibrate, "fidelity_loss", _fake_loss(calls))
    whole = calibrate.calibrate(spec, progress=quiet)
    n = len(calls)
    assert n >= 6        # 2 choice values, 4 iterations, the details call

    store = tmp_path / "evaluations.npz"
    calls.clear()
    monkeypatch.setattr(calibrate, "fidelity_loss", _fake_loss(calls, stop_after=4))
    with pytest.raises(KeyboardInterrupt):
        calibrate.calibrate(spec, progress=quiet, evaluations=calibrate.Evaluations(store, fp))
    kept = calibrate.Evaluations.load(store, fp)
    assert kept.kept == len(calls) == 4

    calls.clear()
    monkeypatch.setattr(calibrate, "fidelity_loss", _fake_loss(calls))
    resumed = calibrate.calibrate(spec, progress=quiet, evaluations=kept)
    assert len(calls) == n - 4 and kept.reused == 4
    whole.pop("seconds"), resumed.pop("seconds")
    assert resumed == whole

    other = calibrate.fingerprint(spec, 2, 3, calibrate.PAPER_LABELS)
    with pytest.raises(ValueError, match="another calibration's"):
        calibrate.Evaluations.load(store, other)
    store.write_bytes(store.read_bytes()[:40])
    with pytest.raises(ValueError, match="damaged"):
        calibrate.Evaluations.load(store, fp)


def test_cli_resume_of_another_calibration_is_refused_in_one_line(tmp_path):
    import subprocess
    import sys
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    out = tmp_path / "out"
    out.mkdir()
    spec = calibrate.load_file(f)
    ev = calibrate.Evaluations(out / calibrate.EVALUATIONS,
                               calibrate.fingerprint(spec, 7, 3, calibrate.PAPER_LABELS))
    ev.loss("stage", [[0.1]], lambda v: np.array([1.0]))      # one call saved
    before = (out / calibrate.EVALUATIONS).read_bytes()
    r = subprocess.run([sys.executable, "-m", "mjxswarm.calibrate", str(f), "--out", str(out),
                        "--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().startswith("error: cannot --resume from") and "Traceback" not in r.stderr
    assert (out / calibrate.EVALUATIONS).read_bytes() == before
