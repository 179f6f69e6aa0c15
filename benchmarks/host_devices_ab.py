"""CPU: the batch split over several XLA host devices against one device, same process,
timed alternately, at the same total robot count per call (issue 17, the 2-core CPU).

    python benchmarks/host_devices_ab.py [--devices 1 2 4] [--robots 500] [--total 1000]
                                         [--near-candidates K ...] [--reps 8] [--out FILE.json]

The process starts with XLA_FLAGS=--xla_force_host_platform_device_count=max(devices),
so that the CPU shows that many devices; each program is `evaluate_fn(..., devices=d)`
on a batch sharded over the first d of them (`sim.evaluate`'s own placement: the batch
padded to a multiple of d, the padding's runs not counted). Programs: the 5-robot default
(all pairs, exact camera, total // 5 arenas) and N robots on the grid (total // N arenas),
each on every device count (the grid also with each `Plan.near_candidates` asked for,
default the plan's); every program's outputs are compared bit for bit with its one-device
form (the grid's: with the first near_candidates asked for). A single device runs the step's thunks mostly one after another (the
500-robot program's thunks are small); devices run their shards at the same time.
"""
import argparse
import json
import math
import os
import sys
import time

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4])
ap.add_argument("--robots", type=int, default=500)
ap.add_argument("--total", type=int, default=1000)
ap.add_argument("--reps", type=int, default=8)
ap.add_argument("--horizon", type=float, default=1.28)
ap.add_argument("--setting", default="fig9a")
ap.add_argument("--near-candidates", type=int, nargs="+", default=None,
                help="Plan.near_candidates of the grid programs (default: the plan's)")
ap.add_argument("--out", default=None)
a = ap.parse_args()
if min(a.devices) < 1 or 1 not in a.devices:
    ap.error(f"--devices {a.devices}: each must be >= 1, and 1 must be among them (the baseline)")
if a.near_candidates is not None and min(a.near_candidates) < 0:
    ap.error(f"--near-candidates {a.near_candidates}: each must be >= 0")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mjxswarm import host  # noqa: E402

host.show_as(max(a.devices))   # before the first computation: jax's CPU client reads it
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import mjxswarm as mx  # noqa: E402
from mjxswarm import presets, sim  # noqa: E402
from bench_scaling import config_for  # noqa: E402

if jax.default_backend() != "cpu" or jax.local_device_count() < max(a.devices):
    sys.exit(f"host_devices_ab.py measures {max(a.devices)} CPU devices; this process has "
             f"{jax.local_device_count()} {jax.default_backend()} device(s) (XLA_FLAGS may "
             "already name a count)")


def program(n: int, camera_range: float, batch: int, mode: str, devices: int, near=None):
    cfg = config_for(n, camera_range, a.horizon)
    plan = mx.plan_for(cfg, batch, devices).replace(neighbours=mode)
    if near is not None:
        plan = plan.replace(near_candidates=near)
    params = mx.Params.stack([presets.get(a.setting).params] * batch)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    params, keys = sim._place(params, keys, devices)
    t = time.perf_counter()
    c = mx.evaluate_fn(cfg, plan, batch=keys.shape[0], devices=devices).lower(params, keys).compile()
    comp = time.perf_counter() - t
    return (lambda: jax.block_until_ready(c(params, keys))), comp, batch * n * cfg.n_steps, batch


nears = a.near_candidates or [None]
sizes = [(5, math.inf, "all_pairs", None)] + [(a.robots, 1.0, "grid", k) for k in nears]
progs = {}
for n, rng, mode, k in sizes:
    for d in sorted(a.devices):
        progs[(n, d, k)] = program(n, rng, max(1, a.total // n), mode, d, k)
        print(f"compiled {n} robots on {d} device(s), near_candidates {k}: "
              f"{progs[(n, d, k)][1]:.1f} s", flush=True)
outs = {key: p[0]() for key, p in progs.items()}
identical = {}
for (n, d, k) in progs:
    b = progs[(n, d, k)][3]
    base = outs[(n, 1, None if n == 5 else nears[0])]
    identical[f"{n}x{d}/{k}"] = all(np.array_equal(np.asarray(outs[(n, d, k)][f])[:b],
                                                   np.asarray(base[f])[:b]) for f in base)
print("outputs identical to one device (and the first near_candidates):", identical, flush=True)
best = {k: math.inf for k in progs}
for _ in range(a.reps):
    for k, (f, *_r) in progs.items():
        t = time.perf_counter()
        f()
        best[k] = min(best[k], time.perf_counter() - t)
ref = progs[(5, 1, None)][2] / best[(5, 1, None)]
rows = []
for (n, d, k), (f, comp, rs, batch) in progs.items():
    rate = rs / best[(n, d, k)]
    ref_d = progs[(5, d, None)][2] / best[(5, d, None)]
    rows.append(dict(robots=n, devices=d, batch=batch, near_candidates=k, compile_s=round(comp, 2),
                     run_s=best[(n, d, k)], robot_steps_per_s=rate, vs_5_one_device=rate / ref,
                     vs_5_same_devices=rate / ref_d, identical=identical[f"{n}x{d}/{k}"]))
    print(f"{n:4d} robots, {d} device(s), batch {batch:4d}, near {k}: compile {comp:5.1f} s, "
          f"best {best[(n, d, k)] * 1e3:8.2f} ms, {rate:.3e} robot-steps/s, vs 5 robots on "
          f"1 device {rate / ref:.3f}, on {d} device(s) {rate / ref_d:.3f}")
if a.out:
    meta = dict(date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), load=os.getloadavg(),
                cpus=os.cpu_count(), jax=jax.__version__, total=a.total, horizon_s=a.horizon,
                setting=a.setting, reps=a.reps, devices=a.devices,
                near_candidates=a.near_candidates)
    with open(a.out + ".tmp", "w") as fh:
        json.dump(dict(meta=meta, rows=rows), fh, indent=1)
    os.replace(a.out + ".tmp", a.out)
