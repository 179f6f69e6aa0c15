"""64-bit pixel masks held as pairs of uint32 words (lo: pixels 0-31, hi: 32-63): JAX
keeps 64-bit integers off by default. Bit j of a colour's mask is set where pixel j of
the camera row shows that colour."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

ZERO = np.uint32(0)   # a word with no pixel set


def low_bits(bits: jax.Array) -> jax.Array:
    """uint32 words with their `bits` lowest bits set; bits int32 in [0, 32]."""
    return jnp.where(bits >= 32, np.uint32(0xFFFFFFFF),
                     (np.uint32(1) << jnp.minimum(bits, 31).astype(jnp.uint32)) - np.uint32(1))


def below(n: jax.Array) -> jax.Array:
    """64-bit masks with bits 0 .. n-1 set, as (..., 2) uint32 words (lo, hi); n int32
    (...) in [0, 63]. The two words share each operation (one array, not a pair), so
    XLA fuses them as one value."""
    return low_bits(jnp.clip(n[..., None] - np.array([0, 32], np.int32), 0, 32))


def span_word(start: jax.Array, stop: jax.Array, offset: int) -> jax.Array:
    """The uint32 word at bit `offset` (0: lo, 32: hi) of 64-bit masks with bits start ..
    stop - 1 set; start, stop int32 in [0, 64] (an empty span where stop <= start). One
    word at a time, for the CPU's forms (`below`'s pair shares its operations instead)."""
    return low_bits(jnp.clip(stop - offset, 0, 32)) & ~low_bits(jnp.clip(start - offset, 0, 32))


def shift_right(word: tuple[jax.Array, jax.Array], s: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Logical right shift of 64-bit masks held as (lo, hi) uint32 words; 0 <= s < 64
    (a Python int or an int array). JAX keeps 64-bit integers off by default."""
    lo, hi = word
    s = jnp.asarray(s, jnp.uint32)
    big = s >= 32
    small = jnp.where(big, 0, s)
    carry = jnp.where(small == 0, 0, hi << jnp.where(small == 0, 1, 32 - small))
    lo_small = (lo >> small) | carry
    lo_big = hi >> jnp.where(big, s - 32, 0)
    return jnp.where(big, lo_big, lo_small), jnp.where(big, 0, hi >> small)


def and_(a: tuple[jax.Array, jax.Array], b: tuple[jax.Array, jax.Array]) -> tuple[jax.Array,
         jax.Array]:
    return a[0] & b[0], a[1] & b[1]


def lowest_bit(word: tuple[jax.Array, jax.Array]) -> jax.Array:
    """Index of the lowest set bit of a (lo, hi) mask (64 where none)."""
    lo, hi = word

    def ctz(x):
        return 31 - jax.lax.clz((x & (~x + 1)).astype(jnp.int32)).astype(jnp.int32)

    return jnp.where(lo != 0, ctz(lo), jnp.where(hi != 0, 32 + ctz(hi), 64))


def pack_row(row: jax.Array, n_colours: int = 3) -> tuple[jax.Array, jax.Array]:
    """Per colour, a label row's pixels as 64-bit masks (lo, hi), each (..., C) uint32,
    the form `camera_masks` returns. row (..., W) labels (-1 none), W <= 63."""
    row = jnp.asarray(row, jnp.int32)
    w = row.shape[-1]
    # Two words of 32 pixels (padded with "no colour"), one integer sum each.
    halves = jnp.concatenate([row, jnp.full(row.shape[:-1] + (64 - w,), -1, jnp.int32)], axis=-1)
    halves = halves.reshape(row.shape[:-1] + (1, 2, 32))                       # (..., 1, 2, 32)
    bit = np.left_shift(np.uint32(1), np.arange(32, dtype=np.uint32))          # pixel j -> 2^(j % 32)
    mask = halves == jnp.arange(n_colours, dtype=jnp.int32)[:, None, None]     # (..., C, 2, 32)
    word = jnp.sum(jnp.where(mask, bit, ZERO), axis=-1, dtype=jnp.uint32)      # (..., C, 2)
    return word[..., 0], word[..., 1]
