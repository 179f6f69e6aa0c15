"""Same process, timed alternately: the 5-robot default (all pairs, exact camera, batch 64)
against 500 robots on the grid (batch 1, camera_range 1 m, the paper's density) with another
version of mjxswarm/neighbours.py and with this tree's (issue 17, item 3 on the CPU).

    git show main:mjxswarm/neighbours.py > /tmp/nb_main.py
    python benchmarks/grid_ab.py /tmp/nb_main.py [--reps 10] [--out FILE.json]

On a shared machine the ratio of two separate runs moves with the load (the 5-robot batch
suffers more than the single 500-robot arena); here every variant sees the same load. The
other version is imported as a module of this package (same config, sim, events), so only
the neighbour code differs; the two 500-robot programs' outputs are compared bit for bit.
"""
import argparse
import contextlib
import importlib.util
import json
import math
import os
import sys
import time
def load(name, path):
    spec = importlib.util.spec_from_file_location("mjxswarm.nb_" + name, path)
    mod = importlib.util.module_from_spec(spec); sys.modules["mjxswarm.nb_" + name] = mod; spec.loader.exec_module(mod)
    return mod
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("other", help="the other neighbours.py")
ap.add_argument("--reps", type=int, default=8)
ap.add_argument("--out", default=None)
a = ap.parse_args()
import jax, jax.numpy as jnp  # noqa: E402
import mjxswarm as mx  # noqa: E402
from mjxswarm import sim, events, presets, neighbours as new  # noqa: E402
old = load("other", a.other)
if not hasattr(old, "finishing"):   # a version before the respawn's slots: every event
    # drawn and tested as it was (plus a scatter of the M events' rows onto themselves)
    old.finishing = lambda lay, done: (jnp.arange(done.shape[0], dtype=jnp.int32),
                                       jnp.zeros((), jnp.int32))
    old.respawn_overflow = lambda lay, completed: jnp.zeros((), jnp.int32)
@contextlib.contextmanager
def use(mod):
    saved = sim.neighbours, events.neighbours, sys.modules["mjxswarm.neighbours"]
    sim.neighbours = events.neighbours = sys.modules["mjxswarm.neighbours"] = mod
    try: yield
    finally: sim.neighbours, events.neighbours, sys.modules["mjxswarm.neighbours"] = saved
def cfg_for(n, rng): return mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5), camera_range=rng, horizon_s=1.28)
p = presets.get("fig9a").params
jobs = {}
for name, n, rng, mod in (("5 all pairs exact", 5, math.inf, new), ("500 grid other", 500, 1.0, old), ("500 grid this tree", 500, 1.0, new)):
    cfg = cfg_for(n, rng); batch = 320 // n if n < 320 else 1
    plan = mx.plan_for(cfg, batch)
    P = mx.Params.stack([p] * batch); K = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    with use(mod):
        t0, c0 = time.perf_counter(), time.process_time()
        f = mx.evaluate_fn(cfg, plan, batch=batch).lower(P, K).compile()
        cw, cc = time.perf_counter() - t0, time.process_time() - c0
    jobs[name] = (f, P, K, batch * n * cfg.n_steps, cw, cc)
    print(name, plan.neighbours, "compile wall", round(cw, 2), "CPU", round(cc, 2), flush=True)
outs = {k: jax.block_until_ready(j[0](j[1], j[2])) for k, j in jobs.items()}
same = all(bool(jnp.all(outs["500 grid other"][k] == outs["500 grid this tree"][k])) for k in outs["500 grid other"])
print("500-robot outputs identical (other vs this tree):", same, "overflow", float(outs["500 grid this tree"]["neighbour_overflow"][0]))
best = {k: math.inf for k in jobs}
for _ in range(a.reps):
    for k, (f, P, K, *_r) in jobs.items():
        t = time.perf_counter(); jax.block_until_ready(f(P, K)); best[k] = min(best[k], time.perf_counter() - t)
base = jobs["5 all pairs exact"][3] / best["5 all pairs exact"]
rows = []
for k, (f, P, K, rs, cw, cc) in jobs.items():
    rate = rs / best[k]
    rows.append(dict(variant=k, robot_steps_per_s=rate, vs_5=rate / base, run_s=best[k], compile_s=cw, compile_cpu_s=cc))
    print(f"{k:20s} {rate:.3g} robot-steps/s  vs 5-robot {rate/base:.3f}  compile wall {cw:.1f} CPU {cc:.1f}")
print("load", os.getloadavg())
if a.out:
    meta = dict(date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), load=os.getloadavg(),
                cpus=os.cpu_count(), jax=jax.__version__, other=a.other, identical=same,
                horizon_s=1.28, setting="fig9a", reps=a.reps)
    with open(a.out + ".tmp", "w") as fh:
        json.dump(dict(meta=meta, rows=rows), fh, indent=1)
    os.replace(a.out + ".tmp", a.out)
