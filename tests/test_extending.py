"""Extension points (docs/extending.md): a user's response rule and stimulus modulation in
Config, the jittable evaluate_fn, batched rollouts, Params built under jit, and simulate
taking presets by name. Tiny configs (3 robots, 3 events, a few seconds)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm as mx
from mjxswarm import presets

TINY = mx.Config(n_robots=3, n_events=3, horizon_s=6.0)


def test_a_response_rule_of_ones_own_drives_the_robots():
    def never(stimulus, threshold, params):   # (R, C) px, (R, C) px -> (R, C) probability
        return jnp.zeros_like(stimulus)

    df = mx.simulate(TINY.replace(response=never), mx.Params(theta=0.5), runs=2, seed=1)
    assert (df.frac_s1 == 1.0).all() and (df.tasks == 0).all()    # nobody ever leaves S1
    default = mx.simulate(TINY, mx.Params(theta=0.5), runs=2, seed=1)
    assert (default.frac_s1 < 1.0).all()                           # the paper's rule does


def test_a_modulation_of_ones_own_replaces_eq_1():
    def blind(stimulus, reception, params):   # (R, C) px, (R, C) in [0, 1] -> (R, C) px
        return stimulus * 0.0

    df = mx.simulate(TINY.replace(modulation=blind), "fig9a", runs=2, seed=1)
    assert (df.frac_s1 == 1.0).all() and list(df.label.unique()) == ["fig9a"]


def test_function_fields_are_validated():
    with pytest.raises(ValueError, match="response=3"):
        mx.Config(response=3)


def test_evaluate_fn_sits_inside_a_users_jit_with_params_built_there():
    # batch 2: `evaluate` below is then the program of the simulate calls above (one compile)
    thetas = np.array([3.0, 12.0], np.float32)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(2, dtype=jnp.uint32))
    f = mx.evaluate_fn(TINY, batch=2)

    @jax.jit
    def objective(theta, keys):      # Params built from traced values, metrics as JAX arrays
        p = mx.Params(theta=theta, steepness=30.0).replace(delta_theta=theta * 0.0)
        out = f(p, keys)
        return out["tasks_per_min"], jnp.mean(out["one_minus_d_per_n"])

    tpm, mean_d = objective(jnp.asarray(thetas), keys)
    want = mx.evaluate(TINY, mx.Params(theta=thetas, steepness=30.0), keys)
    np.testing.assert_array_equal(np.asarray(tpm), want["tasks_per_min"])
    assert isinstance(tpm, jax.Array) and np.isfinite(float(mean_d))


def test_params_are_validated_only_where_values_are_known():
    got = jax.jit(lambda t: mx.Params(theta=t).theta * 2)(jnp.float32(4.0))
    assert float(got) == 8.0
    with pytest.raises(ValueError, match="theta=-1"):
        mx.Params(theta=-1.0)


def test_batched_rollouts_match_single_rollouts():
    params = mx.Params.stack([presets.get("fig3a").params, presets.get("fig5a").params])
    keys = jnp.stack([mx.run_key(0, 0, 0), mx.run_key(0, 1, 0)])
    out = mx.rollouts(TINY, params, keys)
    t, r = TINY.n_steps, TINY.n_robots
    assert out.trajectory.pose.shape == (2, t, r, 3) and out.metrics["tasks"].shape == (2,)
    one = mx.rollout(TINY, params[1], keys[1])
    np.testing.assert_array_equal(np.asarray(out.trajectory.fsm[1]), np.asarray(one.trajectory.fsm))
    assert int(out.metrics["tasks"][1]) == one.metrics["tasks"]


def test_simulate_takes_presets_names_and_lists():
    a = mx.simulate(TINY, ["fig3a", presets.get("fig5a")], runs=1, seed=2)
    assert list(a.label) == ["fig3a", "fig5a"]
    with pytest.raises(TypeError, match="preset name"):
        mx.simulate(TINY, [3], runs=1)
    with pytest.raises(ValueError, match="unknown preset 'fig99'"):
        mx.simulate(TINY, "fig99", runs=1)
