"""The step's random draws with the Threefry-2x32 hash written out (the CPU's form).

JAX's default generator (`threefry2x32`, the raw uint32[2] keys of this package) lowers
its hash on the CPU as a rolled loop of 5 iterations (an XLA while loop, for compile
time); on GPUs it is written out. The rolled loop costs on the CPU: each iteration is a
round trip of the whole counter state through memory and a few kernels of its own,
for every draw of every step (measured: about 15 % of a step at batch 1024,
docs/performance.md). `key(k)` gives the same key as a key of `UNROLLED`, a PRNG
implementation whose split, fold_in and random_bits are JAX's own (partitionable
Threefry, `jax_threefry_partitionable`, the default) with the hash written out as
JAX's non-CPU lowering writes it: the same integer operations, so the same bits for
every draw (tests/test_prng.py compares them with jax.random's), and XLA fuses the 20
rounds into the draw's consumer.

Which form runs is the execution plan's (`Plan.rng`: "unrolled" on CPUs, "jax"
elsewhere, where `key` returns its argument and the program is unchanged).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
import jax.extend.random as _jex_random

from . import execution
from .numerics import materialise

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def _rotate_left(x, d: int):
    return lax.shift_left(x, np.uint32(d)) | lax.shift_right_logical(x, np.uint32(32 - d))


def threefry2x32(k1, k2, x1, x2):
    """The Threefry-2x32 hash of counters (x1, x2) under key words (k1, k2), uint32,
    broadcasting; written out as `jax._src.random.threefry2x32._threefry2x32_lowering`
    with use_rolled_loops=False (the same operations in the same order)."""
    x = [jnp.asarray(x1, jnp.uint32), jnp.asarray(x2, jnp.uint32)]
    ks = [k1, k2, k1 ^ k2 ^ np.uint32(0x1BD11BDA)]
    x[0] = x[0] + ks[0]
    x[1] = x[1] + ks[1]
    for i in range(5):   # 5 groups of 4 rounds, a static unroll
        for r in _ROTATIONS[i % 2]:
            x[0] = x[0] + x[1]
            x[1] = _rotate_left(x[1], r)
            x[1] = x[0] ^ x[1]
        x[0] = x[0] + ks[(i + 1) % 3]
        x[1] = x[1] + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x[0], x[1]


def _iota_2x32(shape):
    from jax._src.random.prng import iota_2x32_shape   # jax's own counters
    if not shape:
        return jnp.zeros((), jnp.uint32), jnp.zeros((), jnp.uint32)
    return iota_2x32_shape(shape)


def _split(key, shape):
    k1, k2 = key[0], key[1]
    counts1, counts2 = _iota_2x32(tuple(shape))
    bits1, bits2 = threefry2x32(k1, k2, counts1, counts2)
    return jnp.stack([bits1, bits2], axis=bits1.ndim)


def _random_bits(key, bit_width, shape):
    if bit_width not in (8, 16, 32, 64):
        raise TypeError("requires 8-, 16-, 32- or 64-bit field width.")
    k1, k2 = key[0], key[1]
    counts1, counts2 = _iota_2x32(tuple(shape))
    bits1, bits2 = threefry2x32(k1, k2, counts1, counts2)
    if bit_width == 64:
        hi, lo = bits1.astype(jnp.uint64), bits2.astype(jnp.uint64)
        return lax.shift_left(hi, jnp.asarray(32, jnp.uint64)) | lo
    if bit_width == 32:
        return bits1 ^ bits2
    return (bits1 ^ bits2).astype({8: jnp.uint8, 16: jnp.uint16}[bit_width])


def _fold_in(key, data):
    # jax: threefry_2x32(key, threefry_seed(uint32 data)), the seed's words (0, data)
    data = jnp.asarray(data, jnp.uint32)
    hi, lo = threefry2x32(key[0], key[1], jnp.zeros((1,), jnp.uint32), data[None])
    return jnp.concatenate([hi, lo])


def _seed(seed):
    return _jex_random.threefry_prng_impl.seed(seed)


UNROLLED = _jex_random.define_prng_impl(
    key_shape=(2,), seed=_seed, split=_split, random_bits=_random_bits, fold_in=_fold_in,
    name="threefry2x32_unrolled", tag="fru")


def key(k: jax.Array) -> jax.Array:
    """k (a raw uint32[2] threefry key) as a key whose draws give the same bits as
    jax.random's on k: a key of `UNROLLED` where the plan says (Plan.rng = "unrolled",
    CPUs), else k itself."""
    if execution.current().rng != "unrolled" or not jax.config.jax_threefry_partitionable:
        return k
    if jnp.issubdtype(k.dtype, jax.dtypes.prng_key):
        return k
    return jax.random.wrap_key_data(k, impl=UNROLLED)


def bits(k: jax.Array, shape: tuple) -> jax.Array:
    """jax.random.bits(k, shape, uint32) for one arena's key k (a key of `key`, or raw).
    Under vmap with the execution plan's layout "batch_minor" (CPUs, with Plan.rng
    "unrolled") every arena's hash at once with the arena axis innermost (the counters
    (*shape, 1) against the keys' words (B,), so that XLA's CPU loops run over arenas),
    then moved back to (B, *shape): the same bits. Elsewhere jax.random.bits itself.
    Computed once on CPUs either way (`numerics.materialise`, Plan.materialise): else each
    consumer of the bits redoes the hash."""
    plan = execution.current()
    if plan.layout != "batch_minor" or plan.rng != "unrolled" \
            or not jax.config.jax_threefry_partitionable:
        return materialise(jax.random.bits(k, shape, jnp.uint32))
    shape = tuple(shape)

    @jax.custom_batching.custom_vmap
    def per_arena(data):
        return jax.random.bits(jax.random.wrap_key_data(data, impl=UNROLLED), shape, jnp.uint32)

    @per_arena.def_vmap
    def _rule(axis_size, in_batched, data):
        if not in_batched[0]:
            data = jnp.broadcast_to(data, (axis_size,) + data.shape)
        counts1, counts2 = _iota_2x32(shape)
        hi, lo = threefry2x32(data[:, 0], data[:, 1], counts1[..., None], counts2[..., None])
        return jnp.moveaxis(materialise(hi ^ lo), -1, 0), True                 # (B, *shape)

    return per_arena(raw(k))


def raw(k: jax.Array) -> jax.Array:
    """The raw uint32[2] data of a key made by `key` (k itself when it is raw)."""
    if jnp.issubdtype(k.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(k)
    return k
