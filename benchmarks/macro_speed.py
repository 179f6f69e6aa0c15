"""Settings per second: the macroscopic model (macro.evaluate) vs the simulation (sim.simulate)
on the same machine in one process, both after compilation.

A "setting" of the simulation is what the paper reports per setting: `--runs` runs (default
40) of the full horizon, averaged; a setting of the macroscopic model is one evaluation
(the expectation directly). Prints a JSON line per measurement and the ratio.

    nice python benchmarks/macro_speed.py [--sim-settings 4] [--runs 40] [--batches 18,1024,8192]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import numpy as np

from mjxswarm import macro, presets, sim
from mjxswarm.config import Config, Params


def batch_of(n: int) -> Params:
    p = presets.batch()
    idx = np.arange(n) % len(presets.NAMES)
    return Params(**{k: v[idx] for k, v in p.to_dict().items()})


def timed(f, repeats: int = 3) -> float:
    f()                                   # compile
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-settings", type=int, default=4)
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--batches", default="1,18,1024,8192")
    a = ap.parse_args(argv)
    cfg = Config()
    info = dict(date_utc=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), jax=jax.__version__,
                backend=jax.default_backend(), device=str(jax.devices()[0]), cpus=os.cpu_count(),
                load_average=os.getloadavg())
    print(json.dumps(info), flush=True)
    macro_rate = {}
    for b in [int(x) for x in a.batches.split(",")]:
        p = batch_of(b) if b > 1 else presets.get("fig3a").params
        t = timed(lambda: macro.evaluate(cfg, p))
        macro_rate[b] = b / t
        print(json.dumps(dict(what="macro.evaluate", batch=b, seconds=t, settings_per_s=b / t)), flush=True)
    p = batch_of(a.sim_settings)
    t = timed(lambda: sim.simulate(cfg, p, runs=a.runs, seed=0), repeats=1)
    sim_rate = a.sim_settings / t
    print(json.dumps(dict(what="sim.simulate", settings=a.sim_settings, runs=a.runs, seconds=t,
                          settings_per_s=sim_rate, arena_steps_per_s=a.sim_settings * a.runs * cfg.n_steps / t)),
          flush=True)
    best = max(macro_rate.values())
    print(json.dumps(dict(ratio_best_macro_to_sim=best / sim_rate,
                          ratio_per_run=best / (sim_rate * a.runs),
                          load_average_end=os.getloadavg())), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
