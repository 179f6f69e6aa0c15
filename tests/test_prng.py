"""The CPU plan's written-out Threefry (mjxswarm/prng.py) draws the same bits as jax.random
on the same raw keys: splits, fold_in, bits, uniforms, normals and permutations, batched."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxswarm import execution, prng
from mjxswarm.execution import Plan


def _draws(k):
    a, b, c = jax.random.split(k, 3)
    return (prng.raw(a), jax.random.uniform(b, (5, 3)), jax.random.bits(c, (10, 5), jnp.uint32),
            jax.random.uniform(jax.random.fold_in(c, 1), (5, 2), minval=-1.0, maxval=1.0),
            jax.random.bits(jax.random.split(b)[1], (3,), jnp.uint16),
            jax.random.bits(a, (7,), jnp.uint8),
            jax.random.permutation(a, 25), jax.random.normal(c, (4,)))


def test_unrolled_keys_draw_the_same_bits_as_jax_random():
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(7), i))(
        jnp.arange(64, dtype=jnp.uint32))
    want = jax.jit(jax.vmap(_draws))(keys)

    def unrolled(k):
        with execution.active(Plan(rng="unrolled")):
            key = prng.key(k)
            assert jnp.issubdtype(key.dtype, jax.dtypes.prng_key)
            return _draws(key)
    got = jax.jit(jax.vmap(unrolled))(keys)
    for w, g in zip(want, got):
        assert w.dtype == g.dtype
        np.testing.assert_array_equal(np.asarray(w), np.asarray(g))


def test_portable_plan_keeps_the_raw_key():
    k = jax.random.PRNGKey(3)
    assert prng.key(k) is k                      # Plan() outside any call: rng "jax"
    with execution.active(Plan(rng="unrolled")):
        assert prng.raw(prng.key(k)).dtype == jnp.uint32
    with pytest.raises(ValueError, match="Plan.rng='fast'"):
        Plan(rng="fast")
