"""The robots' senses: camera stimuli (camera.py computes the row, bitmask.py holds its
pixel masks), IR readings (ir.py), and the choice of the camera's implementation.

The stimulus of a colour is the width in pixels of its largest run in the analysed camera
row, with the run's centre pixel (steered to in S2). `all_stimuli` is what the step calls:
the occluding camera as XLA ops, or as one Pallas kernel where the execution plan says
(`execution.Plan.camera`), or the cheaper interval camera (Config.camera = "interval").
The camera's and IR's public functions are re-exported here.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import camera_kernel, execution
from .bitmask import and_, lowest_bit, pack_row, shift_right
from .config import Config
from .numerics import materialise
from .camera import (arena_camera_masks, batch_minor_masks, camera_masks,  # noqa: F401
                     camera_row, focal_px, interval_stimuli)
from .ir import ir_readings, lut_reading  # noqa: F401

__all__ = ["all_stimuli", "stimuli", "mask_stimuli", "pack_row", "camera_masks", "camera_row",
           "arena_camera_masks", "interval_stimuli", "focal_px", "ir_readings", "lut_reading"]


def stimuli(row: jax.Array, n_colours: int = 3) -> tuple[jax.Array, jax.Array]:
    """Per colour, the largest run of consecutive pixels and its centre pixel.

    row: (..., W) labels (-1 none), W <= 63. Returns (size (..., C) float32 px, centre
    (..., C) float32 pixel index; the image centre (W-1)/2 where the colour is absent).
    Ties: the leftmost run."""
    row = jnp.asarray(row, jnp.int32)
    w = row.shape[-1]
    # Lifting by 32 + 16 + ... + 1 reaches runs of 63 at most: a full 64-px row read 63.
    if w > 63:
        raise ValueError(f"camera_width={w} is out of range for stimuli: allowed <= 63")
    return mask_stimuli(pack_row(row, n_colours), w)


def mask_stimuli(word: tuple[jax.Array, jax.Array], w: int) -> tuple[jax.Array, jax.Array]:
    """`stimuli` from per-colour pixel masks word = (lo, hi), each (...) uint32, of a row
    of w <= 63 pixels.

    No loop over pixels and no scan: y_n = "a run of n ones starts here" is built for
    n = 1, 2, 4, ..., 32 by shifted ANDs, and the longest run is found by binary lifting
    (add 32, 16, ..., 1 while some start survives); the surviving lowest bit is the
    leftmost longest run.
    """
    starts = [word]                                   # starts[k]: runs of 2**k ones
    for k in range(1, 6):
        starts.append(and_(starts[-1], shift_right(starts[-1], 2 ** (k - 1))))
    full = np.uint32((1 << min(w, 32)) - 1), np.uint32((1 << max(w - 32, 0)) - 1)
    alive = (jnp.full(word[0].shape, full[0], jnp.uint32), jnp.full(word[1].shape, full[1], jnp.uint32))
    size = jnp.zeros(word[0].shape, jnp.int32)
    for k in range(5, -1, -1):
        trial = and_(alive, shift_right(starts[k], size))
        ok = (trial[0] != 0) | (trial[1] != 0)
        alive = (jnp.where(ok, trial[0], alive[0]), jnp.where(ok, trial[1], alive[1]))
        size = jnp.where(ok, size + 2 ** k, size)
    first = lowest_bit(alive)
    centre = jnp.where(size > 0, first + (size - 1) / 2.0, (w - 1) / 2.0)
    return size.astype(jnp.float32), centre.astype(jnp.float32)


def all_stimuli(config: Config, poses: jax.Array, events_xy: jax.Array,
                events_colour: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Camera stimuli of every robot: (size (R, C), centre (R, C))."""
    if config.camera == "interval":
        return jax.vmap(lambda p: interval_stimuli(config, p, events_xy, events_colour))(poses)
    if execution.current().camera == "kernel":
        if np.isfinite(config.camera_range):
            raise ValueError(f"Plan.camera='kernel' does not bound the view: "
                             f"Config.camera_range={config.camera_range!r} needs "
                             "Plan.camera='xla' (plan_for picks it)")
        # one kernel for the whole camera of the vmapped batch (camera_kernel.py); the plan
        # picks it on one GPU for large batches (it has no sharding rule)
        masks = camera_kernel.arena_masks(config, poses, events_xy, events_colour, min_batch=1)
    elif execution.current().layout == "batch_minor":
        return _batch_minor_stimuli(config)(poses, events_xy, events_colour)
    else:
        masks = arena_camera_masks(config, poses, events_xy, events_colour)
    return mask_stimuli(masks, config.camera_width)


def _arena_axis_last(x: jax.Array, batched: bool, size: int) -> jax.Array:
    """x with its leading arena axis (of `size`) moved last; broadcast there if unbatched."""
    x = jnp.asarray(x)
    return jnp.moveaxis(x, 0, -1) if batched else jnp.broadcast_to(x[..., None], x.shape + (size,))


def _batch_minor_stimuli(config: Config):
    """`all_stimuli` of the occluding camera for one arena (poses (R, 3), events_xy
    (M, 2), events_colour (M,) -> size, centre (R, C)) whose vmap computes every arena
    at once with the arena axis innermost (`camera.batch_minor_masks`, then
    `mask_stimuli`, elementwise), the outputs moved back to (B, R, C): the same bits as
    the vmapped per-arena form, which it is outside vmap (execution plan "batch_minor")."""
    @jax.custom_batching.custom_vmap
    def per_arena(poses, events_xy, events_colour):
        masks = arena_camera_masks(config, poses, events_xy, events_colour)
        return mask_stimuli(masks, config.camera_width)

    @per_arena.def_vmap
    def _rule(axis_size, in_batched, poses, events_xy, events_colour):
        args = [_arena_axis_last(a, b, axis_size)
                for a, b in zip((poses, events_xy, events_colour), in_batched)]
        masks = batch_minor_masks(config, *args)                                  # (R, C, B)
        # computed once, arena axis innermost, then transposed (else the transposing
        # copy redoes the run finder per output, in its layout)
        size, centre = materialise(*mask_stimuli(masks, config.camera_width))  # (R, C, B)
        return (jnp.moveaxis(size, -1, 0), jnp.moveaxis(centre, -1, 0)), (True, True)

    return per_arena
