"""Public strategy: emissions, reception (range, 1/r^2, saturation, normalisation), eq. (1)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm
from mjxswarm import Config, Params, comms

CFG = Config(n_robots=2, n_events=3, horizon_s=3.2)
W = CFG.camera_width


def _rx(params, positions, emission, colour, config=CFG):
    return np.asarray(comms.reception(config, params, jnp.asarray(positions, jnp.float32),
                                      jnp.asarray(emission, jnp.float32),
                                      jnp.asarray(colour, jnp.int32)))


def test_reception_inside_and_outside_range():
    params = Params(comm_range=0.4, saturation=25.0)
    pos = [[0.0, 0.0], [0.3, 0.0], [0.0, -0.5]]          # robot 1 inside, robot 2 outside
    rx = _rx(params, pos, [0.0, 0.5, 0.8], [-1, 1, 2])
    assert rx[0, 1] == pytest.approx((1 / 0.3**2) / 25 * 0.5, rel=1e-5)
    assert rx[0, 0] == 0 and rx[0, 2] == 0                # 0.5 m > 0.4 m: not heard
    # robot 0 is silent (S1): nobody hears colour -1
    assert rx[1].tolist() == [0, 0, 0]
    # a wider range hears robot 2
    rx = _rx(params.replace(comm_range=0.6), pos, [0.0, 0.5, 0.8], [-1, 1, 2])
    assert rx[0, 2] == pytest.approx((1 / 0.25) / 25 * 0.8, rel=1e-5)


def test_reception_saturates_and_clips_to_one():
    params = Params(comm_range=0.4, saturation=25.0)
    # 0.1 m: 1/r^2 = 100 > 25, capped: strength 1, reception = the emission
    rx = _rx(params, [[0, 0], [0.1, 0], [0.05, 0.05]], [0.0, 0.6, 0.0], [-1, 0, -1])
    assert rx[0, 0] == pytest.approx(0.6) and rx[2, 0] == pytest.approx(0.6)
    # two saturated neighbours of one colour: sum 1.2 clipped to 1
    rx = _rx(params, [[0, 0], [0.1, 0], [-0.1, 0]], [0.0, 0.6, 0.6], [-1, 0, 0])
    assert rx[0, 0] == pytest.approx(1.0)
    # neighbours do not hear themselves
    assert rx[1, 0] == pytest.approx((1 / 0.04) / 25 * 0.6, rel=1e-5)


def test_reception_separates_colours():
    params = Params(comm_range=0.4)
    rx = _rx(params, [[0, 0], [0.1, 0], [0, 0.1]], [0.0, 0.3, 0.7], [-1, 2, 1])
    np.testing.assert_allclose(rx[0], [0.0, 0.7, 0.3], rtol=1e-5)


def test_eq1_with_neighbours_inside_and_outside():
    params = Params(alpha=1.0, beta=0.1, comm_range=0.4)
    pos = [[0.0, 0.0], [0.3, 0.0], [0.0, -0.5]]
    rx = comms.reception(CFG, params, jnp.asarray(pos, jnp.float32),
                         jnp.asarray([0.0, 0.5, 0.8]), jnp.asarray([-1, 1, 2]))
    sigma = jnp.asarray([[30.0, 30.0, 30.0]] * 3)
    out = np.asarray(comms.modulate(CFG, params, sigma, rx))
    r = (1 / 0.09) / 25 * 0.5
    # sigma_new = W * (sigma / W * (1 + beta) - alpha * R)
    np.testing.assert_allclose(out[0], [33.0, W * (30 / W * 1.1 - r), 33.0], rtol=1e-5)
    np.testing.assert_allclose(out[2], [33.0, 33.0, 33.0], rtol=1e-5)  # hears nobody


def test_eq1_never_negative():
    params = Params(alpha=1.0, beta=0.1)
    out = comms.modulate(CFG, params, jnp.asarray([[5.0, 0.0, 52.0]]), jnp.asarray([[1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(np.asarray(out), [[0.0, 0.0, 52 * 0.1]], atol=1e-4)


def test_private_strategy_leaves_stimuli_unchanged():
    params = Params(alpha=0.0, beta=0.0)
    sigma = jnp.arange(W + 1, dtype=jnp.float32).reshape(1, -1)[:, :W + 1]
    out = comms.modulate(CFG, params, sigma, jnp.ones_like(sigma))
    assert np.array_equal(np.asarray(out), np.asarray(sigma))     # exactly, every pixel count


def test_neighbour_emission_suppresses_choice_in_a_step():
    """A searching robot that sees a red event near a saturated red emitter does not pick
    it with alpha = 1 (its modulated stimulus falls to 0), and does without comms."""
    state = mjxswarm.reset(CFG, Params(), jax.random.PRNGKey(0))
    pose = jnp.asarray([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]], jnp.float32)
    ev = jnp.asarray([[0.3, 0.0], [-0.7, -0.7], [-0.7, 0.7]], jnp.float32)
    state = state._replace(pose=pose, physics=pose, events_xy=ev,
                           events_colour=jnp.asarray([0, 1, 1], jnp.int32),
                           fsm=jnp.asarray([0, 1], jnp.int32), chosen=jnp.asarray([-1, 0]),
                           emission=jnp.asarray([0.0, 1.0], jnp.float32))
    step = jax.jit(mjxswarm.step, static_argnums=0)
    public = Params(theta=2.0, alpha=1.0, beta=0.1)
    _, info = step(CFG, public, state)
    assert float(info.stimulus[0, 0]) > 2.0
    assert float(info.stimulus_mod[0, 0]) == 0.0
    assert int(info.fsm[0]) == 0                                  # stays searching
    _, info = step(CFG, Params(theta=2.0), state)
    assert int(info.fsm[0]) == 1 and int(info.chosen[0]) == 0     # private: goes for red
