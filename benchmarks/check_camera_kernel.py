"""The Pallas camera kernel (mjxswarm.camera_kernel) against the XLA form
(sensing.camera_masks): agreement of the per-colour pixel masks on random scenes, and the
time of each for a batch of arenas. Usage: python benchmarks/check_camera_kernel.py [BATCH]"""
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import camera_kernel, sensing

B = int(sys.argv[1]) if len(sys.argv) > 1 else 65536
cfg = mx.Config()
rng = np.random.default_rng(0)
r, m, h = cfg.n_robots, cfg.n_events, cfg.arena_size / 2
poses = np.c_[rng.uniform(-h, h, (B * r, 2)), rng.uniform(-np.pi, np.pi, B * r)].astype(np.float32).reshape(B, r, 3)
poses[:, 1, :2] = poses[:, 0, :2] + rng.normal(0, 0.1, (B, 2))     # close occluders
events = rng.uniform(-h, h, (B, m, 2)).astype(np.float32)
events[:, :3] = poses[:, :1, :2] + rng.normal(0, 0.3, (B, 3, 2))    # events near the first robot
colour = rng.integers(0, 3, (B, m)).astype(np.int32)
args = [jnp.asarray(a) for a in (poses, events, colour)]

xla = jax.jit(jax.vmap(lambda p, e, c: sensing.arena_camera_masks(cfg, p, e, c)))
kernel = jax.jit(lambda p, e, c: camera_kernel.batched_masks(cfg, p, e, c))


def timed(f):
    out = jax.block_until_ready(f(*args))
    ts = []
    for _ in range(20):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t)
    return out, statistics.median(ts)


(a_lo, a_hi), t_xla = timed(xla)
(b_lo, b_hi), t_kernel = timed(kernel)
a = (np.asarray(a_lo).astype(np.uint64) | (np.asarray(a_hi).astype(np.uint64) << np.uint64(32)))
b = (np.asarray(b_lo).astype(np.uint64) | (np.asarray(b_hi).astype(np.uint64) << np.uint64(32)))
bits = np.unpackbits(np.bitwise_xor(a, b).view(np.uint8)).sum()
shown = np.unpackbits(a.view(np.uint8)).sum()
print(f"device {jax.devices()[0].device_kind}; batch {B}; jax {jax.__version__}")
print(f"masks identical: {np.mean(a == b):.6%} of (view, colour); differing pixels {bits} "
      f"of {B * r * cfg.camera_width} ({bits / (B * r * cfg.camera_width):.2e}); coloured pixels {shown}")
print(f"camera of all robots, batch {B}: XLA {t_xla * 1e3:.3f} ms, kernel {t_kernel * 1e3:.3f} ms")
