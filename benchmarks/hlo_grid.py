"""sha-256 (16 hex digits) of the lowered StableHLO of the grid path (100 robots at the
paper's density, camera_range 1 m, 1.28 s, batch 4, fig9a), CPU and GPU plans, without
source locations: to check that a change leaves the large-swarm programs unchanged.

    PYTHONPATH=<tree> python benchmarks/hlo_grid.py
"""
import hashlib, re, jax, jax.numpy as jnp, numpy as np, math
import mjxswarm as mx
from mjxswarm import presets, execution
from mjxswarm.sim import evaluate_fn
n=100
cfg = mx.Config(n_robots=n, n_events=2*n, arena_size=1.6*math.sqrt(n/5), camera_range=1.0, horizon_s=1.28)
for plat in ("cpu","gpu"):
    plan = execution.plan_for(cfg, 4, platform=plat)
    if plan.camera == "kernel": plan = plan.replace(camera="xla")
    p = jax.tree_util.tree_map(lambda a: np.repeat(a[None], 4, 0), presets.get("fig9a").params)
    k = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(4, dtype=jnp.uint32))
    txt = evaluate_fn(cfg, plan).lower(p, k).as_text()
    body = "\n".join(l for l in txt.split("\n") if not l.startswith("#loc"))
    body = re.sub(r"loc\([^()]*(\([^()]*\))*[^()]*\)", "", body)
    print("grid", plan.neighbours, plat, hashlib.sha256(body.encode()).hexdigest()[:16])
