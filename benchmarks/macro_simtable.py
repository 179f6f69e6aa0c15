"""Simulated reference tables for the macroscopic model's validation (docs/macroscopic.md).

Runs the microscopic planar simulation ONCE per part and caches each table under
benchmarks/data/ (atomic writes; a part whose file exists is skipped, so a rerun computes
only what is missing; --overwrite recomputes). Parts:

  paper_default    the 18 presets, 40 runs x 180 s, Config()            (seed 0)
  grid_default     theta x n grid, 40 runs x 180 s, Config()            (seed 0, setting ids 100+)
  paper_reference  the 18 presets, 40 runs x 180 s, Config.reference()  (seed 0)
  paper_default_seed1  the 18 presets again with seed 1 (a hold-out: independent runs)
  traces_default   fraction of robots in S1/S2/S3 per control step, mean over 20 runs,
                   for 4 presets, Config()                              (seed 1)

Each table's rows carry the part's wall time in a sidecar JSON (benchmarks/data/<part>.json:
wall seconds, runs, arena-steps, load average, date, jax version, git revision) so that the
simulation's settings-per-second can be compared with the macroscopic model's.

    nice python benchmarks/macro_simtable.py [--parts paper_default,grid_default] [--overwrite]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from mjxswarm import presets, sim
from mjxswarm.config import Config, Params

DATA = Path(__file__).resolve().parent / "data"
GRID_THETA = (2.0, 4.0, 6.0, 8.0, 12.0, 16.0)
GRID_N = (5.0, 10.0, 30.0, float("inf"))
TRACE_SETTINGS = ("fig3a", "fig3b", "fig5b", "fig9a")
PARTS = ("paper_default", "grid_default", "paper_reference", "traces_default", "paper_default_seed1")


def grid_params() -> tuple[Params, list[str]]:
    th, n = np.meshgrid(GRID_THETA, GRID_N, indexing="ij")
    labels = [f"theta={a:g},n={b:g}" for a, b in zip(th.ravel(), n.ravel())]
    return Params(theta=th.ravel(), steepness=n.ravel(), comm_range=0.4), labels


def _git_rev() -> str:
    try:
        return subprocess.check_output(["git", "rev-parse", "--short", "HEAD"],
                                       cwd=Path(__file__).parent, text=True).strip()
    except Exception:
        return "unknown"


def _atomic_csv(df: pd.DataFrame, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    df.to_csv(tmp, index=False)
    os.replace(tmp, path)


def _atomic_json(obj: dict, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def traces(config: Config, params: Params, runs: int, seed: int) -> np.ndarray:
    """(S, T, 3) mean fraction of robots in S1, S2, S3 at each control step (the state that
    drove the step), over `runs` runs of each setting; keys as `simulate`'s."""
    def one(p, key):
        def body(state, _):
            new, info = sim.step(config, p, state)
            frac = jnp.mean((info.fsm[:, None] == jnp.arange(3)).astype(jnp.float32), axis=0)
            return new, frac
        _, fr = jax.lax.scan(body, sim.reset(config, p, key), None, length=config.n_steps)
        return fr
    batched = jax.jit(jax.vmap(one, in_axes=(None, 0)))
    out = []
    for s in range(params.batch_size):
        keys = jnp.stack([sim.run_key(seed, s, r) for r in range(runs)])
        out.append(np.asarray(batched(params[s], keys)).mean(axis=0))
    return np.stack(out)


def run_part(part: str, runs: int) -> None:
    t0 = time.time()
    load0 = os.getloadavg()
    if part == "traces_default":
        p = presets.batch(TRACE_SETTINGS)
        fr = traces(Config(), p, runs=20, seed=1)
        rows = []
        for s, name in enumerate(TRACE_SETTINGS):
            for t in range(fr.shape[1]):
                rows.append((name, t, *fr[s, t]))
        df = pd.DataFrame(rows, columns=["label", "step", "frac_s1", "frac_s2", "frac_s3"])
        n_runs, steps = 20 * len(TRACE_SETTINGS), Config().n_steps
    else:
        if part.startswith("paper"):
            p, labels = presets.batch(), list(presets.NAMES)
            ids = None
        else:
            p, labels = grid_params()
            ids = 100 + np.arange(len(labels))
        config = Config.reference() if part.endswith("reference") else Config()
        seed = 1 if part.endswith("seed1") else 0
        df = sim.simulate(config, p, runs=runs, seed=seed, labels=labels, settings=ids)
        n_runs, steps = len(df), config.n_steps
    wall = time.time() - t0
    DATA.mkdir(exist_ok=True)
    _atomic_csv(df, DATA / f"macro_sim_{part}.csv")
    _atomic_json(dict(part=part, wall_s=wall, runs=int(n_runs), steps_per_run=int(steps),
                      arena_steps=int(n_runs * steps), arena_steps_per_s=n_runs * steps / wall,
                      load_average_start=load0, load_average_end=os.getloadavg(),
                      date_utc=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                      jax=jax.__version__, git=_git_rev(), cpu_count=os.cpu_count(),
                      backend=jax.default_backend()),
                 DATA / f"macro_sim_{part}.json")
    print(f"{part}: {n_runs} runs in {wall:.0f} s", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", default=",".join(PARTS))
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--overwrite", action="store_true")
    a = ap.parse_args(argv)
    for part in a.parts.split(","):
        if part not in PARTS:
            print(f"unknown part {part!r}: allowed {', '.join(PARTS)}", file=sys.stderr)
            return 2
        if (DATA / f"macro_sim_{part}.csv").exists() and not a.overwrite:
            print(f"{part}: cached, skipped", flush=True)
            continue
        run_part(part, a.runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
