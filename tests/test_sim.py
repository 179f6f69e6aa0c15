"""Whole runs: determinism, batching, key derivation, FSM, metrics and output tables."""
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import mjxswarm
from mjxswarm import Config, Params, metrics
from mjxswarm.config import PARAM_NAMES
from mjxswarm.state import S1, S2, S3

# Small but long enough (300 steps) for robots to find and process events.
CFG = Config(n_robots=3, n_events=4, horizon_s=19.2)
SETTINGS = Params.stack([
    Params(theta=5.0),                                            # deterministic, fixed
    Params(theta=8.0, steepness=30.0, delta_theta=0.1),           # sigmoid, adaptive
    Params(theta=5.0, alpha=1.0, beta=0.1, delta_theta=0.01),     # public
])
RUNS = 2
METRIC_COLS = list(metrics.metric_names(CFG))


@pytest.fixture(scope="module")
def batch():
    return mjxswarm.simulate(CFG, SETTINGS, runs=RUNS, seed=7)


def test_simulate_columns_and_rows(batch):
    assert len(batch) == len(SETTINGS) * RUNS
    for col in ["setting", "run", "seed", *PARAM_NAMES, *METRIC_COLS]:
        assert col in batch.columns, col
    assert METRIC_COLS[:10] == ["tasks", "tasks_per_min", "distance_m", "distance_per_task",
                                "one_minus_d_per_n", "frac_s1", "frac_s2", "frac_s3",
                                "specialisation", "workload_gini"]
    assert [f"robot_tasks_{i}" for i in range(3)] == METRIC_COLS[10:13]
    assert [f"robot_tasks_{i}_{c}" for i in range(3) for c in ("red", "green", "blue")
            ] == METRIC_COLS[13:]
    assert batch["setting"].tolist() == [0, 0, 1, 1, 2, 2]
    assert batch["run"].tolist() == [0, 1] * 3
    assert set(batch["seed"]) == {7}
    np.testing.assert_allclose(batch["theta"], [5, 5, 8, 8, 5, 5])
    np.testing.assert_allclose(batch["alpha"], [0, 0, 0, 0, 1, 1])


def test_simulate_metrics_are_consistent(batch):
    minutes = CFG.n_steps * CFG.dt / 60
    np.testing.assert_allclose(batch.tasks_per_min, batch.tasks / minutes, rtol=1e-5)
    np.testing.assert_allclose(batch.distance_per_task,
                               batch.distance_m / np.maximum(batch.tasks, 1), rtol=1e-5)
    np.testing.assert_allclose(batch.one_minus_d_per_n, 1 - batch.distance_per_task, rtol=1e-5)
    robot = batch[[f"robot_tasks_{i}" for i in range(3)]].sum(axis=1)
    assert (robot == batch.tasks).all()
    # per-colour credit adds up to each robot's tasks, and so to N
    for i in range(3):
        colours = batch[[f"robot_tasks_{i}_{c}" for c in ("red", "green", "blue")]].sum(axis=1)
        assert (colours == batch[f"robot_tasks_{i}"]).all()
    assert ((batch.specialisation >= 0) & (batch.specialisation <= 1)).all()
    assert ((batch.workload_gini >= 0) & (batch.workload_gini <= 2 / 3 + 1e-6)).all()
    np.testing.assert_allclose(batch[["frac_s1", "frac_s2", "frac_s3"]].sum(axis=1), 1, atol=1e-5)
    # robots move and process events, and the settings behave differently
    assert (batch.distance_m > 0).all() and batch.tasks.sum() > 0
    assert batch.groupby("setting").distance_m.mean().nunique() == 3


def test_same_seed_same_results(batch):
    again = mjxswarm.simulate(CFG, SETTINGS, runs=RUNS, seed=7)
    pd.testing.assert_frame_equal(batch, again)
    other = mjxswarm.simulate(CFG, SETTINGS, runs=RUNS, seed=8)
    assert not np.array_equal(batch.distance_m, other.distance_m)


def test_batch_of_settings_equals_settings_one_by_one(batch):
    for s in range(len(SETTINGS)):
        alone = mjxswarm.simulate(CFG, SETTINGS[s], runs=RUNS, seed=7, settings=[s])
        mine = batch[batch.setting == s].reset_index(drop=True)
        pd.testing.assert_frame_equal(alone[METRIC_COLS + ["run", "setting"]],
                                      mine[METRIC_COLS + ["run", "setting"]])


def test_run_does_not_depend_on_other_runs_in_batch(batch):
    # runs 1..2 of setting 2 alone: run 1 equals run 1 of the full batch
    shifted = mjxswarm.simulate(CFG, SETTINGS[2], runs=RUNS, seed=7, settings=[2], first_run=1)
    assert shifted.run.tolist() == [1, 2]
    a = shifted[shifted.run == 1][METRIC_COLS].reset_index(drop=True)
    b = batch[(batch.setting == 2) & (batch.run == 1)][METRIC_COLS].reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)


def test_rollout_matches_simulate_row(batch):
    r = mjxswarm.rollout(CFG, SETTINGS[1], mjxswarm.run_key(7, 1, 1))
    row = batch[(batch.setting == 1) & (batch.run == 1)].iloc[0]
    for name in METRIC_COLS:
        assert r.metrics[name] == pytest.approx(row[name], rel=1e-6), name


def test_rollout_trajectory_shapes():
    r = mjxswarm.rollout(CFG, SETTINGS[0], mjxswarm.run_key(7, 0, 0))
    t, n, m, c = CFG.n_steps, CFG.n_robots, CFG.n_events, CFG.n_colours
    tr = r.trajectory
    shapes = dict(pose=(t, n, 3), fsm=(t, n), chosen=(t, n), stimulus=(t, n, c),
                  stimulus_mod=(t, n, c), thresholds=(t, n, c), wheels=(t, n, 2),
                  events_xy=(t, m, 2), events_colour=(t, m), completed=(t,))
    for name, shape in shapes.items():
        assert getattr(tr, name).shape == shape, name
    assert int(np.sum(tr.completed)) == r.metrics["tasks"] == int(r.final.completed)
    assert r.final.t == t
    np.testing.assert_allclose(tr.pose[-1], r.final.pose)
    # stimuli are pixel counts within the row
    s = np.asarray(tr.stimulus)
    assert s.min() >= 0 and s.max() <= CFG.camera_width and np.all(s == np.round(s))


def test_rollout_rejects_a_batch():
    with pytest.raises(ValueError, match="one setting"):
        mjxswarm.rollout(CFG, SETTINGS, mjxswarm.run_key(0, 0, 0))


def test_simulate_rejects_bad_runs():
    with pytest.raises(ValueError, match="runs"):
        mjxswarm.simulate(CFG, SETTINGS, runs=0)


# --- full-length episodes of the default config --------------------------------------

DEFAULT = Config()


@pytest.fixture(scope="module")
def default_runs():
    return [mjxswarm.rollout(DEFAULT, Params(), mjxswarm.run_key(0, 0, r)) for r in range(3)]


def test_default_setting_processes_events(default_runs):
    for r in default_runs:
        assert r.metrics["tasks"] >= 10                 # 180 s, 5 robots: tens of tasks
        assert r.metrics["distance_m"] > 5
        assert sum(r.metrics[f"robot_tasks_{i}"] for i in range(5)) == r.metrics["tasks"]
        assert all(r.metrics[f"frac_s{k}"] > 0.05 for k in (1, 2, 3))


def test_fsm_rules_hold_along_a_run(default_runs):
    p = Params()
    for r in default_runs:
        tr = r.trajectory
        fsm, chosen = np.asarray(tr.fsm), np.asarray(tr.chosen)
        size, mod = np.asarray(tr.stimulus), np.asarray(tr.stimulus_mod)
        # the state that drove step t+1 follows from step t
        for k in range(5):
            f = fsm[:, k]
            # S3 lasts exactly process_steps steps (full stretches, not cut by the horizon);
            # a robot that ends S3 with another task already in reach goes from S1 straight
            # back to S3 within one step, so stretches are whole multiples of it
            edges = np.flatnonzero(np.diff(np.r_[0, (f == S3).astype(int), 0]))
            lengths = edges[1::2] - edges[0::2]
            assert np.all(lengths[:-1] % int(p.process_steps) == 0)
            assert lengths[-1] <= int(p.process_steps)
            # entering S3: the camera stimulus of the chosen colour exceeded the perform threshold
            enter = np.flatnonzero((f[1:] == S3) & (f[:-1] != S3)) + 1
            c = chosen[enter, k]
            assert np.all(c >= 0)
            assert np.all(size[enter, k, c] > p.perform_threshold)
            # S3 returns to search; the recorded state is the one after that step's
            # decision, so a robot that picks a colour at once shows S2
            leave = np.flatnonzero((f[:-1] == S3) & (f[1:] != S3)) + 1
            assert np.all((f[leave] == S1) | (f[leave] == S2))
            # in S2 the chosen colour's stimulus is at or above the lost threshold
            s2 = np.flatnonzero(f == S2)
            assert np.all(mod[s2, k, chosen[s2, k]] >= p.lost_threshold)
            assert np.all(chosen[f == S1, k] == -1)


def test_threshold_far_above_any_stimulus_processes_nothing():
    """Nobody leaves S1 or moves, and no event appears under a robot (respawn avoids
    them), so nothing is processed in any run. (CFG with 3 x 2 runs: the program of the
    module's batch, only the parameters differ.)"""
    far = Params.stack([Params(theta=1000.0)] * len(SETTINGS))
    df = mjxswarm.simulate(CFG, far, runs=RUNS, seed=0)
    assert len(df) == 6
    assert (df["tasks"] == 0).all()
    assert (df["distance_m"] == 0.0).all()                   # spinning on the spot
    assert (df["frac_s1"] == 1.0).all()
    assert (df["one_minus_d_per_n"] == 1.0).all()            # N = 0 counts as N = 1


def test_metrics_with_no_task_count_n_as_one():
    state = mjxswarm.reset(CFG, Params(), jax.random.PRNGKey(0))
    state = state._replace(distance=jnp.asarray([1.0, 0.5, 0.5]), t=jnp.int32(100),
                           state_steps=jnp.asarray([[100, 0, 0]] * 3))
    m = metrics.run_metrics(CFG, state)
    assert float(m["distance_per_task"]) == pytest.approx(2.0)
    assert float(m["one_minus_d_per_n"]) == pytest.approx(-1.0)
    assert float(m["tasks_per_min"]) == 0.0
    state = state._replace(completed=jnp.int32(4))
    m = metrics.run_metrics(CFG, state)
    assert float(m["one_minus_d_per_n"]) == pytest.approx(0.5)
    assert float(m["tasks_per_min"]) == pytest.approx(4 / (100 * 0.064 / 60))


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
@pytest.mark.xla_optimised   # two programs (batch 74 and 3) bit for bit
def test_full_episodes_do_not_depend_on_batch_size():
    """Whole 180 s default runs give the same bits alone as inside a larger, odd-sized
    batch (XLA vectorises differently per batch shape; float sums are order-fixed so
    last-bit differences cannot grow over 2812 steps into different runs)."""
    cfg = Config()
    settings = mjxswarm.presets.batch(["fig3a", "fig9a"])
    big = mjxswarm.simulate(cfg, settings, runs=37, seed=3)
    for s in range(2):
        small = mjxswarm.simulate(cfg, settings[s], runs=3, seed=3, settings=[s], first_run=5)
        mine = big[(big.setting == s) & big.run.between(5, 7)].reset_index(drop=True)
        pd.testing.assert_frame_equal(small[METRIC_COLS], mine[METRIC_COLS])


def test_specialisation_index_and_workload_gini_on_known_tables():
    import jax.numpy as jnp
    from mjxswarm.metrics import specialisation_index, workload_gini
    # each colour by one robot: full specialisation; same proportions: none
    assert float(specialisation_index(jnp.array([[4, 0, 0], [0, 4, 0], [0, 0, 4]]))) == pytest.approx(1.0)
    assert float(specialisation_index(jnp.array([[2, 2, 2], [1, 1, 1], [3, 3, 3]]))) == pytest.approx(0.0, abs=1e-6)
    assert float(specialisation_index(jnp.zeros((3, 3), jnp.int32))) == 0.0
    part = float(specialisation_index(jnp.array([[3, 1, 0], [1, 3, 0], [0, 0, 4]])))
    assert 0.2 < part < 0.9
    assert float(workload_gini(jnp.array([3, 3, 3, 3]))) == 0.0
    assert float(workload_gini(jnp.array([0, 0, 0, 8]))) == pytest.approx(0.75)
    assert float(workload_gini(jnp.array([0, 0, 0]))) == 0.0
