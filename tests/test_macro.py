"""The macroscopic model (mjxswarm.macro): structure, hand-checkable limits, and agreement
with the cached microscopic runs (benchmarks/data, made by benchmarks/macro_simtable.py).

All default tests share one compiled batch (one compile of the default Config) except the
one-robot renewal test and the gradient test, which use a short horizon."""
from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from mjxswarm import macro, presets
from mjxswarm.config import Config, Params

DATA = Path(__file__).resolve().parent.parent / "benchmarks" / "data"

# one batch with every case the default tests need
CASES = {
    "fig3a": presets.get("fig3a").params,
    "fig3b": presets.get("fig3b").params,
    "fig5b": presets.get("fig5b").params,
    "fig7b": presets.get("fig7b").params,
    "fig9a": presets.get("fig9a").params,
    "blind": Params(theta=1000.0),                       # far above any stimulus (52 px)
    "blind_sigmoid": Params(theta=1000.0, steepness=30.0),
}
THETAS = (2.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0)
for _t in THETAS:
    CASES[f"theta={_t:g}"] = Params(theta=_t)
NAMES = list(CASES)


@pytest.fixture(scope="module")
def batch():
    p = Params.stack([CASES[n] for n in NAMES])
    out = macro.evaluate(Config(), p)
    return {n: {k: float(v[i]) for k, v in out.items()} for i, n in enumerate(NAMES)}


def test_same_metric_names_as_the_simulation(batch):
    from mjxswarm import metrics
    assert set(macro.METRICS) <= set(metrics.METRICS)
    assert set(batch["fig3a"]) == set(macro.METRICS)


def test_fractions_are_probabilities_and_sum_to_one(batch):
    for name, m in batch.items():
        for k in ("frac_s1", "frac_s2", "frac_s3"):
            assert -1e-6 <= m[k] <= 1.0 + 1e-6, (name, k, m[k])   # float32 sums
        assert abs(m["frac_s1"] + m["frac_s2"] + m["frac_s3"] - 1.0) < 1e-4, name
        assert m["tasks"] >= 0 and m["distance_m"] >= 0
        assert m["one_minus_d_per_n"] == pytest.approx(1 - m["distance_m"] / max(m["tasks"], 1.0), rel=1e-5)


def test_threshold_far_above_any_stimulus_gives_no_tasks(batch):
    for name in ("blind", "blind_sigmoid"):
        m = batch[name]
        assert m["tasks_per_min"] < 1e-3, (name, m)
        assert m["frac_s1"] > 0.999
        assert m["distance_m"] < 1e-2          # spinning on the spot


def test_response_falls_with_theta_and_rises_with_stimulus():
    cfg, p = Config(), Params(steepness=10.0)
    counts = jnp.arange(53, dtype=jnp.float32)
    th = jnp.asarray([2.0, 5.0, 8.0, 16.0])
    r = np.asarray(jax.jit(jax.vmap(lambda t: macro.response(cfg, p, counts, t)))(th))
    assert np.all((r >= 0) & (r <= 1))
    assert np.all(np.diff(r, axis=0) <= 1e-7)      # higher threshold, lower response
    assert np.all(np.diff(r, axis=1) >= -1e-7)     # bigger stimulus, higher response
    assert r[1, 5] == pytest.approx(0.5)           # eq. (2) at sigma = theta
    det = np.asarray(macro.response(cfg, Params(), counts, 5.0))
    np.testing.assert_array_equal(det, (np.arange(53) > 5).astype(np.float32))


def test_search_range_shrinks_with_theta():
    """P(find within a turn) and the chosen distance fall as the threshold rises; the
    deterministic range follows the pinhole width (2 f r / D = theta)."""
    cfg = Config()
    geo = macro.geometry(cfg)

    @jax.jit
    @jax.vmap
    def one(pt):
        kin = macro.kinematics(cfg, pt)
        tab = macro.tables(cfg, pt, geo, kin.n_view)
        s = macro.search(cfg, pt, geo, tab, pt.theta, pt.theta, 1.0, kin.t_scan)
        return s.p_find, s.dist

    finds, dists = (np.asarray(v) for v in one(Params(theta=np.asarray(THETAS))))
    assert np.all(np.diff(finds) < 0) and np.all(np.diff(dists) < 0)
    assert 0 < finds[-1] < finds[0] <= 1
    # theta = 8: events are chosen within about 0.36 m (w = 9 px at the image centre,
    # up to 1.15x wider at the edge); the mean chosen distance is within that disc
    f = 26 / math.tan(0.42)
    d9 = 0.03 + math.sqrt((2 * f * 0.025 / 8.0) ** 2 + 0.025 ** 2)
    assert 0.5 * d9 < dists[THETAS.index(8.0)] < 1.2 * d9


def test_batched_equals_one_by_one(batch):
    """evaluate on a batch is jit(vmap(predict)); one setting alone is jit(predict)."""
    one = macro.evaluate(Config(), CASES["fig5b"])
    assert np.ndim(one["tasks_per_min"]) == 0
    for k in macro.METRICS:
        assert float(one[k]) == pytest.approx(batch["fig5b"][k], rel=1e-4, abs=1e-6), k


def test_agrees_with_cached_simulation(batch):
    """Within 15 % of the simulation's mean N/T (40 runs x 180 s, seed 0, default Config)
    on settings the fit did not use; docs/macroscopic.md has the full table."""
    path = DATA / "macro_sim_paper_default.csv"
    if not path.exists():
        pytest.skip("cached simulation table missing (benchmarks/macro_simtable.py)")
    sim = pd.read_csv(path).groupby("label").mean(numeric_only=True)
    for name in ("fig3a", "fig3b", "fig5b", "fig7b", "fig9a"):
        s, m = sim.loc[name], batch[name]
        assert abs(m["tasks_per_min"] / s.tasks_per_min - 1) < 0.15, (name, m["tasks_per_min"], s.tasks_per_min)
        # the documented state-fraction errors (docs/macroscopic.md): S2 short by up to
        # 0.16, S3 over by up to 0.11, S1 within 0.08
        for k, tol in (("frac_s1", 0.1), ("frac_s2", 0.17), ("frac_s3", 0.12)):
            assert abs(m[k] - s[k]) < tol, (name, k, m[k], s[k])


def test_fixed_threshold_ranks_deterministic_thresholds_like_the_simulation(batch):
    """The simulation's theta grid at n = inf: N/T falls steeply from theta = 8 to 16
    (robots stranded without a visible event); the model shows the same fall."""
    assert batch["theta=16"]["tasks_per_min"] < 0.5 * batch["theta=8"]["tasks_per_min"]
    assert batch["theta=24"]["tasks_per_min"] < batch["theta=16"]["tasks_per_min"]
    assert batch["theta=16"]["frac_s1"] > 0.8 > batch["theta=4"]["frac_s1"]


def test_one_robot_theta_zero_is_the_travel_and_process_rate():
    """One robot, no rivals, loss_rate 0, theta = 0 and n = inf: every visible event is a
    choice, so N/T is the renewal rate 60 / (search + trip + processing) of its mean
    stage times, read from the model's own rates."""
    cfg = Config(n_robots=1, horizon_s=1200.0)
    opt = macro.Options(loss_rate=0.0)
    p = Params(theta=0.0)
    geo = macro.geometry(cfg, opt.positions)

    @jax.jit
    def run(p):
        kin = macro.kinematics(cfg, p)
        tab = macro.tables(cfg, p, geo, kin.n_view)
        s = macro.search(cfg, p, geo, tab, p.theta, p.theta, 1.0, kin.t_scan)
        return macro.predict(cfg, p, opt), kin, s

    m, kin, s = run(p)
    assert float(s.p_find) > 0.999
    tau_a = float(s.t_find) + (1 - float(s.p_find)) * float(kin.t_scan)
    trip = (float(s.dist) - float(kin.d_arrive)) / float(kin.v2)
    cycle = tau_a + trip + float(kin.tau3)
    assert float(kin.tau3) == pytest.approx(120 * 0.064)
    # the transient of the first cycle (starts in S1) costs at most one cycle in 1200 s
    assert float(m["tasks_per_min"]) == pytest.approx(60.0 / cycle, rel=0.03)
    assert float(m["frac_s3"]) == pytest.approx(float(kin.tau3) / cycle, rel=0.03)


def _nt_of_theta(cfg):
    def nt(theta):
        leaves, tree = jax.tree_util.tree_flatten(Params(steepness=10.0))
        leaves[0] = theta                     # PARAM_NAMES[0] is theta
        return macro.predict(cfg, jax.tree_util.tree_unflatten(tree, leaves))["tasks_per_min"]
    return nt


def test_differentiable_in_params():
    """d(N/T)/d(theta) by forward mode is finite and matches a finite difference (sigmoid
    rule, 30 s horizon)."""
    nt = _nt_of_theta(Config(horizon_s=30.0))
    f = jax.jit(lambda t: jax.jvp(nt, (t,), (jnp.ones_like(t),)))
    v, g = (float(x) for x in f(jnp.float32(8.0)))
    fd = (float(f(jnp.float32(8.25))[0]) - float(f(jnp.float32(7.75))[0])) / 0.5
    assert math.isfinite(g) and g != 0.0 and v > 0
    assert g == pytest.approx(fd, rel=0.2, abs=0.05)


@pytest.mark.slow
def test_reverse_mode_gradient_matches_forward_mode():
    nt = _nt_of_theta(Config(horizon_s=30.0))
    t = jnp.float32(8.0)
    g_rev = float(jax.jit(jax.grad(nt))(t))
    g_fwd = float(jax.jvp(nt, (t,), (jnp.float32(1.0),))[1])
    assert g_rev == pytest.approx(g_fwd, rel=1e-3, abs=1e-5)


def test_bad_inputs_are_refused():
    with pytest.raises(TypeError, match="params must be"):
        macro.evaluate(Config(), {"theta": 5})
    with pytest.raises(ValueError, match="step_s"):
        macro.Options(step_s=0.0)
    with pytest.raises(ValueError, match="positions"):
        macro.Options(positions=0)
    with pytest.raises(ValueError, match="metric"):
        macro.objective(Config(), "workload")
    with pytest.raises(ValueError, match="spawn_side_share"):
        macro.evaluate(Config(), Params(spawn_side_share=0.9))


def test_trajectory_is_a_distribution_over_time():
    tr = macro.trajectory(Config(), CASES["fig3a"])
    x = np.stack([tr[c] for c in macro.COMPARTMENTS], axis=-1)
    assert np.all(x >= -1e-6)
    np.testing.assert_allclose(x.sum(-1), 1.0, atol=1e-4)
    assert tr["s1"][0] > 0.5 and np.all(np.diff(tr["tasks"]) >= -1e-6)


@pytest.mark.slow
def test_validation_table_meets_its_stated_errors(tmp_path):
    """The full validation (benchmarks/macro_validate.py) on the cached tables meets the
    issue's targets on the paper's 18 settings, seed 0 and the hold-out seed 1: fixed
    thresholds (fig3a-f) within 10 %, the others within 20 %, Spearman >= 0.8."""
    import subprocess
    import sys
    from scipy.stats import spearmanr
    root = Path(__file__).resolve().parent.parent
    # written beside the test, not over the committed record in benchmarks/data
    out = tmp_path / "macro_validation.csv"
    subprocess.run([sys.executable, str(root / "benchmarks" / "macro_validate.py"), "--no-figures",
                    "--out", str(out)], check=True, cwd=root, capture_output=True)
    t = pd.read_csv(out)
    for part in ("paper_default", "paper_default_seed1"):
        sub = t[t.part == part]
        assert len(sub) == 18
        fixed = sub.label.str.startswith("fig3")
        assert sub[fixed].err_pct.abs().max() < 10, sub[["label", "err_pct"]]
        assert sub[~fixed].err_pct.abs().max() < 20, sub[["label", "err_pct"]]
        assert spearmanr(sub.sim_tasks_per_min, sub.macro_tasks_per_min).correlation >= 0.8
