"""MJX on CPU: one device against two host devices (one program per device), 5 robots,
64 arenas, 1.28-s episodes, best of 3, one process: what `sim.device_limit` (one device
for MJX on CPUs: jaxlib's batched LAPACK kernels deadlocked on two) costs. Small enough
that the LAPACK kernels do not split their batch, so the two-device program returns.

    python benchmarks/mjx_cpu_devices.py OUT.json
"""
import functools, json, sys, time
from mjxswarm import host
host.show_as(2)
import jax, jax.numpy as jnp
import mjxswarm as mx
from mjxswarm import presets, sim
batch = 64
cfg = mx.Config(backend="mjx", horizon_s=1.28)
params = mx.Params.stack([presets.get("fig9a").params] * batch)
keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
progs = {}
for d in (1, 2):
    plan = mx.plan_for(cfg, batch, d)
    p, k = sim._place(params, keys, d)
    fun = sim._on_devices(functools.partial(sim._planned_metrics, cfg, plan), d)
    progs[d] = (jax.jit(fun, compiler_options=dict(plan.xla_options)).lower(p, k).compile(), p, k)
best = {d: 1e9 for d in progs}
for rep in range(3):
    for d, (c, p, k) in progs.items():
        t = time.perf_counter(); jax.block_until_ready(c(p, k)); best[d] = min(best[d], time.perf_counter() - t)
row = {"backend": "mjx", "robots": 5, "batch": batch, "horizon_s": 1.28,
       **{f"{d} device(s) robot-steps/s": 5 * batch * cfg.n_steps / v for d, v in best.items()}}
row["2 / 1"] = best[1] / best[2]
print(json.dumps(row)); json.dump(row, open(sys.argv[1], "w"), indent=1)
