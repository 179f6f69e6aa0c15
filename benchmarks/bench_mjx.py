"""Throughput of the whole simulator on the MJX backend: arena-steps/s and compile time.

An arena-step is one arena (5 robots, 10 events) advanced one 64 ms control step:
sensing, policy, controller, `config.mjx_substeps` mjx.step calls and events. Each batch
size runs `--steps` control steps of `sim.evaluate` (the compiled call `simulate` uses):
compile (timed apart), one warm-up call, then the best of `--repeats` timed calls,
each ended by block_until_ready.

    python benchmarks/bench_mjx.py [1024 4096 16384 65536] [--steps 100] [--substeps 8]
                                   [--backend mjx] [--repeats 2]
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "disable")  # physics only: no OpenGL needed (or wanted)

import argparse  # noqa: E402
import datetime
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjxswarm import Config, Params, presets
from mjxswarm.sim import _evaluate, run_key


def bench(config: Config, batch: int, repeats: int):
    params = Params.stack([presets.get("fig9a").params] * batch)   # public: comms on too
    keys = jax.vmap(lambda r: run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    t0 = time.perf_counter()
    compiled = _evaluate.lower(config, params, keys).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(params, keys))                  # warm-up
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(params, keys))
        best = min(best, time.perf_counter() - t0)
    assert np.all(np.isfinite(np.asarray(out["distance_m"])))
    return batch * config.n_steps / best, compile_s, best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("batch", type=int, nargs="*", default=[1024, 4096, 16384, 65536])
    ap.add_argument("--steps", type=int, default=100, help="control steps per call")
    ap.add_argument("--substeps", type=int, default=None, help="mjx substeps (default: Config's)")
    ap.add_argument("--backend", default="mjx", choices=("mjx", "planar"))
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    config = Config(backend=a.backend, horizon_s=a.steps * Config.dt + 1e-6)
    if a.substeps:
        config = config.replace(mjx_substeps=a.substeps)
    dev = jax.devices()[0]
    print(f"# {datetime.date.today()} {platform.node()} {dev.platform} {dev.device_kind} "
          f"x{jax.device_count()}; jax {jax.__version__}; backend {a.backend}, "
          f"substeps {config.mjx_substeps}, {config.n_steps} control steps per call")
    print(f"{'batch':>7s} {'arena-steps/s':>14s} {'compile s':>10s} {'call s':>8s}")
    for b in a.batch:
        rate, comp, call = bench(config, b, a.repeats)
        print(f"{b:7d} {rate:14.0f} {comp:10.1f} {call:8.2f}", flush=True)


if __name__ == "__main__":
    main()
