"""Threshold response, colour choice, adaptation and specialisation."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxswarm import Config, Params, policy

CFG = Config(n_robots=2, n_events=3, horizon_s=3.2)


def P(s, theta, n):
    return np.asarray(policy.response_probability(jnp.float32(s), jnp.float32(theta),
                                                  jnp.float32(n)))


# --- response ------------------------------------------------------------------------

def test_deterministic_step_at_theta():
    assert P(5.0, 5.0, math.inf) == 0.0          # sigma > theta, strictly
    assert P(5.001, 5.0, math.inf) == 1.0
    assert P(4.999, 5.0, math.inf) == 0.0
    assert P(52.0, 5.0, math.inf) == 1.0
    assert P(0.0, 0.0, math.inf) == 0.0


def test_sigmoid_matches_formula_where_it_is_representable():
    for s, th, n in [(3, 5, 10), (5, 5, 30), (6, 5, 10), (8, 5, 2), (4.5, 8, 1)]:
        expect = s**n / (th**n + s**n)
        assert P(s, th, n) == pytest.approx(expect, rel=1e-5, abs=1e-7)


def test_sigmoid_extreme_values_are_finite():
    # the paper's n = 30 with a full-row stimulus: 52^30 overflows float32 naively
    p = P(52.0, 5.0, 30.0)
    assert np.isfinite(p) and p > 1 - 1e-6
    assert P(1.0, 8.0, 30.0) < 1e-20
    assert P(5.0, 5.0, 30.0) == pytest.approx(0.5)


def test_response_never_nan_or_inf_over_a_grid():
    s = jnp.asarray([0.0, 1e-30, 1e-6, 0.5, 3.0, 5.0, 8.0, 52.0, 1e6, 1e30, 3e38], jnp.float32)
    th = jnp.asarray([0.0, 1e-6, 3.0, 5.0, 8.0, 52.0, 1e6, 1e30], jnp.float32)
    n = jnp.asarray([1e-3, 0.5, 1.0, 10.0, 30.0, 1e3, 1e6, 1e30, jnp.inf], jnp.float32)
    S, T, N = jnp.meshgrid(s, th, n, indexing="ij")
    p = np.asarray(policy.response_probability(S, T, N))
    assert np.all(np.isfinite(p)) and np.all((p >= 0) & (p <= 1))
    assert np.all(p[0] == 0)                      # a zero stimulus never responds
    # monotone in the stimulus for every threshold and steepness
    assert np.all(np.diff(p, axis=0) >= -1e-6)


# --- choice --------------------------------------------------------------------------

def _choose(rule, probability, stimulus, seed=0):
    cfg = CFG.replace(choice=rule)
    return np.asarray(policy.choose(cfg, jax.random.PRNGKey(seed), jnp.asarray(probability),
                                    jnp.asarray(stimulus)))


def test_unbiased_choice_takes_largest_passing_stimulus():
    n = 200
    pick = _choose("unbiased", np.ones((n, 3), np.float32), np.tile([10.0, 30.0, 20.0], (n, 1)))
    assert np.all(pick == 1)
    pick = _choose("unbiased", np.tile([1.0, 0.0, 1.0], (n, 1)).astype(np.float32),
                   np.tile([10.0, 30.0, 20.0], (n, 1)))
    assert np.all(pick == 2)                      # green did not pass
    pick = _choose("unbiased", np.zeros((n, 3), np.float32), np.full((n, 3), 30.0))
    assert np.all(pick == -1)


def test_ordered_choice_biases_red_unbiased_does_not():
    n = 60000
    prob = np.full((n, 3), 0.5, np.float32)
    stim = np.full((n, 3), 20.0, np.float32)      # equal stimuli: ties
    freq = lambda pick: np.asarray([np.mean(pick == c) for c in (-1, 0, 1, 2)])
    ordered = freq(_choose("ordered", prob, stim))
    unbiased = freq(_choose("unbiased", prob, stim))
    # ordered: one draw u, red if u < .5, else green if u < .5 (never), ...: all red
    np.testing.assert_allclose(ordered, [0.5, 0.5, 0, 0], atol=0.01)
    # unbiased: each colour its own draw; none passes with 1/8; ties at random
    np.testing.assert_allclose(unbiased, [0.125, 0.875 / 3, 0.875 / 3, 0.875 / 3], atol=0.01)


def test_ordered_choice_with_different_probabilities():
    n = 60000
    prob = np.tile([0.2, 0.6, 0.9], (n, 1)).astype(np.float32)
    pick = _choose("ordered", prob, np.full((n, 3), 20.0, np.float32))
    # u < .2 red; .2 <= u < .6 green; .6 <= u < .9 blue; else none
    got = [np.mean(pick == c) for c in (0, 1, 2, -1)]
    np.testing.assert_allclose(got, [0.2, 0.4, 0.3, 0.1], atol=0.01)


# --- adaptation and specialisation ----------------------------------------------------

def test_thresholds_fall_by_delta_per_search_step_to_the_floor():
    params = Params(theta=5.0, delta_theta=0.1, lost_threshold=3.0)
    th = jnp.full((2, 3), 5.0)
    searching = jnp.asarray([True, False])
    history = []
    for _ in range(30):
        th = policy.adapt_search(params, th, searching)
        history.append(np.asarray(th))
    h = np.stack(history)
    np.testing.assert_allclose(h[:10, 0, 0], 5.0 - 0.1 * np.arange(1, 11), atol=1e-5)
    assert np.all(h[:, 0] >= 3.0 - 1e-6) and np.allclose(h[-1, 0], 3.0)
    assert np.all(h[:, 1] == 5.0)                 # not searching: unchanged


def test_fixed_thresholds_do_not_adapt():
    params = Params(theta=5.0, delta_theta=0.0)
    th = jnp.full((2, 3), 5.0)
    assert np.all(np.asarray(policy.adapt_search(params, th, jnp.asarray([True, True]))) == 5.0)
    done = jnp.asarray([[1, 0, 0], [0, 2, 0]])
    assert np.all(np.asarray(policy.adapt_task(params, th, done)) == 5.0)


def test_fixed_thresholds_below_the_floor_stay_fixed():
    # no rule moves a fixed threshold, not even the floor
    params = Params(theta=2.0, delta_theta=0.0, lost_threshold=3.0)
    th = jnp.full((1, 3), 2.0)
    assert np.all(np.asarray(policy.adapt_task(params, th, jnp.asarray([[1, 0, 0]]))) == 2.0)


def test_thresholds_rise_by_one_after_a_task():
    params = Params(theta=5.0, delta_theta=0.01)
    th = jnp.asarray([[3.0, 4.0, 6.0], [5.0, 5.0, 5.0]])
    out = np.asarray(policy.adapt_task(params, th, jnp.asarray([[0, 1, 0], [0, 0, 0]])))
    np.testing.assert_allclose(out[0], [4.0, 5.0, 7.0])   # colour-blind: every colour
    np.testing.assert_allclose(out[1], [5.0, 5.0, 5.0])   # no task: unchanged
    out = np.asarray(policy.adapt_task(params, th, jnp.asarray([[2, 0, 0], [0, 0, 0]])))
    np.testing.assert_allclose(out[0], [5.0, 6.0, 8.0])   # two tasks: +2


def test_specialisation_moves_the_right_colours():
    params = Params(theta=5.0, spec_down=1.0, spec_up=2.0)
    th = jnp.full((3, 3), 5.0)
    done = jnp.asarray([[1, 0, 0], [0, 0, 1], [0, 0, 0]])
    out = np.asarray(policy.adapt_task(params, th, done))
    np.testing.assert_allclose(out, [[4, 7, 7], [7, 7, 4], [5, 5, 5]])


def test_specialisation_with_adaptation_and_floor():
    params = Params(theta=5.0, spec_down=0.5, spec_up=0.5, delta_theta=0.01, lost_threshold=3.0)
    th = jnp.asarray([[3.2, 5.0, 5.0]])
    out = np.asarray(policy.adapt_task(params, th, jnp.asarray([[0, 1, 0]])))
    np.testing.assert_allclose(out, [[4.7, 5.5, 6.5]], atol=1e-5)  # +1 all, -0.5/+0.5
    params = Params(theta=5.0, spec_down=3.0, spec_up=0.0, lost_threshold=3.0)
    out = np.asarray(policy.adapt_task(params, jnp.asarray([[4.0, 5.0, 5.0]]),
                                       jnp.asarray([[1, 0, 0]])))
    np.testing.assert_allclose(out, [[3.0, 5.0, 5.0]])     # never below the floor


def test_thresholds_never_below_floor_random_sequence():
    params = Params(theta=5.0, delta_theta=0.1, spec_down=1.0, spec_up=0.5, lost_threshold=3.0)
    key = jax.random.PRNGKey(1)
    th = jnp.full((4, 3), 5.0)
    for _ in range(100):
        key, k1, k2, k3 = jax.random.split(key, 4)
        th = policy.adapt_search(params, th, jax.random.bernoulli(k1, 0.7, (4,)))
        colour = jax.random.randint(k2, (4,), 0, 3)
        done = (jax.random.bernoulli(k3, 0.1, (4,))[:, None]
                & (colour[:, None] == jnp.arange(3))).astype(jnp.int32)
        th = policy.adapt_task(params, th, done)
        assert float(jnp.min(th)) >= 3.0 - 1e-6
