"""The occluding camera of every robot of a batch of arenas as one GPU kernel (Pallas).

Same computation as `camera.camera_masks` (span masks and pairwise occlusion, see there),
written per arena with each quantity a vector over a block of arenas, so that the whole
camera runs in registers: XLA splits it into five kernels that pass (arenas, objects,
events, robots) arrays through memory (about 200 us per step at batch 65536 on an H100,
docs/performance.md). `arena_masks` is what the simulation calls where its execution plan
chose the kernel (`execution.Plan.camera`, one GPU and large batches): unbatched, or under
`vmap` over fewer than `min_batch` arenas, it is the XLA form; over more, this kernel. Both give the same bits (checked on an H100: 0 of 1.7e7 pixels differ at batch
65536, benchmarks/check_camera_kernel.py; tests/test_gpu.py asserts it on random scenes,
run on a GPU machine with `pytest -m gpu`). On other
platforms the kernel runs in Pallas' interpreter, for tests only (tests/test_camera_kernel.py
checks it against `camera.camera_masks` bit for bit).

Layout: arenas are the minor axis (each row of an input is one scalar per arena), padded
to power-of-2 sizes, as Triton requires of every tensor.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_batching import custom_vmap
from jax.experimental import pallas as pl

from . import camera, execution
from .bitmask import low_bits
from .config import Config

# Arenas per program: one per thread of 4 warps.
BLOCK = 128
# Smallest batch of arenas the simulator's default plan runs the kernel for (measured,
# see execution.py, where it is defined).
KERNEL_MIN_BATCH = execution.KERNEL_MIN_BATCH


def _pow2(n: int) -> int:
    return 1 << max(n - 1, 0).bit_length()


def _below(n):
    """(lo, hi) uint32 words with bits 0 .. n-1 set; n int32 in [0, 63] (`bitmask.below`
    as two arrays: Triton cannot slice a value)."""
    return low_bits(jnp.clip(n, 0, 32)), low_bits(jnp.clip(n - 32, 0, 32))


def _kernel(config: Config, rob_ref, ev_ref, col_ref, out_ref):
    """rob_ref rows: x, y, cos, sin of each robot (4 R rows); ev_ref rows: x, y of each
    event (2 M rows); col_ref rows: colour of each event; out_ref row (i C + c) 2 + h:
    word h of robot i's mask of colour c. Each row holds one value per arena of the block."""
    r_n, m_n, c_n = config.n_robots, config.n_events, config.n_colours
    xs = [rob_ref[i, :] for i in range(r_n)]
    ys = [rob_ref[r_n + i, :] for i in range(r_n)]
    er, rr = np.float32(config.event_radius), np.float32(config.robot_radius)
    # (x, y, radius, top, label, is_event) per object: events, then robots (grey, label 0)
    objects = ([(ev_ref[k, :], ev_ref[m_n + k, :], er, np.float32(config.event_height),
                 col_ref[k, :] + 1, True) for k in range(m_n)]
               + [(xs[j], ys[j], rr, np.float32(config.robot_height), np.int32(0), False)
                  for j in range(r_n)])
    zero = np.uint32(0)

    # One observer per iteration (a loop, not unrolled: a fifth of the code to compile).
    def observer(i, carry):
        x_i, y_i = rob_ref[i, :], rob_ref[r_n + i, :]
        c, s = rob_ref[2 * r_n + i, :], rob_ref[3 * r_n + i, :]
        keys, covers = [], []
        for x, y, radius, top, label, is_event in objects:
            circles = camera.circles_seen_from(config, x_i, y_i, c, s, x, y, radius)
            # as in camera_masks: an event the camera is inside, the observer's own body
            excluded = circles[5] if is_event else (x - x_i) ** 2 + (y - y_i) ** 2 < rr**2
            seen, key = camera.object_keys(config, circles, top, label, excluded)
            keys.append(key)
            first, last = camera.span_pixels(config, circles, radius)
            (up_lo, up_hi), (bf_lo, bf_hi) = _below(last + 1), _below(first)
            covers.append((jnp.where(seen, up_lo & ~bf_lo, zero), jnp.where(seen, up_hi & ~bf_hi, zero)))
        words = [[jnp.zeros(c.shape, jnp.uint32)] * 2 for _ in range(c_n)]
        for k in range(m_n):
            hid_lo, hid_hi = zero, zero
            for j in range(m_n + r_n):
                nearer = keys[j] < keys[k]
                hid_lo = hid_lo | jnp.where(nearer, covers[j][0], zero)
                hid_hi = hid_hi | jnp.where(nearer, covers[j][1], zero)
            vis_lo, vis_hi = covers[k][0] & ~hid_lo, covers[k][1] & ~hid_hi
            label = objects[k][4]
            for colour in range(c_n):
                shows = label == colour + 1
                words[colour] = [words[colour][0] | jnp.where(shows, vis_lo, zero),
                                 words[colour][1] | jnp.where(shows, vis_hi, zero)]
        for colour in range(c_n):
            for h in range(2):
                out_ref[(i * c_n + colour) * 2 + h, :] = words[colour][h]
        return carry

    jax.lax.fori_loop(0, r_n, observer, 0)
    for row in range(r_n * c_n * 2, out_ref.shape[0]):
        out_ref[row, :] = jnp.zeros(xs[0].shape, jnp.uint32)


def batched_masks(config: Config, poses: jax.Array, events_xy: jax.Array,
                  events_colour: jax.Array) -> tuple[jax.Array, jax.Array]:
    """`camera.camera_masks` of every robot of B arenas in one kernel.

    poses (B, R, 3), events_xy (B, M, 2), events_colour (B, M). Returns (lo, hi), each
    (B, R, C) uint32."""
    b = poses.shape[0]
    r_n, m_n, c_n = config.n_robots, config.n_events, config.n_colours
    padded = -(-b // BLOCK) * BLOCK

    def rows(parts, n_rows, dtype):  # (F, B) feature rows, padded to (pow2 F, padded B)
        a = jnp.concatenate([p.astype(dtype) for p in parts], axis=1).T
        return jnp.pad(a, ((0, _pow2(n_rows) - n_rows), (0, padded - b)))

    rob = rows([poses[..., 0], poses[..., 1], jnp.cos(poses[..., 2]), jnp.sin(poses[..., 2])],
               4 * r_n, jnp.float32)
    ev = rows([events_xy[..., 0], events_xy[..., 1]], 2 * m_n, jnp.float32)
    col = rows([events_colour], m_n, jnp.int32)
    n_out = _pow2(r_n * c_n * 2)

    def spec(n):
        return pl.BlockSpec((n, BLOCK), lambda g: (0, g))

    out = pl.pallas_call(
        functools.partial(_kernel, config),
        out_shape=jax.ShapeDtypeStruct((n_out, padded), jnp.uint32),
        grid=(padded // BLOCK,),
        in_specs=[spec(rob.shape[0]), spec(ev.shape[0]), spec(col.shape[0])],
        out_specs=spec(n_out),
        interpret=jax.devices()[0].platform != "gpu",
    )(rob, ev, col)
    words = out[: r_n * c_n * 2, :b].T.reshape(b, r_n, c_n, 2)
    return words[..., 0], words[..., 1]


def arena_masks(config: Config, poses: jax.Array, events_xy: jax.Array,
                events_colour: jax.Array, min_batch: int = KERNEL_MIN_BATCH) -> tuple[jax.Array,
                jax.Array]:
    """Camera masks (lo, hi), each (R, C) uint32, of every robot of one arena: poses (R, 3),
    events_xy (M, 2), events_colour (M,). Under `vmap` over at least `min_batch` arenas:
    `batched_masks` (the simulator passes 1 where its plan chose the kernel)."""

    def xla(poses, events_xy, events_colour):
        return camera.arena_camera_masks(config, poses, events_xy, events_colour)

    masks = custom_vmap(xla)

    @masks.def_vmap
    def _(axis_size, in_batched, poses, events_xy, events_colour):
        args = (poses, events_xy, events_colour)
        if axis_size < min_batch:
            return jax.vmap(xla, in_axes=[0 if b else None for b in in_batched])(*args), (True, True)
        args = [a if b else jnp.broadcast_to(a, (axis_size,) + a.shape)
                for a, b in zip(args, in_batched)]
        return batched_masks(config, *args), (True, True)

    return masks(poses, events_xy, events_colour)
