"""IR proximity: the Webots look-up table, walls and robots seen at the right sensor,
events not seen."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm
from mjxswarm import Config, Params, sensing
from mjxswarm.config import IR_HEADINGS, IR_LUT_DISTANCE, IR_LUT_VALUE

CFG = Config(n_robots=2, n_events=3, horizon_s=3.2)
R = CFG.robot_radius
HALF = CFG.arena_size / 2
FREE = IR_LUT_VALUE[-1]


def test_lut_values_at_knots():
    got = np.asarray(sensing.lut_reading(jnp.asarray(IR_LUT_DISTANCE, jnp.float32)))
    np.testing.assert_allclose(got, IR_LUT_VALUE, rtol=0, atol=0.05)


def test_lut_interpolates_linearly_and_clamps():
    mids = (np.asarray(IR_LUT_DISTANCE[:-1]) + np.asarray(IR_LUT_DISTANCE[1:])) / 2
    expect = np.interp(mids, IR_LUT_DISTANCE, IR_LUT_VALUE)
    got = np.asarray(sensing.lut_reading(jnp.asarray(mids, jnp.float32)))
    np.testing.assert_allclose(got, expect, atol=0.05)
    far = np.asarray(sensing.lut_reading(jnp.asarray([0.07, 0.1, 1.0, 2.3, 1e6, np.inf],
                                                     jnp.float32)))
    np.testing.assert_allclose(far, FREE, atol=1e-3)     # clamped beyond the last knot
    assert float(sensing.lut_reading(jnp.float32(-0.01))) == pytest.approx(4095.0)


def _ir(poses):
    return np.asarray(sensing.ir_readings(CFG, jnp.asarray(poses, jnp.float32)))


def test_free_space_reads_the_table_end():
    ir = _ir([[0.0, 0.0, 0.3], [0.5, 0.5, 2.0]])
    np.testing.assert_allclose(ir, FREE, atol=1e-3)


@pytest.mark.parametrize("gap", [0.005, 0.02, 0.05])
def test_wall_ahead_seen_by_front_sensors(gap):
    x = HALF - R - gap                         # body rim `gap` from the +x wall
    ir = _ir([[x, 0.0, 0.0], [-0.5, -0.5, 0.0]])[0]
    # ps0 (-0.30) and ps7 (+0.30): one ray from the rim at that heading to the wall
    dist = (HALF - (x + R * math.cos(0.3))) / math.cos(0.3)
    expect = np.interp(dist, IR_LUT_DISTANCE, IR_LUT_VALUE)
    assert ir[0] == pytest.approx(expect, abs=1.0)
    assert ir[7] == pytest.approx(expect, abs=1.0)
    assert ir[0] > FREE + 10
    # rear and side sensors see free space
    np.testing.assert_allclose(ir[[2, 3, 4, 5]], FREE, atol=1e-3)


def test_robot_on_the_left_seen_by_left_sensor():
    # observer facing +x; another robot 1 cm beyond its left rim (CCW side, +y)
    gap = 0.01
    ir = _ir([[0.0, 0.0, 0.0], [0.0, 2 * R + gap, 0.0]])[0]
    left = IR_HEADINGS.index(1.57)            # ps5
    right = IR_HEADINGS.index(-1.57)          # ps2
    # ps5 points almost straight at the other centre: distance ~ the gap
    assert ir[left] == pytest.approx(np.interp(gap, IR_LUT_DISTANCE, IR_LUT_VALUE), abs=15)
    assert ir[right] == pytest.approx(FREE, abs=1e-3)
    assert ir[left] == ir.max()


def test_robot_seen_is_symmetric():
    ir = _ir([[0.0, 0.0, 0.0], [0.0, 2 * R + 0.01, 0.0]])
    # the other robot, facing the same way, sees the observer on its right (ps2)
    assert ir[1, IR_HEADINGS.index(-1.57)] == pytest.approx(ir[0, IR_HEADINGS.index(1.57)], abs=1)


def test_events_are_not_seen():
    """A robot processing with an event right in front of it drives straight: no
    avoidance turn, as events are not obstacles."""
    params = Params()
    state = mjxswarm.reset(CFG, params, jax.random.PRNGKey(0))
    pose = jnp.asarray([[0.0, 0.0, 0.0], [-0.5, -0.5, 0.0]], jnp.float32)
    events_xy = jnp.asarray([[R + 0.03, 0.0], [0.0, R + 0.03], [0.0, -R - 0.03]], jnp.float32)
    state = state._replace(pose=pose, physics=pose, events_xy=events_xy,
                           fsm=jnp.asarray([2, 2], jnp.int32), chosen=jnp.asarray([0, 0]),
                           timer=jnp.asarray([50, 50], jnp.int32))
    _, info = jax.jit(mjxswarm.step, static_argnums=0)(CFG, params, state)
    wheels = np.asarray(info.wheels)
    np.testing.assert_allclose(wheels[0], [params.process_speed] * 2, atol=0.1)
    np.testing.assert_allclose(_ir(pose)[0], FREE, atol=1e-3)
