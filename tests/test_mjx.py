"""MuJoCo MJX backend: the MJCF model, free motion, contacts, and agreement with planar."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm
import mjxswarm._gl
from mjxswarm import Config, Params, presets
from mjxswarm.compare import agreement
from mjxswarm.physics import backend, planar
from mjxswarm.physics import mjx as P

mjxswarm._gl.default_gl()  # before the first import of mujoco, as the package itself does
pytest.importorskip("mujoco.mjx")

MJX = Config(backend="mjx")


def test_backend_selected_by_config():
    assert backend(MJX) is P


def test_model_has_planar_robots_cameras_and_events():
    import mujoco
    c = Config(n_robots=3, n_events=4)
    m = P.mj_model(c)
    assert (m.nq, m.nv, m.nu, m.nmocap) == (9, 9, 9, 4)
    assert m.opt.timestep == pytest.approx(c.dt / c.mjx_substeps)
    assert m.body_mass[1] == pytest.approx(P.ROBOT_MASS)
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "cam1")
    # fovy (vertical, degrees) gives the 0.84 rad horizontal field of view at 52 x 39 px
    f = (c.camera_height / 2) / math.tan(math.radians(m.cam_fovy[cam]) / 2)
    assert 2 * math.atan(c.camera_width / 2 / f) == pytest.approx(c.camera_fov, rel=1e-6)
    assert m.cam_pos[cam] == pytest.approx([c.camera_offset, 0.0, c.camera_z])
    # only robots' collision spheres and the walls take part in collisions
    colliding = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
                 for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    assert colliding == {"collide0", "collide1", "collide2", "wall_px", "wall_nx", "wall_py", "wall_ny"}
    # the physics model leaves the (never colliding) events out
    assert P.mjx_model(c).nmocap == 0


def test_init_rejects_wrong_pose_shape():
    with pytest.raises(ValueError, match="pose"):
        P.init(MJX, jnp.zeros((MJX.n_robots + 1, 3)))
    with pytest.raises(ValueError, match="iterations"):
        P.Tuning(iterations=0)


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_same_config_traced_twice():
    """The cached model is built outside any trace: a second compilation of the same
    Config (another batch size) must not meet a leaked tracer."""
    c = Config(backend="mjx", n_robots=2, n_events=3, horizon_s=0.32)
    for runs in (1, 2):
        df = mjxswarm.simulate(c, Params(), runs=runs, seed=0)
        assert len(df) == runs and np.all(np.isfinite(df.distance_m))


def test_free_robots_follow_the_planar_arc():
    """Away from walls and each other, MJX robots drive the same arcs as the exact planar
    integration: within 1 mm and 1 mrad after 1 s of changing wheel commands."""
    c = MJX.replace(n_robots=3)
    pose = jnp.array([[-0.4, -0.3, 0.2], [0.0, 0.3, 2.0], [0.4, -0.2, -1.5]], jnp.float32)
    wheels = jax.random.uniform(jax.random.PRNGKey(3), (16, 3, 2), minval=0.0, maxval=1000.0)

    @jax.jit
    def both(pose, wheels):
        def body(carry, w):
            ph, pp = carry
            ph, pm = P.step(c, ph, w)
            pp, _ = planar.step(c, pp, w)
            return (ph, pp), (pm, pp)
        return jax.lax.scan(body, (P.init(c, pose), pose), wheels)[1]

    pm, pp = both(pose, wheels)
    err_xy = np.max(np.abs(np.asarray(pm[..., :2] - pp[..., :2])))
    err_h = np.max(np.abs(np.asarray(mjxswarm.geometry.wrap_angle(pm[..., 2] - pp[..., 2]))))
    assert err_xy < 1e-3 and err_h < 1e-3, (err_xy, err_h)
    assert np.max(np.abs(np.asarray(pm[-1, :, :2] - pose[:, :2]))) > 0.05  # they did move


def _crowd(c, steps, seed=0):
    """Robots steering at full speed into the arena centre and into a wall: worst-case
    pushing. Returns poses (T, R, 3)."""
    pose = mjxswarm.reset(c.replace(backend="planar"), Params(), jax.random.PRNGKey(seed)).pose

    @jax.jit
    def run(pose):
        def body(carry, t):
            ph, p = carry
            # first half: everyone to the centre; second half: everyone to the +x wall
            gx = jnp.where(t < steps // 2, 0.0, 1.0)
            err = mjxswarm.geometry.wrap_angle(jnp.arctan2(-p[:, 1], gx - p[:, 0]) - p[:, 2])
            turn = jnp.clip(400.0 * err, -400.0, 400.0)
            w = jnp.clip(jnp.stack([900.0 - turn, 900.0 + turn], -1), -1000, 1000)
            ph, p = P.step(c, ph, w)
            return (ph, p), p
        return jax.lax.scan(body, (P.init(c, pose), pose), jnp.arange(steps))[1]

    return np.asarray(run(pose))


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_contacts_keep_robots_apart_and_inside():
    c = MJX
    poses = _crowd(c, 300)
    xy = poses[..., :2]
    d = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=-1) + np.eye(c.n_robots) * 9
    overlap = np.max(2 * c.robot_radius - d)
    beyond = np.max(np.abs(xy)) - (c.arena_size / 2 - c.robot_radius)
    assert overlap < 2e-3, f"robots overlap by {overlap * 1e3:.2f} mm"
    assert beyond < 2e-3, f"a robot sinks {beyond * 1e3:.2f} mm into a wall"
    assert overlap > -1e-3, "the crowd never touched: the test lost its point"
    assert beyond > -1e-3, "no robot reached the wall: the test lost its point"


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_mjx_simulation_keeps_bounds():
    """A whole (short) simulated run on MJX: robots stay inside, overlaps under 2 mm."""
    c = MJX.replace(horizon_s=20.0)
    ro = mjxswarm.rollout(c, presets.get("fig3a").params, mjxswarm.run_key(0, 0, 1))
    xy = np.asarray(ro.trajectory.pose[..., :2])
    d = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=-1) + np.eye(c.n_robots) * 9
    assert np.max(2 * c.robot_radius - d) < 2e-3
    assert np.max(np.abs(xy)) < c.arena_size / 2 - c.robot_radius + 2e-3
    assert ro.metrics["distance_m"] > 0.5          # the robots did drive about


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_backends_agree_reduced():
    """CI version of the backend agreement (docs/mjx.md has the 40-run, 180 s one):
    16 runs of 60 s for fig3a, fig5b and fig9a; every mean differs by less than 2.5
    combined standard errors (2 in the full check; the margin keeps this short, seeded
    check from sitting on the edge), and tasks/min by less than 25 %."""
    table = agreement(MJX.replace(horizon_s=60.0), runs=16, seed=7)
    print(table.to_string())
    assert np.all(np.abs(table.z) < 2.5), table.to_string()
    tpm = table[table.metric == "tasks_per_min"]
    assert np.all(np.abs(tpm["diff"]) < 0.25 * tpm["planar"]), table.to_string()
    assert np.all(tpm.planar > 0) and np.all(tpm.mjx > 0)


@pytest.mark.slow
def test_backends_agree_full():
    """The issue's check: 40 runs of 180 s each; means within 2 combined standard errors."""
    table = agreement(MJX, runs=40, seed=0)
    print(table.to_string())
    assert np.all(np.abs(table.z) < 2.0), table.to_string()


def test_large_swarm_model_caps_robot_pairs():
    """Issue 17: the MJCF is generated for any robot count; from 8 robots MJX's broad
    phase keeps the 3 n nearest robot pairs (`max_geom_pairs`), so the contact rows grow
    as n, not n^2; the 5-robot model has no cap (its program is unchanged)."""
    from mujoco.mjx._src.collision_driver import make_condim
    small = P.mj_model(Config(), P.TUNING, False)
    assert "max_geom_pairs" not in P.mjcf(Config()) and len(make_condim(small)) == 10 + 5 * 4
    n = 50
    c = Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5))
    m = P.mj_model(c, P.TUNING, False)
    assert (m.nq, m.nu) == (3 * n, 3 * n)
    assert P.max_geom_pairs(n) == 3 * n and 'name="max_geom_pairs" data="150"' in P.mjcf(c)
    assert len(make_condim(m)) == 3 * n + 4 * n       # robot pairs + robot-wall pairs
    assert P.mjx_model(c).nmocap == 0


@pytest.mark.slow   # MJX at 50 robots: ~10 min on the 2-core CPU
def test_backends_agree_at_fifty_robots():
    """The backend agreement at 50 robots (constant density, camera_range 1 m, the planar
    backend on the neighbour grid, MJX with its capped broad phase): 8 runs of 20 s of
    fig3a and fig9a; every mean within 2.5 combined standard errors (as the 5-robot
    reduced check), tasks/min within 25 %."""
    n = 50
    c = MJX.replace(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5),
                    camera_range=1.0, horizon_s=20.0)
    table = agreement(c, names=("fig3a", "fig9a"), runs=8, seed=7)
    print(table.to_string())
    assert np.all(np.abs(table.z) < 2.5), table.to_string()
    tpm = table[table.metric == "tasks_per_min"]
    assert np.all(np.abs(tpm["diff"]) < 0.25 * tpm["planar"]), table.to_string()
    assert np.all(tpm.planar > 0) and np.all(tpm.mjx > 0)
