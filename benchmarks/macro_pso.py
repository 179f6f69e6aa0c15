"""PSO warm start: tune on the macroscopic model, then refine with the simulator, against a
simulator-only PSO, on the same objective (maximise N/T over theta, n, delta_theta).

Both arms use `mjxswarm.pso.minimize` with the same particles and PSO seed. Each simulated
row is ONE run of one setting (the PSO's re-evaluation of personal bests averages the
noise). The warm arm first runs a full PSO on `macro.evaluate` (no simulated runs), then
starts the simulator PSO with the macro optimum as particle 0 (`x0`) for fewer iterations.
Both arms end with `final_candidates` x `final_evaluations` fresh simulated runs, and the
returned point of each arm is then scored on `--assess` independent runs (another seed),
which is what the table compares (mean +- s.e.).

    nice python benchmarks/macro_pso.py --mode cpu    # small: 60 s episodes, few iterations
    python benchmarks/macro_pso.py --mode gpu         # the full-size comparison for one GPU

Writes benchmarks/data/macro_pso_<mode>.json.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

from mjxswarm import macro, sim
from mjxswarm.config import Config, Params
from mjxswarm.pso import minimize

DATA = Path(__file__).resolve().parent / "data"
# search box: theta (px), steepness n, delta_theta (px/step)
LOWER = np.array([1.0, 2.0, 0.0])
UPPER = np.array([20.0, 60.0, 0.1])
MODES = {
    "cpu": dict(horizon_s=60.0, particles=8, sim_iterations=8, warm_iterations=3,
                macro_iterations=40, final_candidates=3, final_evaluations=8, assess=40,
                seeds=(0, 1)),
    # about 75 sequential simulator iterations of 64 episodes of 180 s: a few minutes on one GPU
    "gpu": dict(horizon_s=180.0, particles=32, sim_iterations=20, warm_iterations=5,
                macro_iterations=60, final_candidates=5, final_evaluations=40, assess=400,
                seeds=(0, 1, 2)),
}


def to_params(x) -> Params:
    x = np.asarray(x, np.float64)
    return Params(theta=x[:, 0], steepness=x[:, 1], delta_theta=x[:, 2], comm_range=0.4)


class SimObjective:
    """-N/T of one fresh simulated run per row; counts the runs it simulates."""

    def __init__(self, config: Config, seed: int):
        self.config, self.seed, self.calls, self.runs = config, seed, 0, 0

    def __call__(self, x):
        p = to_params(x)
        n = p.batch_size
        ids = np.arange(n)
        runs = np.full(n, self.calls)          # a new run number each call: fresh noise
        df = sim.simulate_runs(self.config, p, ids, runs, seed=self.seed,
                               settings=ids + 1000 * self.calls)
        self.calls += 1
        self.runs += n
        return -df.tasks_per_min.to_numpy()


def assess(config: Config, x, runs: int, seed: int) -> tuple[float, float]:
    df = sim.simulate(config, to_params(np.asarray(x)[None]), runs=runs, seed=seed)
    v = df.tasks_per_min.to_numpy()
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=sorted(MODES), default="cpu")
    a = ap.parse_args(argv)
    m = MODES[a.mode]
    config = Config(horizon_s=m["horizon_s"])
    out = dict(mode=a.mode, settings=m, date_utc=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               device=str(jax.devices()[0]), load_average_start=os.getloadavg(), seeds=[])
    for seed in m["seeds"]:
        row = dict(pso_seed=seed)
        # --- macro PSO (no simulated runs) ---
        t0 = time.time()
        macro_f = lambda x: -macro.evaluate(config, to_params(x))["tasks_per_min"]   # noqa: E731
        r_macro = minimize(macro_f, (LOWER, UPPER), particles=m["particles"],
                           iterations=m["macro_iterations"], seed=seed)
        row["macro_x"], row["macro_predicted_nt"] = r_macro.x.tolist(), -r_macro.fun
        row["macro_seconds"] = time.time() - t0
        row["macro_evaluations"] = r_macro.nfev
        # --- arms on the simulator ---
        for arm, iters, x0 in (("sim_only", m["sim_iterations"], None),
                               ("warm", m["warm_iterations"], r_macro.x)):
            f = SimObjective(config, seed=100 + seed)
            t0 = time.time()
            r = minimize(f, (LOWER, UPPER), particles=m["particles"], iterations=iters, seed=seed,
                         x0=x0, final_candidates=m["final_candidates"],
                         final_evaluations=m["final_evaluations"])
            mean, se = assess(config, r.x, m["assess"], seed=7000 + seed)
            row[arm] = dict(x=r.x.tolist(), simulated_runs=f.runs, seconds=time.time() - t0,
                            pso_estimate=-r.fun, assessed_nt=mean, assessed_se=se,
                            assessed_runs=m["assess"])
            print(json.dumps({"seed": seed, "arm": arm, **row[arm]}), flush=True)
        # the macro optimum itself, scored on the simulator (zero tuning runs)
        mean, se = assess(config, r_macro.x, m["assess"], seed=7000 + seed)
        row["macro_only"] = dict(x=r_macro.x.tolist(), simulated_runs=0, assessed_nt=mean,
                                 assessed_se=se)
        print(json.dumps({"seed": seed, "arm": "macro_only", **row["macro_only"]}), flush=True)
        out["seeds"].append(row)
    out["load_average_end"] = os.getloadavg()
    DATA.mkdir(exist_ok=True)
    tmp = DATA / f"macro_pso_{a.mode}.json.tmp"
    tmp.write_text(json.dumps(out, indent=1))
    os.replace(tmp, DATA / f"macro_pso_{a.mode}.json")
    for arm in ("sim_only", "warm", "macro_only"):
        v = [s[arm]["assessed_nt"] for s in out["seeds"]]
        runs = [s[arm]["simulated_runs"] for s in out["seeds"]]
        print(f"{arm}: assessed N/T {np.mean(v):.2f} (per seed {np.round(v, 2).tolist()}), "
              f"simulated tuning runs {int(np.mean(runs))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
