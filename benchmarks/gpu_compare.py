"""Times the simulator's step for several source trees in one session, on one device.

    python benchmarks/gpu_compare.py [--batch 65536] [--steps 281] [--repeats 3]
        [--profile] [--hlo DIR] [--rounds 1] NAME=SRC_DIR [NAME=SRC_DIR ...]

Each SRC_DIR is a checkout (or `git archive` export) of mjxswarm; each is measured in its
own Python process with PYTHONPATH=SRC_DIR, so revisions can be compared on the same
warm machine (setting fig9a, occluding camera, `sim.evaluate_fn` with its default plan,
or `sim._evaluate` in trees from before it, as `bench_sim.py` times
it: compile apart, one warm-up, median of --repeats calls). --rounds 2 alternates the
trees twice (A B A B) to show the spread. --profile adds GPU kernel time per step
(jax.profiler, one call) and the largest kernels; --hlo DIR writes each tree's compiled
HLO (gzip) for counting fusions.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r'''
import glob, gzip, json, os, statistics, sys, time
from collections import defaultdict
import jax, jax.numpy as jnp, numpy as np
import mjxswarm as mx
from mjxswarm import presets
print('FROM ' + os.path.dirname(os.path.dirname(os.path.abspath(mx.__file__))), flush=True)
batch, steps, repeats, profile, hlo = json.loads(sys.argv[1])
config = mx.Config(horizon_s=steps * 0.064 + 1e-6)
try:   # trees with the execution plan (issue 15): the public jitted form, default plan
    from mjxswarm.sim import evaluate_fn
    fn = evaluate_fn(config, batch=batch)
    lower = fn.lower
except ImportError:   # older trees
    from mjxswarm.sim import _evaluate
    lower = lambda p, k: _evaluate.lower(config, p, k)
params = jax.tree_util.tree_map(lambda a: np.repeat(a[None], batch, 0), presets.get("fig9a").params)
keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
t0 = time.perf_counter()
compiled = lower(params, keys).compile()
compile_s = time.perf_counter() - t0
if hlo:
    with gzip.open(hlo, "wt") as f:
        f.write(compiled.as_text())
jax.block_until_ready(compiled(params, keys))
times = []
for r in range(repeats):
    k = jax.vmap(lambda i: mx.run_key(r + 1, 0, i))(jnp.arange(batch, dtype=jnp.uint32))
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(params, k))
    times.append(time.perf_counter() - t0)
out = dict(compile_s=compile_s, run_s=statistics.median(times), times=times,
           rate=batch * config.n_steps / statistics.median(times),
           device=jax.devices()[0].device_kind, jax=jax.__version__)
if profile:
    import tempfile
    d = tempfile.mkdtemp()
    with jax.profiler.trace(d, create_perfetto_trace=True):
        jax.block_until_ready(compiled(params, keys))
    files = glob.glob(f"{d}/**/*trace.json.gz", recursive=True)
    trace = json.load(gzip.open(files[0]))
    names = {e["pid"]: e["args"]["name"] for e in trace["traceEvents"]
             if e.get("ph") == "M" and e.get("name") == "process_name"}
    total, count = defaultdict(float), defaultdict(int)
    for e in trace["traceEvents"]:
        if e.get("ph") == "X" and "gpu" in names.get(e.get("pid"), "").lower():
            total[e["name"]] += e["dur"]
            count[e["name"]] += 1
    n = config.n_steps
    out["gpu_us_per_step"] = sum(total.values()) / n
    out["kernels_per_step"] = sum(count.values()) / n
    out["top"] = [(name[:80], us / n, count[name] / n)
                  for name, us in sorted(total.items(), key=lambda kv: -kv[1])[:12]]
print("RESULT " + json.dumps(out))
'''


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trees", nargs="+", help="NAME=SRC_DIR")
    ap.add_argument("--batch", type=int, default=65536)
    ap.add_argument("--steps", type=int, default=281)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--hlo", help="folder for each tree's compiled HLO (NAME.hlo.gz)")
    ap.add_argument("--json", help="also write the results to this JSON file")
    args = ap.parse_args()
    trees = [t.split("=", 1) for t in args.trees]
    if args.hlo:
        os.makedirs(args.hlo, exist_ok=True)
    results = []
    for rnd in range(args.rounds):
        for name, src in trees:
            hlo = (os.path.abspath(os.path.join(args.hlo, f"{name}.hlo.gz"))
                   if args.hlo and rnd == 0 else None)
            env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
            cfg = json.dumps([args.batch, args.steps, args.repeats, args.profile and rnd == 0, hlo])
            # cwd = the tree: `python -c` puts the working directory first on sys.path, so a
            # child started in a checkout would import the checkout's mjxswarm, not SRC_DIR's
            p = subprocess.run([sys.executable, "-c", CHILD, cfg], env=env, capture_output=True,
                               text=True, cwd=os.path.abspath(src))
            where = [ln for ln in p.stdout.splitlines() if ln.startswith("FROM ")]
            if where and not where[0][5:].startswith(os.path.abspath(src)):
                print(f"{name}: imported mjxswarm from {where[0][5:]}, not {src}", flush=True)
                continue
            line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
            if p.returncode or not line:
                print(f"{name}: failed (rc {p.returncode})\n{p.stderr[-3000:]}", flush=True)
                continue
            r = dict(json.loads(line[0][7:]), name=name, round=rnd)
            results.append(r)
            extra = (f"  GPU {r['gpu_us_per_step']:.0f} us/step in {r['kernels_per_step']:.0f} kernels"
                     if "gpu_us_per_step" in r else "")
            print(f"{name:12s} round {rnd}  compile {r['compile_s']:5.1f} s  run {r['run_s']:.4f} s  "
                  f"{r['rate']:.3e} arena-steps/s  ({r['device']}){extra}", flush=True)
            for kname, us, cnt in r.get("top", []):
                print(f"    {us:8.1f} us/step {cnt:5.1f}x  {kname}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(batch=args.batch, steps=args.steps, results=results), f, indent=1)


if __name__ == "__main__":
    main()
