"""The CPU plan's XLA compiler options (`Plan.xla_options`) against none, in one process,
the programs timed in turn (separate processes on the 2-core CPU swing 30 %).

    python benchmarks/xla_options_ab.py [--total 1000] [--horizon 6.4] [--reps 7]
           [--host-devices N] [--mjx BATCH] [--out FILE.json]

Programs: the paper's 5-robot config (the default plan: all pairs, exact camera),
`Config.reference()`, and 500 robots at issue 17's density (the grid; bench_scaling.py's
config), and with --mjx the paper's config on the MJX backend, each with batch = total //
robots (MJX: --mjx; sharded over --host-devices XLA host devices,
as the command lines run), fig9a; each compiled with the plan's options and with
`xla_options=()`. Prints each program's best of --reps calls (robot-steps/s), the speed
with the options over the speed without, and whether both give the same outputs bit for
bit.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--total", type=int, default=1000, help="robots per call")
    ap.add_argument("--horizon", type=float, default=6.4, help="episode length (s)")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--host-devices", type=int, default=1,
                    help="XLA host devices the batch is sharded over (set before jax starts)")
    ap.add_argument("--mjx", type=int, default=0, metavar="BATCH",
                    help="also the paper's config on the MJX backend, this many arenas "
                         "(needs mujoco-mjx)")
    ap.add_argument("--out", default=None, help="JSON file of the rows")
    a = ap.parse_args(argv)
    if a.total < 500 or a.reps < 1 or not a.horizon > 0 or a.host_devices < 1 or a.mjx < 0:
        ap.error(f"--total {a.total} (>= 500), --reps {a.reps} (>= 1), --horizon {a.horizon} "
                 f"(> 0), --host-devices {a.host_devices} (>= 1), --mjx {a.mjx} (>= 0)")
    if a.host_devices > 1:
        from mjxswarm import host
        if host.show_as(a.host_devices) is None and host.FLAG not in os.environ.get("XLA_FLAGS", ""):
            ap.error("--host-devices: jax started before the flag could be set")

    import jax
    import numpy as np
    import mjxswarm as mx
    from mjxswarm import presets, sim
    import plan_ab
    from bench_scaling import config_for

    configs = {"5 robots": mx.Config(horizon_s=a.horizon),
               "reference": mx.Config.reference(horizon_s=a.horizon),
               "500 robots, grid": config_for(500, 1.0, a.horizon)}
    if a.mjx:
        configs["5 robots, MJX"] = mx.Config(backend="mjx", horizon_s=a.horizon)
    progs = {}
    for name, cfg in configs.items():
        batch = max(a.host_devices, a.mjx if cfg.backend == "mjx" else a.total // cfg.n_robots)
        params = mx.Params.stack([presets.get("fig9a").params] * batch)
        keys = sim._run_keys(0, np.zeros(batch, np.uint32), np.arange(batch, dtype=np.uint32))
        params, keys = sim._place(params, keys, a.host_devices)
        plan = mx.plan_for(cfg, batch, a.host_devices)
        if not plan.xla_options:
            ap.error(f"the plan for {name} has no XLA options on this platform "
                     f"({jax.default_backend()}): nothing to compare")
        for opts in (plan.xla_options, ()):
            t = time.perf_counter()
            c = sim._evaluate_planned.lower(cfg, plan.replace(xla_options=opts), params,
                                            keys).compile()
            progs[(name, opts)] = dict(call=(lambda c=c, p=params, k=keys:
                                             jax.block_until_ready(c(p, k))),
                                       compile_s=time.perf_counter() - t, batch=batch,
                                       robot_steps=batch * cfg.n_robots * cfg.n_steps)
        print(f"compiled {name} (batch {batch})", flush=True)
    outs = {k: {f: np.asarray(v) for f, v in p["call"]().items()} for k, p in progs.items()}
    best = {k: math.inf for k in progs}
    for _ in range(a.reps):
        for k, p in progs.items():
            t = time.perf_counter()
            p["call"]()
            best[k] = min(best[k], time.perf_counter() - t)
    rows = []
    print("\n| program | batch | robot-steps/s, plan's options | without | with / without "
          "| outputs equal |")
    print("|---|---:|---:|---:|---:|---|")
    for name, cfg in configs.items():
        on, off = [k for k in progs if k[0] == name]
        r_on, r_off = (progs[k]["robot_steps"] / best[k] for k in (on, off))
        same = all(np.array_equal(outs[on][f], outs[off][f], equal_nan=True) for f in outs[on])
        rows.append(dict(program=name, batch=progs[on]["batch"], options=[list(o) for o in on[1]],
                         robot_steps_per_s=r_on, without=r_off, speedup=r_on / r_off,
                         same_outputs=bool(same), compile_s=progs[on]["compile_s"],
                         compile_without_s=progs[off]["compile_s"]))
        print(f"| {name} | {progs[on]['batch']} | {r_on:.3e} | {r_off:.3e} | "
              f"{r_on / r_off:.3f} | {'yes' if same else 'NO'} |")
    if a.out:
        plan_ab.write(a.out, rows, dict(host_devices=a.host_devices, total=a.total,
                                        horizon_s=a.horizon, reps=a.reps, setting="fig9a"))

if __name__ == "__main__":
    main()
