"""Same process, timed alternately at the same total robot count per call: the 5-robot
default (all pairs, exact camera) against N robots on the grid with this tree's
mjxswarm/sim.py and with another version of it (issue 17, CPU).

    git show e27b2c9:mjxswarm/sim.py > /tmp/sim_other.py
    python benchmarks/sim_ab.py /tmp/sim_other.py [--robots 500] [--total 1000] [--reps 8]
                                [--out FILE.json]

The other sim.py is imported as a module of this package (same neighbours, events,
config), so only the reset, step and episode code differs; the two N-robot programs'
outputs are compared bit for bit. Batches: total // 5 and total // N arenas.
"""
import argparse
import importlib.util
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("other", help="the other sim.py")
ap.add_argument("--robots", type=int, default=500)
ap.add_argument("--total", type=int, default=1000)
ap.add_argument("--reps", type=int, default=8)
ap.add_argument("--horizon", type=float, default=1.28)
ap.add_argument("--out", default=None)
a = ap.parse_args()
import jax, jax.numpy as jnp, numpy as np  # noqa: E402
import mjxswarm as mx  # noqa: E402
from mjxswarm import presets  # noqa: E402
from bench_scaling import config_for  # noqa: E402
spec = importlib.util.spec_from_file_location("mjxswarm.sim_other", a.other)
other = importlib.util.module_from_spec(spec)
sys.modules["mjxswarm.sim_other"] = other
spec.loader.exec_module(other)


def program(mod, n, camera_range, batch, mode):
    cfg = config_for(n, camera_range, a.horizon)
    plan = mx.plan_for(cfg, batch).replace(neighbours=mode)
    params = mx.Params.stack([presets.get("fig9a").params] * batch)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    t = time.perf_counter()
    c = mod.evaluate_fn(cfg, plan, batch=batch).lower(params, keys).compile()
    return (lambda: jax.block_until_ready(c(params, keys))), time.perf_counter() - t, \
        batch * n * cfg.n_steps, batch


progs = {"5 all pairs exact": program(mx.sim, 5, math.inf, a.total // 5, "all_pairs"),
         f"{a.robots} grid this tree": program(mx.sim, a.robots, 1.0, max(1, a.total // a.robots), "grid"),
         f"{a.robots} grid other": program(other, a.robots, 1.0, max(1, a.total // a.robots), "grid")}
outs = {k: p[0]() for k, p in progs.items()}
mine, theirs = outs[f"{a.robots} grid this tree"], outs[f"{a.robots} grid other"]
same = all(np.array_equal(np.asarray(mine[f]), np.asarray(theirs[f])) for f in mine)
print("outputs identical (this tree vs other):", same, flush=True)
best = {k: math.inf for k in progs}
for _ in range(a.reps):
    for k, (f, *_r) in progs.items():
        t = time.perf_counter(); f(); best[k] = min(best[k], time.perf_counter() - t)
base = progs["5 all pairs exact"][2] / best["5 all pairs exact"]
rows = []
for k, (f, comp, rs, batch) in progs.items():
    rate = rs / best[k]
    rows.append(dict(variant=k, batch=batch, robot_steps_per_s=rate, vs_5=rate / base,
                     run_s=best[k], compile_s=comp))
    print(f"{k:22s} batch {batch:4d} compile {comp:6.2f} s  best {best[k] * 1e3:8.2f} ms  "
          f"{rate:.3e} robot-steps/s  vs 5-robot {rate / base:.3f}")
if a.out:
    meta = dict(date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), load=os.getloadavg(),
                cpus=os.cpu_count(), jax=jax.__version__, other=a.other, identical=same,
                horizon_s=a.horizon, total=a.total, setting="fig9a", reps=a.reps)
    with open(a.out + ".tmp", "w") as fh:
        json.dump(dict(meta=meta, rows=rows), fh, indent=1)
    os.replace(a.out + ".tmp", a.out)
