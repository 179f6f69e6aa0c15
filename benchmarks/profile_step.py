"""Times each stage of one control step, vmapped over a batch of arenas (wall clock,
block_until_ready, median of repeats). Usage: python benchmarks/profile_step.py [BATCH]"""
import statistics
import sys
import time

import jax
import jax.numpy as jnp

import mjxswarm as mx
from mjxswarm import comms, events, presets, sensing
from mjxswarm.physics import planar

B = int(sys.argv[1]) if len(sys.argv) > 1 else 1024
c = mx.Config()
p = presets.get("fig9a").params
keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(B, dtype=jnp.uint32))
st = jax.jit(jax.vmap(lambda k: mx.reset(c, p, k)))(keys)


def T(name, f, *args, reps=20):
    g = jax.jit(jax.vmap(f))
    jax.block_until_ready(g(*args))
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(g(*args))
        ts.append(time.perf_counter() - t)
    dt = statistics.median(ts)
    print(f"{name:12s} {dt * 1e3:8.3f} ms per batch of {B}", flush=True)


T("full step", lambda s: mx.step(c, p, s)[0], st)
# the camera as the step runs it: per-colour masks of every robot, then their stimuli
T("camera", lambda s: sensing.arena_camera_masks(c, s.pose, s.events_xy, s.events_colour), st)
masks = jax.jit(jax.vmap(lambda s: sensing.arena_camera_masks(c, s.pose, s.events_xy, s.events_colour)))(st)
T("stimuli", lambda m: sensing.mask_stimuli(m, c.camera_width), masks)
T("interval", lambda s: jax.vmap(lambda q: sensing.interval_stimuli(c, q, s.events_xy, s.events_colour))(s.pose), st)
T("ir", lambda s: sensing.ir_readings(c, s.pose), st)
T("comms", lambda s: comms.reception(c, p, s.pose[:, :2], s.emission, s.chosen), st)
T("physics", lambda s: planar.step(c, s.pose, jnp.ones((c.n_robots, 2)) * 300)[0], st)
T("events", lambda s: events.process(c, p, s.key, s.pose[:, :2], s.events_xy, s.events_colour, s.events_work), st)
