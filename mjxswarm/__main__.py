"""`python -m mjxswarm`: the paper's 18 settings, 40 runs each, as one batched call.

Prints mean +- std of both metrics per setting, how long it took and the arena-steps/s.
"""
from __future__ import annotations

import argparse
import sys
import time

import jax

from . import host, presets
from . import io as mio
from .config import Config
from .metrics import PAPER_METRICS
from ._progress import bar
from .sim import compile_evaluate, simulate
from .budget import memory_budget, per_arena_bytes
from .sweep.plan import auto_chunk_size


@mio.one_line_on_signals("the demo writes no files", "rerun it to start over")
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m mjxswarm",
        description="Run the paper's 18 settings (figures 3-10) and print both metrics.")
    parser.add_argument("--runs", type=mio.int_flag("--runs", 1), default=40,
                        help="runs per setting (default 40)")
    parser.add_argument("--seconds", type=float, default=180.0,
                        help="episode length in simulated seconds (default 180)")
    parser.add_argument("--seed", type=mio.int_flag("--seed", 0, mio.MAX_SEED), default=0,
                        help="base seed (default 0)")
    parser.add_argument("--camera", choices=("occlusion", "interval"), default="occlusion",
                        help="camera model (default occlusion)")
    mio.one_line_parser_error(parser)
    args = parser.parse_args(argv)
    host.use_cores_for(parser)
    try:
        config = Config(horizon_s=args.seconds, camera=args.camera)
    except ValueError as e:
        parser.error(str(e))
    names = presets.NAMES
    batch = presets.batch(names)
    n_arena_steps = len(names) * args.runs * config.n_steps
    print(f"mjxswarm: {len(names)} settings x {args.runs} runs x {config.n_steps} steps "
          f"({args.seconds:g} s) on {jax.devices()[0].platform} ({jax.device_count()} device(s))",
          flush=True)
    t0 = time.perf_counter()
    total = len(names) * args.runs
    platform = jax.devices()[0].platform
    n_dev = jax.local_device_count()
    size = auto_chunk_size(total, n_dev, platform, per_arena_bytes(config),
                           memory_budget(platform, None, n_dev))
    print(f"compiling the simulator for calls of {size} runs ...", flush=True)
    compile_evaluate(config, size)
    compile_s = time.perf_counter() - t0
    print(f"compiled in {compile_s:.1f} s", flush=True)
    t1 = time.perf_counter()
    with bar(total=total, desc="runs", unit="run") as b:
        def advance(k: int) -> None:
            b.update(k)
            b.set_postfix_str(f"{b.n * config.n_steps / (time.perf_counter() - t1):,.0f} "
                              "arena-steps/s")
        df = simulate(config, batch, runs=args.runs, seed=args.seed, labels=list(names),
                      batch=size, progress=advance)
    elapsed = time.perf_counter() - t0
    summary = df.groupby("label", sort=False)[list(PAPER_METRICS)].agg(["mean", "std"])
    print(f"\n{'setting':8s} {'N/T (tasks/min)':>18s} {'1 - d/N':>18s}  caption")
    for name in names:
        row = summary.loc[name]
        caption = presets.get(name).caption.split(": ", 1)[-1]
        print(f"{name:8s} {row[('tasks_per_min', 'mean')]:9.2f} ± {row[('tasks_per_min', 'std')]:5.2f}"
              f"  {row[('one_minus_d_per_n', 'mean')]:9.3f} ± {row[('one_minus_d_per_n', 'std')]:5.3f}"
              f"  {caption}")
    run_s = time.perf_counter() - t1
    print(f"\n{n_arena_steps:,} arena-steps in {elapsed:.1f} s ({compile_s:.1f} s compiling, "
          f"{run_s:.1f} s running: {n_arena_steps / run_s:,.0f} arena-steps/s)")
    print("For sweeps with tables and figures: python -m mjxswarm.sweep")
    return 0


if __name__ == "__main__":
    sys.exit(main())
