"""Plan variants of the N-robot grid program against each other and the 5-robot reference,
in one process, timed in turn (issue 17; the 2-core CPU, where separate runs swing 30 %).

    python benchmarks/plan_ab.py camera_candidates=16 camera_candidates=24
           [--robots 500] [--total 1000] [--horizon 1.28] [--reps 6] [--out FILE.json]

Each positional argument is one variant: comma-separated Plan FIELD=VALUE pairs replaced in
`plan_for`'s plan (an empty string: the plan as it is). Constant density as
bench_scaling.py (arena 1.6 m * sqrt(n / 5), 2 n events, camera_range 1 m), fig9a,
total // n arenas per call; the reference: 5 robots, all pairs, exact camera, total // 5
arenas. Prints each program's best of --reps calls (robot-steps/s, ratio to the 5-robot
program and to the first variant), whether each variant's outputs equal the first's bit
for bit, and each variant's `neighbour_overflow` per run.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import mjxswarm as mx  # noqa: E402
from mjxswarm import presets  # noqa: E402
from bench_scaling import config_for  # noqa: E402

FIELDS = [f.name for f in dataclasses.fields(mx.Plan)]
REFERENCE = "5 robots"


def parse(variant: str) -> dict:
    """Plan fields of a variant "FIELD=VALUE,..." (integers where they read as such)."""
    out = {}
    for item in filter(None, variant.split(",")):
        key, sep, value = item.partition("=")
        if not sep or key not in FIELDS:
            raise ValueError(f"variant {variant!r}: {item!r} is not FIELD=VALUE with FIELD one "
                             f"of {', '.join(FIELDS)}")
        out[key] = int(value) if value.lstrip("-").isdigit() else value
    return out


def program(n: int, fields: dict | None, total: int, horizon: float, setting: str) -> dict:
    """The compiled evaluate_fn of total // n arenas of n robots: the 5-robot reference
    (fields None: all pairs, exact camera) or the grid with `fields` replaced."""
    batch = max(1, total // n)
    cfg = config_for(n, math.inf if fields is None else 1.0, horizon)
    plan = mx.plan_for(cfg, batch)
    if fields is not None:
        plan = plan.replace(neighbours="grid", **fields)
    params = mx.Params.stack([presets.get(setting).params] * batch)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    t = time.perf_counter()
    c = mx.evaluate_fn(cfg, plan, batch=batch).lower(params, keys).compile()
    comp = time.perf_counter() - t
    return dict(call=lambda: jax.block_until_ready(c(params, keys)), compile_s=comp,
                robot_steps=batch * n * cfg.n_steps, batch=batch, robots=n, plan=str(plan))


def compare(progs: dict, reps: int, first: str) -> list[dict]:
    """Time the programs in turn (best of reps each); rows with the rate, the ratio to the
    reference and to `first`, bit-equality of outputs with first's, overflow per run."""
    outs = {k: p["call"]() for k, p in progs.items()}
    best = {k: math.inf for k in progs}
    for _ in range(reps):
        for k, p in progs.items():
            t = time.perf_counter()
            p["call"]()
            best[k] = min(best[k], time.perf_counter() - t)
    rate = {k: p["robot_steps"] / best[k] for k, p in progs.items()}
    rows = []
    for k, p in progs.items():
        grid = k != REFERENCE
        same = grid and all(np.array_equal(np.asarray(outs[k][f]), np.asarray(outs[first][f]))
                            for f in outs[first])
        rows.append(dict(program=k, robots=p["robots"], batch=p["batch"],
                         robot_steps_per_s=rate[k], ratio=rate[k] / rate[REFERENCE],
                         vs_first=rate[k] / rate[first] if grid else None,
                         same_as_first=bool(same),
                         overflow=float(np.mean(np.asarray(outs[k]["neighbour_overflow"])))
                         if grid else 0.0,
                         best_s=best[k], compile_s=p["compile_s"], plan=p["plan"]))
    return rows


def report(rows: list[dict], out: str | None, meta: dict) -> None:
    """Print the rows as a markdown table and write them (atomically) to `out`."""
    print("\n| program | robots | batch | robot-steps/s | vs 5 robots | vs first variant | "
          "outputs = first's | overflow per run |")
    print("|---|---:|---:|---:|---:|---:|---|---:|")
    for r in rows:
        grid = r["program"] != REFERENCE
        print(f"| {r['program']} | {r['robots']} | {r['batch']} | {r['robot_steps_per_s']:.3e} "
              f"| {r['ratio']:.3f} | {r['vs_first']:.3f} | {'yes' if r['same_as_first'] else 'no'} "
              f"| {r['overflow']:.1f} |" if grid else
              f"| {r['program']} | {r['robots']} | {r['batch']} | {r['robot_steps_per_s']:.3e} "
              f"| 1.000 | - | - | 0 |")
    if out:
        write(out, rows, meta)


def write(out: str, rows: list[dict], meta: dict) -> None:
    """Write {meta, rows} to `out` atomically, meta with the date, git revision, machine,
    jax version, backend and load average added."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    except OSError:
        rev = ""
    meta = dict(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                git=rev, machine=platform.processor() or platform.machine(),
                cpus=os.cpu_count(), jax=jax.__version__, backend=jax.default_backend(),
                load=os.getloadavg()[0], **meta)
    tmp = out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(dict(meta=meta, rows=rows), f, indent=1)
    os.replace(tmp, out)


def arguments(ap: argparse.ArgumentParser, reps: int) -> None:
    ap.add_argument("--robots", type=int, default=500)
    ap.add_argument("--total", type=int, default=1000, help="robots per call")
    ap.add_argument("--horizon", type=float, default=1.28, help="episode length (s)")
    ap.add_argument("--reps", type=int, default=reps)
    ap.add_argument("--setting", default="fig9a")
    ap.add_argument("--out", default=None, help="JSON file of the rows")


def check(ap: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    """Refuse `arguments`' values out of range (argparse's error: names value and range)."""
    if a.robots <= 5 or a.total < a.robots or a.reps < 1 or not a.horizon > 0:
        ap.error(f"--robots {a.robots} (> 5), --total {a.total} (>= robots), --reps {a.reps} "
                 f"(>= 1), --horizon {a.horizon} (> 0)")


def run(ap: argparse.ArgumentParser, a: argparse.Namespace, variants: dict,
        traced: dict | None = None, meta: dict | None = None) -> None:
    """Compile the reference and every variant {name: Plan fields}, compare, report.
    traced: {name: a context manager factory} a variant is compiled inside (benchmarks
    that change how the step is traced); meta: more entries for the JSON file's meta."""
    check(ap, a)
    progs = {REFERENCE: program(5, None, a.total, a.horizon, a.setting)}
    for name, fields in variants.items():
        with (traced or {}).get(name, contextlib.nullcontext)():
            progs[name] = program(a.robots, fields, a.total, a.horizon, a.setting)
        print(f"compiled {name}: {progs[name]['compile_s']:.1f} s", flush=True)
    rows = compare(progs, a.reps, next(iter(variants)))
    report(rows, a.out, dict(horizon_s=a.horizon, total=a.total, reps=a.reps,
                             setting=a.setting, variants=list(variants), **(meta or {})))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("variants", nargs="+", help="FIELD=VALUE[,FIELD=VALUE...] per variant")
    arguments(ap, 6)
    a = ap.parse_args(argv)
    try:
        variants = {v or "(the plan)": parse(v) for v in a.variants}
    except ValueError as e:
        ap.error(str(e))
    run(ap, a, variants)


if __name__ == "__main__":
    main()
