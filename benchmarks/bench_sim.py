"""Benchmark of the batched simulator: arena-steps per second and compile time.

One arena-step = one arena advanced one 64 ms control step. Timing: compile (first
call, timed separately), one warm-up, then the median of --repeats timed calls, each
ended by block_until_ready. Usage:

    python benchmarks/bench_sim.py [--batch 256 1024 4096 16384 65536] [--steps 281]
                                   [--camera occlusion interval] [--backend planar|mjx]
                                   [--substeps 8] [--best]

The MJX backend (formerly benchmarks/bench_mjx.py): --backend mjx, with --substeps for
`Config.mjx_substeps` and --best to report the best call rather than the median (as
bench_mjx did). Every call runs `mjxswarm.evaluate_fn` with the default execution plan
for its batch (`mjxswarm.plan_for`).
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "disable")  # physics only: no OpenGL needed (or wanted)

import argparse  # noqa: E402
import json
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import presets


def measure(config, batch, repeats, best=False):
    params = jax.tree_util.tree_map(lambda a: np.repeat(a[None], batch, 0), presets.get("fig9a").params)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    t0 = time.perf_counter()
    compiled = mx.evaluate_fn(config, batch=batch).lower(params, keys).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(params, keys))  # warm-up
    times = []
    for r in range(repeats):
        keys = jax.vmap(lambda i: mx.run_key(r + 1, 0, i))(jnp.arange(batch, dtype=jnp.uint32))
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(params, keys))
        times.append(time.perf_counter() - t0)
    assert np.all(np.isfinite(np.asarray(compiled(params, keys)["distance_m"])))
    run_s = min(times) if best else statistics.median(times)
    return compile_s, run_s, batch * config.n_steps / run_s


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, nargs="+", default=[256, 1024, 4096, 16384, 65536])
    ap.add_argument("--steps", type=int, default=281, help="control steps per run (default 281 = 18 s)")
    ap.add_argument("--camera", nargs="+", default=["occlusion"], choices=["occlusion", "interval"])
    ap.add_argument("--backend", default="planar", choices=["planar", "mjx"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--substeps", type=int, default=None, help="mjx substeps (default: Config's)")
    ap.add_argument("--best", action="store_true", help="best of the repeats instead of the median")
    ap.add_argument("--json", help="also write the results to this JSON file")
    args = ap.parse_args()
    dev = jax.devices()[0]
    print(f"device: {dev.platform} {getattr(dev, 'device_kind', '')} x{jax.device_count()}; "
          f"jax {jax.__version__}; {args.steps} steps per run; setting fig9a; "
          f"{'best' if args.best else 'median'} of {args.repeats} calls")
    print(f"{'backend':8s} {'camera':10s} {'batch':>7s} {'compile s':>10s} {'run s':>8s} {'arena-steps/s':>15s}")
    rows = []
    for camera in args.camera:
        for b in args.batch:
            config = mx.Config(horizon_s=args.steps * 0.064 + 1e-6, camera=camera, backend=args.backend)
            if args.substeps:
                config = config.replace(mjx_substeps=args.substeps)
            c, r, rate = measure(config, b, args.repeats, args.best)
            rows.append(dict(backend=args.backend, camera=camera, batch=b, steps=config.n_steps,
                             compile_s=c, run_s=r, arena_steps_per_s=rate))
            print(f"{args.backend:8s} {camera:10s} {b:7d} {c:10.2f} {r:8.3f} {rate:15,.0f}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(device=str(dev), jax=jax.__version__, rows=rows), f, indent=1)


if __name__ == "__main__":
    main()
