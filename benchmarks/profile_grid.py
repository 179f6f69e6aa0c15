"""Where the neighbour grid's step spends its time (issue 17): each stage jitted alone.

    python benchmarks/profile_grid.py ROBOTS [REPEATS] [--batch B]

Constant density (docs/scaling.md), camera_range 1.0 m, fig9a, on the grid, a state
after 20 steps; prints, for each stage, its compile time and the best of REPEATS calls
(ms per call and ns per robot-step): the neighbour tables, the camera, IR, reception,
sense, physics, events, one step and 10 steps in one call. With --batch B > 1 every
stage is vmapped over B arenas (the GPU's case), under `plan_for(config, B)`'s plan.
"""
from __future__ import annotations
import argparse, math, os, sys, time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mjxswarm as mx  # noqa: E402
from mjxswarm import controller, events, execution, neighbours, presets, sensing, sim  # noqa: E402
ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("robots", type=int)
ap.add_argument("repeats", type=int, nargs="?", default=20)
ap.add_argument("--batch", type=int, default=1)
a = ap.parse_args()
n, reps, batch = a.robots, a.repeats, a.batch
cfg = mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5), camera_range=1.0, horizon_s=1.28)
plan = mx.plan_for(cfg, batch).replace(neighbours="grid")
params = presets.get("fig9a").params
lay = neighbours.layout(cfg, plan)
print("device", jax.devices()[0].device_kind, "batch", batch, "layout", lay, flush=True)
keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
with execution.active(plan):
    st = jax.jit(jax.vmap(lambda k: sim.run_from(cfg, params, sim.reset(cfg, params, k), length=20)))(keys)
jax.block_until_ready(st.pose)


def timeit(name, g, *a, steps=1):
    a = tuple(x._replace(layout=None) if isinstance(x, neighbours.Neighbours) else x for x in a)

    def f(*b):
        b = tuple(x._replace(layout=lay) if isinstance(x, neighbours.Neighbours) else x for x in b)
        return g(*b)
    f = jax.jit(jax.vmap(f))
    with execution.active(plan):
        t = time.perf_counter()
        f = f.lower(*a).compile()
        comp = time.perf_counter() - t
        out = jax.block_until_ready(f(*a))
        best = math.inf
        for _ in range(reps):
            t = time.perf_counter(); jax.block_until_ready(f(*a)); best = min(best, time.perf_counter() - t)
    print(f"{name:28s} compile {comp:6.2f} s {best*1e3:9.3f} ms  {best/(n*batch*steps)*1e9:8.1f} ns/robot-step", flush=True)
    return out

near = timeit("find", lambda s: neighbours.find(cfg, lay, s.pose, s.events_xy)._replace(layout=None), st)._replace(layout=lay)
timeit("find.build robots", lambda s: neighbours.build(lay.robots, s.pose[:, :2]), st)
timeit("find.radio (build + kept)", lambda s: neighbours.radio(lay, neighbours.build(lay.robots, s.pose[:, :2]), s.pose[:, :2]), st)
timeit("camera_masks", lambda s, nr:  neighbours.camera_masks(cfg, lay, s.pose, s.events_xy, s.events_colour, nr.cam_events, nr.cam_robots), st, near)
timeit("stimuli(grid)", lambda s, nr:  sensing.mask_stimuli(neighbours.camera_masks(
    cfg, lay, s.pose, s.events_xy, s.events_colour, nr.cam_events, nr.cam_robots)[0], cfg.camera_width), st, near)
timeit("ir", lambda s, nr:  neighbours.ir_readings(cfg, s.pose, nr.robots), st, near)
timeit("hear", lambda s, nr:  neighbours.hear(cfg, params, s, nr.radio), st, near)
timeit("sense", lambda s, nr:  sim.sense(cfg, params, s, nr), st, near)
def dec(s, nr):
    seen = sim.sense(cfg, params, s, nr)
    return controller.decide(cfg, params, s, seen.stimulus, seen.modulated, jax.random.PRNGKey(1))
timeit("sense+decide", dec, st, near)
def mv(s, nr):
    w = jnp.full((n, 2), 3.0)
    return sim.move(cfg, s, w, nr)
timeit("move(planar grid)", mv, st, near)
def ev(s, nr):
    return events.process(cfg, params, jax.random.PRNGKey(2), s.pose[:, :2] + 0.001, s.events_xy, s.events_colour, s.events_work, near=nr)
timeit("events", ev, st, near)
timeit("step", lambda s: sim.step(cfg, params, s)[0], st)
timeit("10 steps", lambda s: sim.run_from(cfg, params, s, length=10), st, steps=10)
