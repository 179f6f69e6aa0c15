"""Order-fixed reductions over small axes, written as static chains of elementwise ops
(over more than CHAIN_TERMS terms: a fixed pairwise tree, `tree`).

Two reasons, both measured:
- Batch invariance. XLA's CPU backend vectorises a reduction differently for different
  batch shapes (and a remainder loop takes the elements the vector loop leaves), so
  `jnp.sum` of float32 can differ in the last bit between a batch of 90 runs and one of
  720; over a 2812-step episode such bits grow into different runs (measured: 492 of 720
  paper runs processed a different number of tasks). Every float sum inside the step
  therefore goes through `ordered_sum`, a static left-to-right chain of additions, which
  XLA does not reorder, or `exact_sum`, a fixed-point integer sum.
- Speed on GPUs. Each XLA reduction is a kernel of its own on a GPU, and over an axis of
  a few elements a slow one: the camera's min over 15 objects took 3.5 of the 4.2 ms of a
  step at batch 65536 on an H100 (a Triton reduction emitter), the respawn's first clear
  candidate 0.14 ms. A chain of elementwise ops fuses into its neighbours instead.
Integer sums, min/max, arg-min and logical reductions are exact in any order, so the
chains give the same bits as `jnp.sum`, `jnp.min`, `jnp.argmin`, `jnp.any`, ... would;
on CPUs those XLA reductions are used instead, because there the chains fuse too
greedily and recompute their inputs (measured: a full step 2.2x slower). Which form is
used is the execution plan's choice (`execution.Plan.reductions`), made once per call
from the devices, outside the traced code.
"""
from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from . import execution


def _native(x=None, axis: int = -1) -> bool:
    """Exact reductions as XLA reduce ops (plan "native", CPUs) rather than elementwise
    chains ("chains", GPUs); under "chains" also for an axis of x longer than the plan's
    `chain_limit` (static shapes: decided at trace time, never by asking the device)."""
    plan = execution.current()
    if plan.reductions == "native":
        return True
    if not plan.chain_limit or x is None or isinstance(x, (list, tuple)):
        return False       # a list of terms (`_terms`) stays a chain
    return jnp.shape(x)[axis] > plan.chain_limit


def _terms(x, axis: int):
    """The entries of x along `axis` (indexable, with len): x's axis moved to the front,
    or, where x is a list or tuple of arrays, those arrays themselves.

    Why both: under `vmap` the move is a transpose of the batched array, and XLA may carry
    that transposed layout back into x's producers. For most chains of the step that is
    the faster form (slicing in place everywhere measured 2.27e8 vs 2.53e8 arena-steps/s
    on an H200 at batch 65536), but for the respawn's candidates it put the random-bit
    generator in the candidate-major layout, and XLA then transposed its state around
    its rounds (56 instead of 32 kernels per step): git 03f28bd ran at half speed
    (docs/performance.md). There the caller passes slices taken in place.
    """
    if isinstance(x, (list, tuple)):
        return [jnp.asarray(t) for t in x]
    return jnp.moveaxis(jnp.asarray(x), axis, 0)


def fold(op: Callable, x: jax.Array, axis: int = -1) -> jax.Array:
    """x reduced along `axis` by the binary elementwise `op`, applied strictly left to
    right: op(op(x[0], x[1]), x[2]) ... For small static axes (a handful of terms); x may
    be a list of the terms (`_terms`)."""
    x = _terms(x, axis)
    total = x[0]
    for k in range(1, len(x)):  # static unroll over the reduced axis
        total = op(total, x[k])
    return total


# The most terms combined as a left-to-right chain by `pairwise_sum` and, under "chains",
# by the exact reductions; longer axes (a large swarm's per-robot metrics and tables, the
# neighbour grid's candidate slots) are combined as a fixed pairwise tree (`tree`), so
# that the program holds ~3 log2(n) ops rather than n. A fixed rule, not an execution
# choice: the paper's 5 robots and 15 objects stay chains, and `pairwise_sum`'s order is
# the same for any batch, plan and platform.
CHAIN_TERMS = 32


def tree(op: Callable, x: jax.Array, axis: int = -1) -> jax.Array:
    """x reduced along `axis` by the binary elementwise `op` as a fixed pairwise tree over
    contiguous halves: with h = ceil(len / 2) the terms become op(x[k], x[h + k]) for
    k < len - h, then x[h - 1] when len is odd, until one is left (log2(len) rounds)."""
    x = _terms(x, axis)
    x = jnp.stack(x) if isinstance(x, list) else x
    while x.shape[0] > 1:
        h = (x.shape[0] + 1) // 2
        pairs = op(x[:x.shape[0] - h], x[h:])
        x = pairs if x.shape[0] % 2 == 0 else jnp.concatenate([pairs, x[h - 1:h]])
    return x[0]


def _combine(op: Callable, x: jax.Array, axis: int) -> jax.Array:
    """`fold` over up to CHAIN_TERMS terms, `tree` over more."""
    n = len(x) if isinstance(x, (list, tuple)) else jnp.shape(x)[axis]
    return tree(op, x, axis) if n > CHAIN_TERMS else fold(op, x, axis)


def ordered_sum(x: jax.Array, axis: int = -1) -> jax.Array:
    """Sum of x along `axis`, added strictly left to right (same bits for any batch; and
    the same bits when 0.0 terms are inserted anywhere, which the neighbour grid's
    candidate slots rely on to equal the all-pairs sums)."""
    return fold(jnp.add, x, axis)


def pairwise_sum(x: jax.Array, axis: int = -1) -> jax.Array:
    """Sum of x along `axis` in a fixed order (same bits for any batch): left to right
    over up to CHAIN_TERMS terms (as `ordered_sum`), a pairwise `tree` over more. For
    sums over robots or events, whose count may be large."""
    return _combine(jnp.add, x, axis)


def int_sum(x: jax.Array, axis: int = -1) -> jax.Array:
    """Sum of integers (or booleans) along `axis` as int32 (exact in any order)."""
    x = jnp.asarray(x).astype(jnp.int32)
    return jnp.sum(x, axis=axis, dtype=jnp.int32) if _native(x, axis) else _combine(jnp.add, x, axis)


def chain_min(x: jax.Array, axis: int = -1) -> jax.Array:
    return jnp.min(x, axis=axis) if _native(x, axis) else _combine(jnp.minimum, x, axis)


def chain_max(x: jax.Array, axis: int = -1) -> jax.Array:
    return jnp.max(x, axis=axis) if _native(x, axis) else _combine(jnp.maximum, x, axis)


def chain_any(x: jax.Array, axis: int = -1) -> jax.Array:
    return jnp.any(x, axis=axis) if _native(x, axis) else _combine(jnp.logical_or, x, axis)


def chain_or(x: jax.Array, axis: int = -1) -> jax.Array:
    """Bitwise OR of unsigned integers along `axis`."""
    if _native(x, axis):
        x = jnp.asarray(x)
        return jax.lax.reduce(x, jnp.zeros((), x.dtype), jax.lax.bitwise_or, (axis % x.ndim,))
    return _combine(jnp.bitwise_or, x, axis)


def chain_all(x: jax.Array, axis: int = -1) -> jax.Array:
    return jnp.all(x, axis=axis) if _native(x, axis) else _combine(jnp.logical_and, x, axis)


def argmin_first(x: jax.Array, axis: int = -1) -> tuple[jax.Array, jax.Array]:
    """(min, index of its first occurrence) along `axis`, as jnp.min and jnp.argmin
    (int32; index 0 when every entry is +inf)."""
    if _native():
        return jnp.min(x, axis=axis), jnp.argmin(x, axis=axis).astype(jnp.int32)
    x = jnp.moveaxis(jnp.asarray(x), axis, 0)
    best, index = x[0], jnp.zeros(x.shape[1:], jnp.int32)
    for k in range(1, x.shape[0]):
        better = x[k] < best
        best = jnp.where(better, x[k], best)
        index = jnp.where(better, k, index)
    return best, index


def argmax_first(x: jax.Array, axis: int = -1) -> jax.Array:
    """Index of the first maximum along `axis` (int32), as jnp.argmax."""
    return argmin_first(-jnp.asarray(x), axis)[1]


def first_true(mask: jax.Array, axis: int = -1) -> jax.Array:
    """Index of the first True along `axis` (int32; 0 when none), as jnp.argmax of a
    boolean mask; mask may be a list of the entries (`_terms`)."""
    if _native():
        if isinstance(mask, (list, tuple)):
            mask, axis = jnp.stack(mask, axis=-1), -1
        return jnp.argmax(mask, axis=axis).astype(jnp.int32)
    mask = _terms(mask, axis)
    index = jnp.zeros(mask[0].shape, jnp.int32)
    for k in range(len(mask) - 1, -1, -1):  # from the last, so the first True wins
        index = jnp.where(mask[k], k, index)
    return index


def select(values: jax.Array, index: jax.Array, axis: int = -1) -> jax.Array:
    """values[..., index, ...] along `axis` for an int index array of the other axes'
    shape (out-of-range indices give entry 0): a chain of selects on GPUs, no gather.
    values may be a list of the entries (`_terms`)."""
    if _native():
        if isinstance(values, (list, tuple)):
            values, axis = jnp.stack(values, axis=-1), -1
        k = jnp.asarray(values).shape[axis]
        index = jnp.where((index >= 0) & (index < k), index, 0)
        return jnp.squeeze(jnp.take_along_axis(values, jnp.expand_dims(index, axis), axis=axis), axis)
    values = _terms(values, axis)
    out = values[0]
    for k in range(1, len(values)):
        out = jnp.where(index == k, values[k], out)
    return out


def exact_sum(x: jax.Array, axis: int = -1, resolution: float = 2.0 ** (-24)) -> jax.Array:
    """Sum of x along `axis` in fixed point (multiples of `resolution`, summed as int32):
    integer addition is exact in any order, so any vectorisation gives the same bits,
    at the cost of rounding each term to `resolution` (default 6e-8, about float32's
    step at 1). Terms must stay within +-2^31 * resolution (128 by default)."""
    q = jnp.round(jnp.asarray(x) / resolution).astype(jnp.int32)
    return int_sum(q, axis).astype(jnp.float32) * resolution


def _copy_rows(a: jax.Array) -> jax.Array:
    """a, copied by a scatter along its leading axis (a fusion barrier on CPUs)."""
    index = jnp.arange(a.shape[0])
    return jnp.zeros_like(a).at[index].set(a, unique_indices=True)


_computed_once = jax.custom_batching.custom_vmap(_copy_rows)


@_computed_once.def_vmap
def _computed_once_vmap(axis_size: int, in_batched: list, a: jax.Array):
    # Along the arena axis, the batched array's own leading axis: each update is one
    # arena's contiguous block. JAX's batching of the unbatched form scatters along the
    # second axis with the arenas as a window dimension, so XLA transposes every array
    # first (the 500-robot step's largest thunks; docs/performance.md).
    return (_copy_rows(a), True) if in_batched[0] else (_computed_once(a), False)


def materialise(*arrays: jax.Array) -> jax.Array | tuple[jax.Array, ...]:
    """The arrays unchanged, but computed once, where the execution plan says
    (`Plan.materialise`, CPUs). XLA's CPU compiler fuses an elementwise producer into
    each of its consumers and redoes its arithmetic there, once per element of every
    consumer (the robots' positions after the contact passes were recomputed for each
    of the 10 x 4 x 5 (event, candidate, robot) entries of the respawn's test); a scatter
    is never fused into its consumers (optimization_barrier is dropped before fusion on
    CPU). On a GPU recomputing is cheaper than the scatter, so there it returns its
    arguments as they are. Each array is scattered onto a copy of itself (the same bits)
    along its leading axis, or under vmap along the outermost batch axis."""
    if not execution.current().materialise:
        return arrays if len(arrays) != 1 else arrays[0]
    out = tuple(_computed_once(jnp.asarray(a)) for a in arrays)
    return out if len(out) != 1 else out[0]


def take_or_zero(values: jax.Array, index: jax.Array) -> jax.Array:
    """values (R, C) at a per-row column index (R,): values[r, index[r]], 0 where the
    index is -1 (a robot with no chosen colour)."""
    return jnp.where(index >= 0, select(values, index, axis=1), 0.0)
