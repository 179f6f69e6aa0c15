"""Profiles the batched simulator with jax.profiler and prints the kernels that take
the most GPU time per simulated step. Usage: python benchmarks/trace_gpu.py BATCH DIR"""
import glob
import gzip
import json
import sys
from collections import defaultdict

import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import presets
from mjxswarm.sim import _evaluate

b, out = int(sys.argv[1]), sys.argv[2]
steps = 50
cfg = mx.Config(horizon_s=steps * 0.064 + 1e-6)
params = jax.tree_util.tree_map(lambda a: np.repeat(a[None], b, 0), presets.get("fig9a").params)
keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(b, dtype=jnp.uint32))
jax.block_until_ready(_evaluate(cfg, params, keys))
with jax.profiler.trace(out):
    jax.block_until_ready(_evaluate(cfg, params, keys))
files = glob.glob(f"{out}/**/*.trace.json.gz", recursive=True)
trace = json.load(gzip.open(files[0]))
pid_names = {e["pid"]: e["args"]["name"] for e in trace["traceEvents"] if e.get("ph") == "M" and e.get("name") == "process_name"}
total = defaultdict(float)
count = defaultdict(int)
for e in trace["traceEvents"]:
    if e.get("ph") == "X" and "gpu" in pid_names.get(e.get("pid"), "").lower():
        total[e["name"]] += e["dur"]
        count[e["name"]] += 1
all_us = sum(total.values())
print(f"GPU kernel time {all_us / 1e3:.2f} ms for {steps} steps ({all_us / steps:.1f} us/step), {sum(count.values()) / steps:.0f} kernels/step")
for name, us in sorted(total.items(), key=lambda kv: -kv[1])[:25]:
    print(f"{us / steps:8.1f} us/step {count[name] / steps:5.1f}x  {name[:90]}")
