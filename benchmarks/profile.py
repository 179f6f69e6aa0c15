"""Profiling the batched simulator, three ways (one script, one subcommand each):

    python benchmarks/profile.py hlo BATCH PATH       compiled HLO of `evaluate_fn` (for
                                                      counting kernels per step)
    python benchmarks/profile.py trace BATCH DIR      jax.profiler trace of one call and
                                                      the kernels taking the most GPU
                                                      time per simulated step
    python benchmarks/profile.py stages [BATCH]       wall time of each stage of one
                                                      control step, vmapped over a batch
    python benchmarks/profile.py rate [BATCH]         arena-steps/s of `evaluate_fn` (as
                                                      bench_sim) and the process's CPU time
                                                      per arena-step, the steadier number
                                                      on a shared machine
    python benchmarks/profile.py cpu [BATCH]          CPU: time of each stage inside the
                                                      compiled episode loop (XLA's thunks
                                                      from a jax.profiler trace, grouped by
                                                      the step's named scopes)

All use setting fig9a (public: every stage does work) and the default execution plan for
the batch (`mjxswarm.plan_for`; cpu takes `--plan FIELD=VALUE` to replace its fields);
--steps sets the episode length of hlo and trace.
"""
from __future__ import annotations

import argparse
import glob
import gzip
import json
import statistics
import time
from collections import defaultdict

import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import comms, events, presets, sensing


def _batch(b: int):
    params = jax.tree_util.tree_map(lambda a: np.repeat(a[None], b, 0), presets.get("fig9a").params)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(b, dtype=jnp.uint32))
    return params, keys


def hlo(batch: int, path: str, steps: int) -> None:
    cfg = mx.Config(horizon_s=steps * 0.064 + 1e-6)
    params, keys = _batch(batch)
    text = mx.evaluate_fn(cfg, batch=batch).lower(params, keys).compile().as_text()
    with open(path, "w") as f:
        f.write(text)
    print(f"wrote {path} ({len(text):,} characters)")


def _config(steps: int, robots: int = 5) -> mx.Config:
    """The paper's config for `steps` control steps; other robot counts at issue 17's
    constant density (as benchmarks/bench_scaling.py) with camera_range 1 m."""
    if robots == 5:
        return mx.Config(horizon_s=steps * 0.064 + 1e-6)
    return mx.Config(n_robots=robots, n_events=2 * robots, arena_size=1.6 * (robots / 5) ** 0.5,
                     camera_range=1.0, horizon_s=steps * 0.064 + 1e-6)


def trace(batch: int, out: str, steps: int, robots: int = 5) -> None:
    cfg = _config(steps, robots)
    params, keys = _batch(batch)
    fn = mx.evaluate_fn(cfg, batch=batch)
    jax.block_until_ready(fn(params, keys))
    with jax.profiler.trace(out):
        jax.block_until_ready(fn(params, keys))
    files = glob.glob(f"{out}/**/*.trace.json.gz", recursive=True)
    events_ = json.load(gzip.open(files[0]))["traceEvents"]
    pid_names = {e["pid"]: e["args"]["name"] for e in events_
                 if e.get("ph") == "M" and e.get("name") == "process_name"}
    total, count = defaultdict(float), defaultdict(int)
    for e in events_:
        if e.get("ph") == "X" and "gpu" in pid_names.get(e.get("pid"), "").lower():
            total[e["name"]] += e["dur"]
            count[e["name"]] += 1
    all_us = sum(total.values())
    n = cfg.n_steps
    print(f"GPU kernel time {all_us / 1e3:.2f} ms for {n} steps ({all_us / n:.1f} us/step), "
          f"{sum(count.values()) / n:.0f} kernels/step")
    for name, us in sorted(total.items(), key=lambda kv: -kv[1])[:25]:
        print(f"{us / n:8.1f} us/step {count[name] / n:5.1f}x  {name[:90]}")


def stages(batch: int, reps: int = 20) -> None:
    c = mx.Config()
    p = presets.get("fig9a").params
    _, keys = _batch(batch)
    plan = mx.plan_for(c, batch)
    st = jax.jit(jax.vmap(lambda k: mx.reset(c, p, k)))(keys)

    def time_it(name, f, *args):
        def planned(*a):
            with mx.execution.active(plan):
                return f(*a)
        g = jax.jit(jax.vmap(planned))
        jax.block_until_ready(g(*args))
        ts = []
        for _ in range(reps):
            t = time.perf_counter()
            jax.block_until_ready(g(*args))
            ts.append(time.perf_counter() - t)
        print(f"{name:12s} {statistics.median(ts) * 1e3:8.3f} ms per batch of {batch}", flush=True)

    time_it("full step", lambda s: mx.step(c, p, s)[0], st)
    time_it("sense", lambda s: mx.sim.sense(c, p, s), st)
    # the camera with its stimuli as the step computes them (with the plan's layout:
    # batch-minor on CPUs), then the batch-major camera alone and the stimuli alone
    time_it("cam+stimuli", lambda s: sensing.all_stimuli(c, s.pose, s.events_xy, s.events_colour), st)
    time_it("camera", lambda s: sensing.arena_camera_masks(c, s.pose, s.events_xy, s.events_colour), st)
    masks = jax.jit(jax.vmap(lambda s: sensing.arena_camera_masks(c, s.pose, s.events_xy, s.events_colour)))(st)
    time_it("stimuli", lambda m: sensing.mask_stimuli(m, c.camera_width), masks)
    time_it("ir", lambda s: sensing.ir_readings(c, s.pose), st)
    time_it("comms", lambda s: comms.hear(c, p, s), st)
    seen = jax.jit(jax.vmap(lambda s: mx.sim.sense(c, p, s)))(st)
    time_it("decide", lambda s, q, k: mx.controller.decide(c, p, s, q.stimulus, q.modulated, k),
            st, seen, keys)
    time_it("physics", lambda s: mx.sim.move(c, s, jnp.ones((c.n_robots, 2)) * 300), st)
    time_it("events", lambda s: events.process(c, p, s.key, s.pose[:, :2], s.events_xy,
                                               s.events_colour, s.events_work), st)


# One H100 SXM5 80GB HBM3 (NVIDIA's data sheet): HBM3 3.35 TB/s (a device-to-device copy
# reaches about 3.0 TB/s on the lent cards, docs/performance.md); 132 SMs at 1.98 GHz:
# FP32 128 lanes/SM/clock (3.3e13 elementwise ops/s, an FMA counting once), INT32 64
# (1.7e13/s), special-function units 16 (4.2e12 transcendentals/s).
H100 = {"bytes_per_s": 3.0e12, "ops_per_s": 3.3e13, "int_ops_per_s": 1.7e13,
        "transcendentals_per_s": 4.2e12}


def roofline(batch: int) -> list[dict]:
    """Per stage of the step (each vmapped over `batch` arenas under the GPU plan, the
    camera in its XLA form: the Pallas kernel cannot be lowered without a GPU): XLA's cost
    analysis per arena-step (elementwise ops of any dtype, transcendentals; bytes of the
    unfused program, where every op reads and writes memory, and after XLA's fusion, here
    the CPU compiler's), the bytes of the stage's inputs and outputs (what one kernel per
    stage would move), and the arena-steps/s each count allows on one H100 (H100 above)."""
    c = mx.Config()
    p = presets.get("fig9a").params
    _, keys = _batch(batch)
    plan = mx.plan_for(c, batch, platform="gpu").replace(camera="xla", unroll=1)
    with mx.execution.active(plan):
        st = jax.jit(jax.vmap(lambda k: mx.reset(c, p, k)))(keys)
        seen = jax.jit(jax.vmap(lambda s: mx.sim.sense(c, p, s)))(st)
        decision = jax.jit(jax.vmap(lambda s, q, k: mx.controller.decide(
            c, p, s, q.stimulus, q.modulated, k)))(st, seen, keys)
    rows = []

    def cost(name, f, *args):
        def planned(*a):
            with mx.execution.active(plan):
                return f(*a)
        lowered = jax.jit(jax.vmap(planned)).lower(*args)
        unfused = lowered.cost_analysis()
        fused = lowered.compile().cost_analysis()
        out = jax.eval_shape(jax.vmap(planned), *args)
        io = sum(np.dtype(x.dtype).itemsize * np.prod(x.shape)
                 for x in jax.tree_util.tree_leaves((args, out)))
        row = {"stage": name, "ops": unfused["flops"] / batch,
               "transcendentals": unfused.get("transcendentals", 0.0) / batch,
               "bytes_unfused": unfused["bytes accessed"] / batch,
               "bytes_fused_cpu": fused["bytes accessed"] / batch, "bytes_io": float(io) / batch}
        row["ceiling_bytes_io"] = H100["bytes_per_s"] / row["bytes_io"]
        row["ceiling_ops"] = H100["ops_per_s"] / max(row["ops"], 1.0)
        row["ceiling_transcendentals"] = (H100["transcendentals_per_s"] / row["transcendentals"]
                                          if row["transcendentals"] else float("inf"))
        rows.append(row)
        print(f"{name:12s} ops {row['ops']:9.0f}  transc {row['transcendentals']:6.0f}  bytes: "
              f"unfused {row['bytes_unfused']:8.0f}, fused (CPU) {row['bytes_fused_cpu']:7.0f}, "
              f"in+out {row['bytes_io']:6.0f}  | H100 ceilings: in+out bytes "
              f"{row['ceiling_bytes_io']:.1e}, ops {row['ceiling_ops']:.1e}, "
              f"transc {row['ceiling_transcendentals']:.1e} arena-steps/s", flush=True)

    cost("full step", lambda s: mx.step(c, p, s)[0], st)
    cost("sense", lambda s: mx.sim.sense(c, p, s), st)
    cost("cam+stimuli", lambda s: sensing.all_stimuli(c, s.pose, s.events_xy, s.events_colour), st)
    cost("ir", lambda s: sensing.ir_readings(c, s.pose), st)
    cost("comms", lambda s: comms.hear(c, p, s), st)
    cost("decide", lambda s, q, k: mx.controller.decide(c, p, s, q.stimulus, q.modulated, k),
         st, seen, keys)
    cost("act", lambda d, q: mx.controller.act(c, p, d, q.centre, q.ir), decision, seen)
    cost("physics", lambda s: mx.sim.move(c, s, jnp.ones((c.n_robots, 2)) * 300), st)
    cost("events", lambda s: events.process(c, p, s.key, s.pose[:, :2], s.events_xy,
                                            s.events_colour, s.events_work), st)
    return rows


def rate(batch: int, steps: int, repeats: int) -> None:
    """bench_sim's measurement (compile apart, one warm-up, median of `repeats` calls)
    plus the CPU time of this process per arena-step (all of XLA's threads): on a
    machine shared with other jobs wall time swings with their load, CPU time much less."""
    import os
    cfg = mx.Config(horizon_s=steps * 0.064 + 1e-6)
    params, keys = _batch(batch)
    t = time.perf_counter()
    compiled = mx.evaluate_fn(cfg, batch=batch).lower(params, keys).compile()
    compile_s = time.perf_counter() - t
    jax.block_until_ready(compiled(params, keys))
    walls, cpus = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        jax.block_until_ready(compiled(params, keys))
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    n = batch * cfg.n_steps
    print(f"{os.environ.get('PYTHONPATH', '.')}: batch {batch}, {cfg.n_steps} steps, compile "
          f"{compile_s:.1f} s, {n / statistics.median(walls):,.0f} arena-steps/s (median of "
          f"{repeats}; best {n / min(walls):,.0f}), CPU {statistics.median(cpus) * 1e6 / n:.2f} us "
          f"per arena-step (min {min(cpus) * 1e6 / n:.2f})", flush=True)


STAGES = ("neighbours", "sense", "decide", "act", "physics", "events", "finish", "emit")


def cpu(batch: int, steps: int, top: int = 0, out: str | None = None, robots: int = 5,
        plan: dict | None = None) -> dict:
    """Per-stage time of the episode loop as it runs (not each stage compiled alone, which
    fuses differently): one profiled call of `evaluate_fn`, every executed XLA thunk
    (fusion, scatter, library call) attributed to the named scope of `sim.step` its
    operations come from (HLO metadata op_name); time per control step. Thunks run on
    XLA's thread pool, so the total is CPU time (both cores), not wall time. `plan`: Plan
    fields to replace in `plan_for`'s plan (as `--plan FIELD=VALUE`)."""
    import re
    import tempfile
    cfg = _config(steps, robots)
    params, keys = _batch(batch)
    chosen = mx.plan_for(cfg, batch).replace(**(plan or {}))
    compiled = mx.evaluate_fn(cfg, chosen, batch=batch).lower(params, keys).compile()
    meta = {}
    for line in compiled.as_text().split("\n"):
        m = re.match(r"\s*(?:ROOT )?%([\w.\-]+) = .*?metadata=\{op_name=\"([^\"]*)\"", line)
        if m:
            meta[m.group(1)] = m.group(2)
    jax.block_until_ready(compiled(params, keys))
    t = time.perf_counter()
    jax.block_until_ready(compiled(params, keys))
    wall = time.perf_counter() - t
    out = out or tempfile.mkdtemp(prefix="mjxswarm_cpu_trace_")
    with jax.profiler.trace(out):
        jax.block_until_ready(compiled(params, keys))
    files = glob.glob(f"{out}/**/*.trace.json.gz", recursive=True)
    by_stage, by_thunk = defaultdict(float), defaultdict(float)
    for e in json.load(gzip.open(files[0]))["traceEvents"]:
        name = e.get("name", "")
        # leaf thunks only: a while/call thunk's time is that of the thunks it runs
        if e.get("ph") != "X" or name not in meta or name.split(".")[0] in (
                "while", "call", "conditional"):
            continue
        op = meta[name]
        m = re.search(r"while/body/closed_call/(%s)\b" % "|".join(STAGES), op)
        stage = m.group(1) if m else ("loop (other)" if "while/body" in op else "outside the loop")
        by_stage[stage] += e["dur"]
        by_thunk[(stage, name)] += e["dur"]
    total = sum(by_stage.values())
    print(f"batch {batch}, {steps} steps: {wall * 1e3 / steps:.2f} ms wall per step unprofiled "
          f"({batch * steps / wall:,.0f} arena-steps/s); thunks {total / steps / 1e3:.2f} ms "
          "per step (profiled)")
    for stage, us in sorted(by_stage.items(), key=lambda kv: -kv[1]):
        print(f"  {stage:18s} {us / steps / 1e3:8.3f} ms/step {100 * us / total:5.1f} %")
    for (stage, name), us in sorted(by_thunk.items(), key=lambda kv: -kv[1])[:top]:
        print(f"    {us / steps:9.1f} us/step  {stage:10s} {name}")
    return {"wall_s": wall, "stages_us_per_step": {k: v / steps for k, v in by_stage.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    a_hlo = sub.add_parser("hlo", help="write the compiled HLO")
    a_hlo.add_argument("batch", type=int)
    a_hlo.add_argument("path")
    a_hlo.add_argument("--steps", type=int, default=31)
    a_trace = sub.add_parser("trace", help="GPU kernel time per step (jax.profiler)")
    a_trace.add_argument("batch", type=int)
    a_trace.add_argument("dir")
    a_trace.add_argument("--steps", type=int, default=50)
    a_trace.add_argument("--robots", type=int, default=5,
                         help="robots per arena (not 5: constant density, camera_range 1 m)")
    a_st = sub.add_parser("stages", help="wall time of each stage of one step")
    a_st.add_argument("batch", type=int, nargs="?", default=1024)
    a_rate = sub.add_parser("rate", help="arena-steps/s and CPU time per arena-step")
    a_rate.add_argument("batch", type=int, nargs="?", default=1024)
    a_rate.add_argument("--steps", type=int, default=281)
    a_rate.add_argument("--repeats", type=int, default=3)
    a_roof = sub.add_parser("roofline", help="ops and bytes per arena-step of each stage, "
                            "and the H100 ceilings they imply (no GPU needed)")
    a_roof.add_argument("batch", type=int, nargs="?", default=1024)
    a_roof.add_argument("--json", help="also write the rows to this JSON file")
    a_cpu = sub.add_parser("cpu", help="CPU time of each stage inside the episode loop")
    a_cpu.add_argument("batch", type=int, nargs="?", default=1024)
    a_cpu.add_argument("--steps", type=int, default=20)
    a_cpu.add_argument("--top", type=int, default=10, help="also list the N longest thunks")
    a_cpu.add_argument("--robots", type=int, default=5,
                       help="robots per arena (not 5: constant density, camera_range 1 m)")
    a_cpu.add_argument("--dir", default=None, help="where to keep the trace (default: a temp folder)")
    a_cpu.add_argument("--plan", action="append", default=[], metavar="FIELD=VALUE",
                       help="a Plan field to replace (integer or name), e.g. cell_capacity=1; repeatable")
    a = ap.parse_args()
    if a.what == "hlo":
        hlo(a.batch, a.path, a.steps)
    elif a.what == "trace":
        trace(a.batch, a.dir, a.steps, a.robots)
    elif a.what == "rate":
        rate(a.batch, a.steps, a.repeats)
    elif a.what == "roofline":
        rows = roofline(a.batch)
        if a.json:
            with open(a.json, "w") as f:
                json.dump({"batch": a.batch, "h100": H100, "rows": rows}, f, indent=1)
    elif a.what == "cpu":
        from plan_ab import parse   # this folder: the script's own
        fields = {}
        for item in a.plan:
            try:
                fields.update(parse(item))
            except ValueError as e:
                ap.error(f"--plan: {e}")
        cpu(a.batch, a.steps, a.top, a.dir, a.robots, fields)
    else:
        stages(a.batch)


if __name__ == "__main__":
    main()
