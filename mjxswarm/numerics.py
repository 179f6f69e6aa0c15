"""Order-fixed float reductions, so that a run's results do not depend on its batch.

XLA's CPU backend vectorises a reduction differently for different batch shapes (and a
remainder loop takes the elements the vector loop leaves), so `jnp.sum` of float32 can
differ in the last bit between a batch of 90 runs and one of 720; over a 2812-step
episode such bits grow into different runs (measured: 492 of 720 paper runs processed a
different number of tasks). Every float sum inside the step therefore goes through
`ordered_sum`, a static left-to-right chain of additions, which XLA does not reorder, or
`exact_sum`, a fixed-point integer sum (cheaper where the chain stops XLA from fusing:
the planar contact pushes). Integer sums and min/max reductions are exact in any order
and need nothing.
"""
from __future__ import annotations

import jax.numpy as jnp


def ordered_sum(x, axis: int = -1):
    """Sum of x along `axis`, added strictly left to right (same bits for any batch)."""
    x = jnp.moveaxis(jnp.asarray(x), axis, 0)
    total = x[0]
    for k in range(1, x.shape[0]):  # static unroll over the reduced axis (a handful of terms)
        total = total + x[k]
    return total


def exact_sum(x, axis: int = -1, resolution: float = 2.0**-24):
    """Sum of x along `axis` in fixed point (multiples of `resolution`, summed as int32):
    integer addition is exact in any order, so any vectorisation gives the same bits,
    at the cost of rounding each term to `resolution` (default 6e-8, about float32's
    step at 1). Terms must stay within +-2^31 * resolution (128 by default)."""
    q = jnp.round(jnp.asarray(x) / resolution).astype(jnp.int32)
    return jnp.sum(q, axis=axis).astype(jnp.float32) * resolution
