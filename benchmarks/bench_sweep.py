"""Time the paper sweep end to end, and a bare batched `simulate` at the same batch size.

    python benchmarks/bench_sweep.py                 # sweeps/paper.toml: 18 x 40 x 180 s
    python benchmarks/bench_sweep.py --runs 10 --repeat 1

Prints, for the machine it runs on: the sweep's wall time (compile included), its compile
time, its arena-steps/s over the chunks (compile excluded) and end to end; then a bare
`mjxswarm.simulate` of all settings x runs in one call and a bare `sim.evaluate` of one
chunk (both warm: compiled first, then timed), and the ratio of sweep to bare throughput.
Sweep and bare calls alternate `--repeat` times; the best of each is reported, as
throughput on a shared machine only ever loses to other load.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm
from mjxswarm import sim, sweep


def _bare_simulate(s):
    t0 = time.perf_counter()
    mjxswarm.simulate(s.config, s.params, runs=s.runs, seed=s.seed, labels=list(s.labels))
    return time.perf_counter() - t0


def _bare_chunk(s, chunk):
    ids = np.arange(chunk) % s.total_runs
    setting, run = ids // s.runs, ids % s.runs
    keys = jax.vmap(lambda a, b: sim.run_key(s.seed, a, b))(
        jnp.asarray(setting, jnp.uint32), jnp.asarray(run, jnp.uint32))
    flat = s.params[setting]
    t0 = time.perf_counter()
    sim.evaluate(s.config, flat, keys)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--file", default=None, help="sweep file (default sweeps/paper.toml)")
    p.add_argument("--runs", type=int, default=None, help="runs per setting (default: file's)")
    p.add_argument("--chunk-size", type=int, default=None, help="default: the automatic one")
    p.add_argument("--repeat", type=int, default=2, help="alternations of sweep and bare")
    args = p.parse_args(argv)
    s = sweep.load(sweep.resolve_file(args.file), runs=args.runs)
    steps = s.total_runs * s.config.n_steps
    dev = jax.local_devices()
    print(f"date {datetime.datetime.now().astimezone().isoformat(timespec='minutes')}; "
          f"{platform.processor() or platform.machine()}, {len(dev)} x {dev[0].device_kind} "
          f"({dev[0].platform}); jax {jax.__version__}; python {sys.version.split()[0]}")
    print(f"sweep {s.name}: {s.n_settings} settings x {s.runs} runs x {s.config.n_steps} steps "
          f"= {steps:,} arena-steps")
    sweeps, bares, chunks = [], [], []
    compile_s = None
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            t0 = time.perf_counter()
            m = sweep.run(s, Path(tmp) / f"r{r}", chunk_size=args.chunk_size, quiet=True)
            wall = time.perf_counter() - t0
            if compile_s is None:
                compile_s, first_wall = m["timing"]["compile_s"], wall
            chunk = m["execution"]["chunk_size"]
            sweeps.append((wall - m["timing"]["compile_s"], m["timing"]["arena_steps_per_s"]))
            if r == 0:
                _bare_simulate(s)            # compile the bare one-call batch
                print(f"sweep first run: {first_wall:.1f} s wall, compile {compile_s:.1f} s, "
                      f"{m['execution']['chunks']} chunks of {chunk}")
            bares.append(_bare_simulate(s))
            chunks.append(_bare_chunk(s, chunk))
    end_to_end = min(w for w, _ in sweeps)
    sweep_rate = max(r for _, r in sweeps)
    bare_rate = steps / min(bares)
    chunk_rate = chunk / min(chunks) * s.config.n_steps
    print(f"sweep (end to end, compile excluded): {end_to_end:.1f} s, "
          f"{steps / end_to_end:,.0f} arena-steps/s")
    print(f"sweep (over chunks, as its progress bar): {sweep_rate:,.0f} arena-steps/s")
    print(f"bare simulate, all {s.total_runs} runs in one call (warm): {min(bares):.1f} s, "
          f"{bare_rate:,.0f} arena-steps/s")
    print(f"bare evaluate of one chunk of {chunk} (warm): {chunk_rate:,.0f} arena-steps/s")
    print(f"sweep / bare simulate: {steps / end_to_end / bare_rate:.3f} (end to end), "
          f"{sweep_rate / bare_rate:.3f} (chunks); sweep / bare chunk: "
          f"{sweep_rate / chunk_rate:.3f}")
    print(f"paper sweep total, first run from a cold start of the process: {first_wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
