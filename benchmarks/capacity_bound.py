"""How far the grid's speed at 500 robots could rise if its tables held no padding (issue 17,
item 3): the same program with ever smaller capacities, timed alternately in one process
against the 5-robot reference at the same total robot count per call.

    python benchmarks/bench_scaling.py ...          # the real figures
    python benchmarks/capacity_bound.py [--robots 500] [--total 1000] [--horizon 1.28]
                                        [--reps 5] [--out FILE.json]

The grid reads fixed-capacity windows sized for the fullest window of any robot in any
step (robots gather at events; `benchmarks/grid_headroom.py`), so most slots hold nothing
(at 500 robots a robot's 2 x 2 cells hold 2.6 robots on average in 22 slots). A layout
without that padding (one pool of candidate pairs per arena, say) cannot do less work than
this program with capacities far below what real runs need: **the rows marked `bound`
overflow (their `overflow` column: entries dropped per run) and their results are not the
model's**; they are timings only, an upper bound on what removing the padding alone could
give. Variants (`Plan` fields; cell_capacity is per cell, a window row holds span x it):

- default: the plan's capacities (exact: overflow 0 in these runs);
- cap2: cell_capacity 2 (window rows of 4 and 6 slots);
- cap2 small keeps: also camera, radio and near candidates 8, 8, 4;
- cap1 tiny keeps: cell_capacity 1 and keeps 4, 4, 2.

Each program's best of --reps calls, the programs timed in turn (so load changes hit all
alike); robot-steps/s and the ratio to the 5-robot program (all pairs, exact camera).
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--robots", type=int, default=500)
ap.add_argument("--total", type=int, default=1000, help="robots per call")
ap.add_argument("--horizon", type=float, default=1.28, help="episode length (s)")
ap.add_argument("--reps", type=int, default=5)
ap.add_argument("--setting", default="fig9a")
ap.add_argument("--out", default=None, help="JSON file of the rows")
a = ap.parse_args()
if a.robots <= 5 or a.total < a.robots or a.reps < 1 or a.horizon <= 0:
    ap.error(f"--robots {a.robots} (> 5), --total {a.total} (>= robots), --reps {a.reps} "
             f"(>= 1), --horizon {a.horizon} (> 0)")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import mjxswarm as mx  # noqa: E402
from mjxswarm import presets  # noqa: E402
from bench_scaling import config_for  # noqa: E402

VARIANTS = {
    "default": {},
    "cap2 (bound)": dict(cell_capacity=2),
    "cap2 small keeps (bound)": dict(cell_capacity=2, camera_candidates=8, radio_candidates=8,
                                     near_candidates=4),
    "cap1 tiny keeps (bound)": dict(cell_capacity=1, camera_candidates=4, radio_candidates=4,
                                    near_candidates=2),
}


def program(n: int, camera_range: float, batch: int, fields: dict | None):
    cfg = config_for(n, camera_range, a.horizon)
    plan = mx.plan_for(cfg, batch)
    if fields is not None:
        plan = plan.replace(neighbours="grid", **fields)
    params = mx.Params.stack([presets.get(a.setting).params] * batch)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    t = time.perf_counter()
    c = mx.evaluate_fn(cfg, plan, batch=batch).lower(params, keys).compile()
    comp = time.perf_counter() - t

    def call():
        return jax.block_until_ready(c(params, keys))
    return dict(call=call, compile_s=comp, robot_steps=batch * n * cfg.n_steps, batch=batch,
                plan=str(plan))


progs = {"5 robots": program(5, math.inf, a.total // 5, None)}
for name, fields in VARIANTS.items():
    progs[name] = program(a.robots, 1.0, a.total // a.robots, fields)
    print(f"compiled {name}: {progs[name]['compile_s']:.1f} s", flush=True)
over = {}
for name, p in progs.items():
    out = p["call"]()
    over[name] = float(np.mean(np.asarray(out["neighbour_overflow"]))) \
        if "neighbour_overflow" in out else 0.0
best = {name: math.inf for name in progs}
for _ in range(a.reps):
    for name, p in progs.items():
        t = time.perf_counter()
        p["call"]()
        best[name] = min(best[name], time.perf_counter() - t)
ref = progs["5 robots"]["robot_steps"] / best["5 robots"]
rows = []
print(f"\n| program | robots | batch | robot-steps/s | vs 5 robots | overflow per run |")
print("|---|---:|---:|---:|---:|---:|")
for name, p in progs.items():
    rate = p["robot_steps"] / best[name]
    rows.append(dict(program=name, robots=5 if name == "5 robots" else a.robots,
                     batch=p["batch"], robot_steps_per_s=rate, ratio=rate / ref,
                     best_s=best[name], compile_s=p["compile_s"], overflow=over[name],
                     plan=p["plan"]))
    print(f"| {name} | {rows[-1]['robots']} | {p['batch']} | {rate:.3e} | {rate / ref:.3f} "
          f"| {over[name]:.1f} |")
if a.out:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    except OSError:
        rev = ""
    meta = dict(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                git=rev, machine=platform.processor() or platform.machine(),
                cpus=os.cpu_count(), jax=jax.__version__, backend=jax.default_backend(),
                load=os.getloadavg()[0], horizon_s=a.horizon, total=a.total, reps=a.reps,
                setting=a.setting)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(dict(meta=meta, rows=rows), f, indent=1)
    os.replace(tmp, a.out)
