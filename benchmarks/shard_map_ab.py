"""Two host devices: the batch split by XLA's SPMD partitioner (a sharded jit, the form
before 2026-12-18) against one program per device (`sim._on_devices`, shard_map), one
process, the two compiled programs timed in turn, best of 5, outputs compared bit for bit.

    python benchmarks/shard_map_ab.py OUT.json
"""
import functools, json, sys, time
from mjxswarm import host
host.show_as(2)
import jax, jax.numpy as jnp, numpy as np
import mjxswarm as mx
from mjxswarm import presets, sim
rows = []
for n, batch in ((5, 1024), (5, 200), (500, 2)):
    cfg = mx.Config(horizon_s=6.4) if n == 5 else mx.Config(n_robots=n, n_events=2*n, arena_size=1.6*(n/5)**.5, camera_range=1.0, horizon_s=6.4)
    plan = mx.plan_for(cfg, batch, 2)
    params = mx.Params.stack([presets.get("fig9a").params] * batch)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    params, keys = sim._place(params, keys, 2)
    fun = functools.partial(sim._planned_metrics, cfg, plan)
    opts = dict(plan.xla_options)
    progs = {"partitioner (before)": jax.jit(fun, compiler_options=opts).lower(params, keys).compile(),
             "shard_map (now)": jax.jit(sim._on_devices(fun, 2), compiler_options=opts).lower(params, keys).compile()}
    outs = {k: jax.device_get(c(params, keys)) for k, c in progs.items()}
    a, b = outs.values()
    same = all(np.array_equal(np.asarray(a[m]), np.asarray(b[m]), equal_nan=True) for m in a)
    best = {k: 1e9 for k in progs}
    for rep in range(5):
        for k, c in progs.items():
            t = time.perf_counter(); jax.block_until_ready(c(params, keys)); best[k] = min(best[k], time.perf_counter() - t)
    row = {"robots": n, "batch": batch, "devices": 2, "same_outputs": same,
           **{k: n * batch * cfg.n_steps / v for k, v in best.items()}}
    row["now / before"] = row["shard_map (now)"] / row["partitioner (before)"]
    print(json.dumps(row), flush=True); rows.append(row)
json.dump(rows, open(sys.argv[1], "w"), indent=1)
