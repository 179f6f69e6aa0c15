"""Robot-steps per second and compile time against swarm size, all-pairs vs neighbour grid.

Constant density (docs/scaling.md): n robots, 2 n events (the paper's 10 per 5 robots) in
an arena of side 1.6 m * sqrt(n / 5); the same total robot count per call
(batch = total // n arenas; each row records its batch). Every size runs
Config.camera_range = RANGE (default 1.0 m)
on both paths, so both compute the same model (the grid's results equal the all-pairs
ones unless a table overflows: the `overflow` column, mean entries dropped per run);
the first row is the paper's 5-robot config with the exact camera for reference.

    python benchmarks/bench_scaling.py                 # the 2-core CPU: 5 .. 500 robots
    python benchmarks/bench_scaling.py --gpu           # one GPU: 5, 50, 500, 2000 robots, <= ~3 min

Writes a JSON of the rows (--out) and prints a markdown table. Times: compile = lower +
compile of `evaluate_fn` (wall, and this process's CPU seconds: compile_cpu_s); run = the
best of --repeats calls of the compiled program, after one warm-up call. The reference
program stays compiled and is timed again beside every row, in turn with it (row,
reference, row, ...): the ratio column divides by that paired figure (`reference_rate`),
not by the first row's. On the 2-core CPU the same program's speed moved by a third with
what ran before it in the process (docs/performance.md, "Session of 2026-12-18 (eighth)"),
so only same-moment pairs give the issue's ratio.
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

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import mjxswarm as mx  # noqa: E402
from mjxswarm import host, neighbours, presets, sim  # noqa: E402


def config_for(n: int, camera_range: float, horizon_s: float) -> mx.Config:
    return mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5),
                     camera_range=camera_range, horizon_s=horizon_s)


def best_of(call, repeats: int, reference=None) -> tuple[float, float | None]:
    """Best wall seconds of `repeats` calls of `call` (and of `reference`, timed in turn
    with it when given)."""
    best, best_ref = math.inf, math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - t0)
        if reference is not None:
            t0 = time.perf_counter()
            reference()
            best_ref = min(best_ref, time.perf_counter() - t0)
    return best, (best_ref if reference is not None else None)


def measure(config: mx.Config, mode: str, batch: int, repeats: int, setting: str,
            chain_limit: int = 0, devices: int = 1, near_candidates: int | None = None,
            reference: dict | None = None) -> dict:
    """One row: compile and time `evaluate_fn` of `batch` arenas. With `reference` (a row
    from an earlier call, which holds its program under "call"), that program is timed in
    turn with this one and the row's `reference_rate` is its robot-steps/s of the moment."""
    plan = mx.plan_for(config, batch, devices).replace(neighbours=mode)
    if mode == "grid" and chain_limit:
        plan = plan.replace(chain_limit=chain_limit)
    if mode == "grid" and near_candidates is not None:
        plan = plan.replace(near_candidates=near_candidates)
    params = mx.Params.stack([presets.get(setting).params] * batch)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    # the batch split over `devices` as `evaluate` splits it (padded to a multiple of the
    # device count; the padding's runs are not counted below)
    params, keys = sim._place(params, keys, devices)
    f = mx.evaluate_fn(config, plan, batch=keys.shape[0], devices=devices)
    t0, c0 = time.perf_counter(), time.process_time()
    compiled = f.lower(params, keys).compile()
    compile_s = time.perf_counter() - t0
    # this process's CPU seconds: on a shared machine less load-sensitive than wall time
    # (XLA's CPU compile is mostly one thread)
    compile_cpu_s = time.process_time() - c0
    out = jax.block_until_ready(compiled(params, keys))   # warm-up, and the outputs
    call = lambda: jax.block_until_ready(compiled(params, keys))  # noqa: E731
    best, best_ref = best_of(call, repeats, reference["call"] if reference else None)
    steps = config.n_steps
    row = dict(robots=config.n_robots, events=config.n_events, arena_m=round(config.arena_size, 3),
               camera_range=config.camera_range, mode=mode, batch=batch, devices=devices, steps=steps,
               compile_s=round(compile_s, 2), compile_cpu_s=round(compile_cpu_s, 2),
               run_s=round(best, 4),
               robot_steps_per_s=batch * config.n_robots * steps / best,
               reference_rate=(_robot_steps(reference) / best_ref if reference else None),
               tasks_per_robot=float(np.mean(np.asarray(out["tasks"])[:batch])) / config.n_robots,
               overflow=float(np.mean(np.asarray(out["neighbour_overflow"])[:batch])) if "neighbour_overflow" in out
               else 0.0)
    if mode == "grid":
        lay = neighbours.layout(config, plan)
        row["cells"] = lay.robots.side
        row["capacity"] = lay.robots.capacity
        row["near_keep"] = lay.near_keep
    row["call"] = call   # the compiled program, for pairing; not written
    return row


def _robot_steps(row: dict) -> int:
    """Robot-steps one call of a row's program advances."""
    return row["batch"] * row["robots"] * row["steps"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gpu", action="store_true", help="GPU sizes and batches (~3 min on an H100)")
    ap.add_argument("--sizes", type=int, nargs="*", help="robots per arena")
    ap.add_argument("--total", type=int, help="robots per call (batch = total // n)")
    ap.add_argument("--horizon", type=float, default=None, help="episode length (s)")
    ap.add_argument("--max-all-pairs", type=int, default=None,
                    help="largest size run on the all-pairs path (it is O(n^3) per arena)")
    ap.add_argument("--range", type=float, default=1.0, help="Config.camera_range (m)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--setting", default="fig9a")
    ap.add_argument("--chain-limit", type=int, default=0,
                    help="Plan.chain_limit for the grid rows (GPU plans: native reductions "
                    "over longer axes; 0: the plan's default)")
    ap.add_argument("--near-candidates", type=int, default=None,
                    help="Plan.near_candidates for the grid rows (default: the plan's, 8 on "
                    "CPUs, 0 = the whole window elsewhere)")
    ap.add_argument("--host-devices", type=int, default=1,
                    help="CPU: split each batch over this many XLA host devices "
                    "(mjxswarm.host.show_as: XLA_FLAGS, set before jax starts; "
                    "docs/performance.md: one device runs the large-swarm step on about one core)")
    ap.add_argument("--out", default=None, help="JSON file of the rows")
    ap.add_argument("--budget", type=float, default=None,
                    help="start no new measurement after this many seconds (default: 150 "
                    "with --gpu, none on the CPU); the rows so far are written")
    a = ap.parse_args(argv)
    gpu = a.gpu
    if a.host_devices < 1:
        ap.error(f"--host-devices {a.host_devices}: allowed an integer >= 1")
    if a.near_candidates is not None and a.near_candidates < 0:
        ap.error(f"--near-candidates {a.near_candidates}: allowed an integer >= 0")
    host.show_as(a.host_devices)   # before the first computation: jax's CPU client reads it
    if a.host_devices > 1 and (gpu or jax.default_backend() != "cpu"
                               or jax.local_device_count() != a.host_devices):
        ap.error(f"--host-devices {a.host_devices}: only for the CPU backend, from the command "
                 f"line (this process has {jax.local_device_count()} "
                 f"{jax.default_backend()} device(s))")
    sizes = a.sizes or ([5, 50, 500, 2000] if gpu else [5, 20, 50, 100, 200, 500])
    budget = a.budget if a.budget is not None else (150.0 if gpu else math.inf)
    began = time.perf_counter()
    # the issue compares at the same total robot count per call: 1000 on the CPU divides
    # evenly by every default size (batches 200, 50, 20, 10, 5, 2); 40,960 on a GPU (the
    # grid's batches 819, 81, 20 hold 40,950, 40,500 and 40,000 robots)
    total = a.total or (5 * 8192 if gpu else 1000)
    horizon = a.horizon or (6.4 if gpu else 1.28)
    max_ap = a.max_all_pairs if a.max_all_pairs is not None else (50 if gpu else 100)
    rows = []

    def show(row):
        rows.append({k: v for k, v in row.items() if k != "call"})
        print(json.dumps(rows[-1]), flush=True)

    # the paper's config, exact camera, all pairs: the reference per-robot speed, its
    # program kept to be timed again beside every row
    ref = measure(config_for(5, math.inf, horizon), "all_pairs", total // 5, a.repeats,
                  a.setting, devices=a.host_devices)
    ref["reference_rate"] = ref["robot_steps_per_s"]
    show(dict(ref, note="exact camera"))
    jobs = [(n, mode) for n in sizes for mode in ("all_pairs", "grid")
            if not (mode == "all_pairs" and n > max_ap)]
    if gpu:   # what the targets need first, in case the budget runs out
        first = [j for j in jobs if j == (min(sizes), "all_pairs")]
        big = sorted((j for j in jobs if j[1] == "grid" and j[0] >= 500), key=lambda j: j[0])
        jobs = first + big + [j for j in jobs if j not in first and j not in big]
    for n, mode in jobs:
        if time.perf_counter() - began > budget:
            print(f"budget of {budget:g} s spent: {n} robots {mode} not run", flush=True)
            continue
        show(measure(config_for(n, a.range, horizon), mode, max(1, total // n), a.repeats,
                     a.setting, a.chain_limit, a.host_devices, a.near_candidates,
                     reference=ref))
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    except OSError:
        rev = "?"
    meta = dict(device=str(jax.devices()[0].device_kind), platform=jax.default_backend(),
                host=platform.node(), cpus=os.cpu_count(), jax=jax.__version__, revision=rev,
                date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                setting=a.setting, total_robots_per_call=total, horizon_s=horizon,
                chain_limit=a.chain_limit, host_devices=a.host_devices,
                near_candidates=a.near_candidates,
                load=os.getloadavg()[0] if hasattr(os, "getloadavg") else None)
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(dict(meta=meta, rows=rows), fh, indent=1)
        os.replace(tmp, a.out)
    print(f"\n{meta}\n")
    base = rows[0]["compile_s"]
    print("(5-robot at the time: the reference program's robot-steps/s timed in turn with the "
          "row; vs 5-robot exact divides by it)\n")
    print("| robots | arena (m) | path | batch | compile (s) | compile vs 5-robot | compile CPU (s) "
          "| robot-steps/s | 5-robot at the time | vs 5-robot exact | overflow/run |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (r["robots"], r["mode"] != "all_pairs" or not r.get("note"))):
        path = r["mode"] + (" (exact camera)" if r.get("note") else "")
        print(f"| {r['robots']} | {r['arena_m']} | {path} | {r['batch']} | {r['compile_s']} | "
              f"{r['compile_s'] / base:.2f} | {r.get('compile_cpu_s', float('nan'))} | "
              f"{r['robot_steps_per_s']:.3g} | {r['reference_rate']:.3g} | "
              f"{r['robot_steps_per_s'] / r['reference_rate']:.2f} | {r['overflow']:g} |")


if __name__ == "__main__":
    main()
