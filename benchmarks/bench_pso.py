"""Benchmark of a realistic PSO tuning run (issue 5, Speed): 5 parameters (pso_public.toml:
θ, n, δθ, α, β), 20 particles, 40 runs per evaluation with re-evaluation (Pareto mode
re-evaluates every personal best: 2 x 20 x 40 = 1600 episodes per iteration, one batched
simulate call), 30 iterations, 180 s episodes,
then the final re-evaluation (archive + start + the paper's 4 settings, 200 runs each,
in chunks of the iterations' batch of 1600 so the simulator compiles once).

Prints wall time split into compile (XLA tracing + lowering + backend compile, summed
from jax.monitoring events) and run (the rest), the steady per-iteration time and
arena-steps per second. With shrinking flags (--iterations, --horizon, --final-runs) it
also prints the full run's time EXTRAPOLATED from the measured steady rates: keep
--particles and --runs at their defaults so each call has the full run's batch size.

    python benchmarks/bench_pso.py                                  # the full run (GPU)
    python benchmarks/bench_pso.py --iterations 2 --horizon 9 --final-runs 10   # CPU, scaled
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import jax

REPO = Path(__file__).resolve().parents[1]
FULL = dict(particles=20, runs=40, iterations=30, horizon=180.0, final_runs=200)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--file", default=str(REPO / "sweeps" / "pso_public.toml"))
    ap.add_argument("--particles", type=int, default=FULL["particles"])
    ap.add_argument("--runs", type=int, default=FULL["runs"])
    ap.add_argument("--iterations", type=int, default=FULL["iterations"])
    ap.add_argument("--horizon", type=float, default=FULL["horizon"], help="episode length (s)")
    ap.add_argument("--final-runs", type=int, default=FULL["final_runs"])
    ap.add_argument("--out", help="output root (default: a temporary folder)")
    ap.add_argument("--json", help="also write the results to this JSON file")
    args = ap.parse_args()

    compile_events: dict[str, float] = {}
    compile_log: list[tuple[float, float]] = []     # (time the event was recorded, duration)

    def listen(event: str, duration: float, **_):
        if event.startswith("/jax/core/compile/"):
            compile_events[event] = compile_events.get(event, 0.0) + duration
            compile_log.append((time.perf_counter(), duration))

    jax.monitoring.register_event_duration_secs_listener(listen)

    from mjxswarm.pso import tune, tunespec
    spec = tunespec.load(args.file).with_overrides(
        particles=args.particles, runs=args.runs, iterations=args.iterations)
    spec = dataclasses.replace(spec, config=spec.config.replace(horizon_s=args.horizon),
                               final_runs=args.final_runs)
    dev = jax.devices()[0]
    steps = spec.config.n_steps
    e = spec.options.rows
    print(f"device: {dev.platform} {getattr(dev, 'device_kind', '')} x{jax.device_count()}; "
          f"jax {jax.__version__}; {spec.name}: {len(spec.space.names)} parameters, "
          f"{spec.options.particles} particles, {spec.runs} runs/evaluation, re-evaluation "
          f"{spec.options.reevaluate}, {spec.iterations} iterations, {args.horizon:g} s "
          f"episodes ({steps} steps), final {spec.final_runs} runs")
    load_before = os.getloadavg()
    out = args.out or tempfile.mkdtemp(prefix="bench_pso_")
    t0 = time.perf_counter()
    result = tune.run(spec, out, quiet=True)
    wall = time.perf_counter() - t0
    compile_s = sum(compile_events.values())
    it = result.timings["iteration_s"]
    steady = statistics.median(it[1:]) if len(it) > 1 else it[0]
    it_steps = e * spec.runs * steps
    final_cands = len(result.best["candidates"]) + len(result.best["paper_settings"])
    final_steps = final_cands * spec.final_runs * steps
    final_compile_s = sum(d for t, d in compile_log if t >= result.timings["final_started"])
    final_run_s = result.timings["final_s"] - final_compile_s
    res = {
        "device": f"{dev.platform} {getattr(dev, 'device_kind', '')}",
        "devices": jax.device_count(), "jax": jax.__version__,
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "particles": spec.options.particles, "runs": spec.runs, "iterations": spec.iterations,
        "horizon_s": args.horizon, "final_runs": spec.final_runs,
        "episodes_per_iteration": e * spec.runs, "final_settings": final_cands,
        "wall_s": wall, "compile_s": compile_s, "run_s": wall - compile_s,
        "first_iteration_s": it[0], "steady_iteration_s": steady,
        "iteration_arena_steps_per_s": it_steps / steady,
        "final_s": result.timings["final_s"], "final_compile_s": final_compile_s,
        "final_arena_steps_per_s": final_steps / final_run_s,
        "compile_events_s": compile_events,
        "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
    }
    print(f"load average (1 min) before {load_before[0]:.1f}, after {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} CPUs (other processes share the machine)")
    print(f"wall {wall:.1f} s = compile {compile_s:.1f} s + run {wall - compile_s:.1f} s")
    print(f"iterations: first {it[0]:.2f} s (compile included), steady {steady:.3f} s "
          f"({it_steps / steady:,.0f} arena-steps/s at batch {e * spec.runs}); "
          f"final re-evaluation {result.timings['final_s']:.2f} s ({final_cands} settings x "
          f"{spec.final_runs} runs; compile {final_compile_s:.1f} s of it)")
    scaled = (spec.iterations, args.horizon, spec.final_runs, spec.options.particles,
              spec.runs) != (FULL["iterations"], FULL["horizon"], FULL["final_runs"],
                             FULL["particles"], FULL["runs"])
    if scaled:
        full_steps = int(FULL["horizon"] / spec.config.dt + 1e-9)
        full_opts = spec.options.replace(particles=FULL["particles"],
                                         contenders=tunespec.FILE_DEFAULTS.get(spec.mode, {}).get(
                                             "contenders", spec.options.contenders))
        full_e = full_opts.rows
        full_iter = full_e * FULL["runs"] * full_steps / res["iteration_arena_steps_per_s"]
        # the full run's final re-evaluation: up to archive_size (Pareto) or
        # final_candidates (weighted) members + the start + the paper's settings, at the
        # iterations' measured rate ...
        members = (spec.options.archive_size if spec.mode == "pareto" else spec.final_candidates)
        full_cands = members + 1 + len(spec.compare)
        # ... in chunks of the iteration batch (tune.simulate_in_chunks), the last padded
        chunk = full_e * FULL["runs"]
        episodes = -(-full_cands * FULL["final_runs"] // chunk) * chunk
        full_final = episodes * full_steps / res["iteration_arena_steps_per_s"]
        est = compile_s + FULL["iterations"] * full_iter + full_final
        res["extrapolated_full_s"] = est
        same = (spec.options.particles, spec.runs) == (FULL["particles"], FULL["runs"])
        print(f"EXTRAPOLATED full run ({FULL['iterations']} iterations, {FULL['horizon']:g} s "
              f"episodes, final {FULL['final_runs']} runs; measured at "
              f"{'the same' if same else 'a SMALLER'} batch size): compile {compile_s:.0f} s + "
              f"{FULL['iterations']} x {full_iter:.1f} s + final ({full_cands} settings) "
              f"{full_final:.0f} s = {est:.0f} s "
              f"({est / 60:.1f} min)")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
