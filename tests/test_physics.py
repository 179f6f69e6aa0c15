"""Planar physics: exact arcs, contacts resolved, robots inside the arena, no overlap."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm
from mjxswarm import Config, presets
from mjxswarm.physics import planar

CFG = Config(n_robots=2, n_events=3, horizon_s=3.2)
HALF = CFG.arena_size / 2
R = CFG.robot_radius


def _check_poses(config, poses, tol=1e-3):
    """poses (T, R, 3): inside the walls, pairwise centre distance >= 2r - tol."""
    lim = config.arena_size / 2 - config.robot_radius
    assert np.all(np.abs(poses[..., :2]) <= lim + 1e-5), np.abs(poses[..., :2]).max()
    d = np.linalg.norm(poses[:, :, None, :2] - poses[:, None, :, :2], axis=-1)
    n = poses.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    worst = d.min()
    assert worst >= 2 * config.robot_radius - tol, (2 * config.robot_radius - worst)
    return worst


def test_straight_drive_and_spin():
    pose = jnp.asarray([[0.0, 0.0, 0.0], [0.5, 0.5, math.pi / 2]], jnp.float32)
    wheels = jnp.asarray([[500.0, 500.0], [200.0, -200.0]], jnp.float32)
    _, new = planar.step(CFG, pose, wheels)
    new = np.asarray(new)
    v = 500 * 2 * math.pi / 1000 * CFG.wheel_radius
    np.testing.assert_allclose(new[0], [v * CFG.dt, 0.0, 0.0], atol=1e-6)
    # spin on the spot, clockwise (left forward, right back)
    omega = -2 * 200 * 2 * math.pi / 1000 * CFG.wheel_radius / CFG.axle
    np.testing.assert_allclose(new[1], [0.5, 0.5, math.pi / 2 + omega * CFG.dt], atol=1e-6)


def test_constant_wheels_trace_an_exact_circle():
    wheels = jnp.asarray([[300.0, 400.0]], jnp.float32)
    cfg = CFG.replace(n_robots=1)
    rim = np.asarray([300.0, 400.0]) * 2 * math.pi / 1000 * cfg.wheel_radius
    v, w = rim.mean(), (rim[1] - rim[0]) / cfg.axle
    radius = v / w                                  # centre at (0, radius) from (0, 0, 0)
    pose = jnp.zeros((1, 3), jnp.float32)
    step = jax.jit(planar.step, static_argnums=0)
    for k in range(1, 41):
        _, pose = step(cfg, pose, wheels)
        t = k * cfg.dt
        expect = [radius * math.sin(w * t), radius * (1 - math.cos(w * t))]
        np.testing.assert_allclose(np.asarray(pose)[0, :2], expect, atol=1e-5)
    assert abs(float(pose[0, 2]) - math.remainder(w * 40 * cfg.dt, 2 * math.pi)) < 1e-4


def test_overlapping_robots_are_pushed_apart_symmetrically():
    xy = jnp.asarray([[0.0, 0.0], [0.05, 0.0]], jnp.float32)
    out = np.asarray(planar.resolve_contacts(CFG, xy))
    assert np.linalg.norm(out[0] - out[1]) == pytest.approx(2 * R, abs=1e-6)
    np.testing.assert_allclose(out.mean(axis=0), [0.025, 0.0], atol=1e-7)  # half each
    # coincident centres separate too
    out = np.asarray(planar.resolve_contacts(CFG, jnp.zeros((2, 2), jnp.float32)))
    assert np.all(np.isfinite(out)) and np.linalg.norm(out[0] - out[1]) > 0


def test_robot_driving_into_a_wall_stays_inside():
    pose = jnp.asarray([[HALF - R - 0.001, 0.0, 0.0], [0.0, 0.0, 0.0]], jnp.float32)
    wheels = jnp.asarray([[1000.0, 1000.0], [0.0, 0.0]], jnp.float32)
    for _ in range(10):
        _, pose = planar.step(CFG, pose, wheels)
    assert float(pose[0, 0]) == pytest.approx(HALF - R, abs=1e-6)


def test_pile_up_against_a_wall_resolves():
    cfg = Config(n_robots=5, n_events=3, horizon_s=3.2)
    # five robots squeezed into the corner, all overlapping
    xy = jnp.asarray([[0.76, 0.76], [0.74, 0.75], [0.75, 0.72], [0.72, 0.76], [0.73, 0.73]],
                     jnp.float32)
    for _ in range(5):                               # five control steps of projection
        xy = planar.resolve_contacts(cfg, xy)
    poses = np.concatenate([np.asarray(xy), np.zeros((5, 1))], axis=1)[None]
    _check_poses(cfg, poses)


@pytest.fixture(scope="module")
def long_runs():
    """Full 180 s episodes (2812 steps) of the default 5-robot config."""
    cfg = Config()
    out = []
    for name, run in [("fig3a", 0), ("fig3a", 1), ("fig9a", 0), ("fig5a", 0)]:
        r = mjxswarm.rollout(cfg, presets.get(name).params, mjxswarm.run_key(0, 0, run))
        out.append(np.asarray(r.trajectory.pose))
    return cfg, out


def test_long_runs_stay_inside_and_never_overlap(long_runs):
    cfg, runs = long_runs
    for poses in runs:
        assert poses.shape == (2812, 5, 3)
        _check_poses(cfg, poses)


def test_long_runs_move(long_runs):
    cfg, runs = long_runs
    for poses in runs:
        path = np.linalg.norm(np.diff(poses[:, :, :2], axis=0), axis=-1).sum(axis=0)
        assert np.all(path > 1.0)                     # every robot travels metres
