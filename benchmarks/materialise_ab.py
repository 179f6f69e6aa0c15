"""Same process, timed alternately: `numerics.materialise` (CPUs' "compute once" scatter)
against two other forms of it, at 5 robots (batch 200) and 500 robots on the grid (batch 2,
camera_range 1 m, the paper's density), fig9a (issue 17, CPU).

    python benchmarks/materialise_ab.py [HORIZON_S] [cur,rows,B,C]

cur: the tree's (a scatter along the leading axis; under vmap, through a custom_vmap
rule, along the arena axis); rows: the form before it (the leading axis's scatter as JAX
batches it: the arenas become a window dimension, so XLA transposes each array first);
B: one scatter of the whole array at index 0 of a new leading axis; C: a scatter along
the last axis. Every program's outputs
are compared bit for bit with the first's. Prints robot-steps/s (best of 6 calls) and
each form's 500-robot / 5-robot ratio.
"""
import os, time, sys
import jax, jax.numpy as jnp
import mjxswarm as mx
from mjxswarm import numerics, presets, execution
import mjxswarm.camera, mjxswarm.neighbours, mjxswarm.events, mjxswarm.sensing, mjxswarm.prng, mjxswarm.policy, mjxswarm.sim
orig = numerics.materialise
def varB(*arrays):
    if not execution.current().materialise:
        return arrays if len(arrays) != 1 else arrays[0]
    out = [jnp.zeros_like(a)[None].at[0].set(jnp.asarray(a), unique_indices=True)[0] for a in arrays]
    return tuple(out) if len(out) != 1 else out[0]
def varC(*arrays):
    if not execution.current().materialise:
        return arrays if len(arrays) != 1 else arrays[0]
    out = []
    for a in arrays:
        a = jnp.asarray(a)
        idx = jnp.arange(a.shape[-1])
        out.append(jnp.zeros_like(a).at[..., idx].set(a, unique_indices=True))
    return tuple(out) if len(out) != 1 else out[0]
def rows(*arrays):
    """The form up to git 7869d83: a scatter along the leading axis, batched
    by JAX (the arenas become a window dimension: XLA transposes each array first)."""
    if not execution.current().materialise:
        return arrays if len(arrays) != 1 else arrays[0]
    out = []
    for a in arrays:
        a = jnp.asarray(a)
        out.append(jnp.zeros_like(a).at[jnp.arange(a.shape[0])].set(a, unique_indices=True))
    return tuple(out) if len(out) != 1 else out[0]


V = {"cur": orig, "rows": rows, "B": varB, "C": varC}
mods = (numerics, mjxswarm.camera, mjxswarm.neighbours, mjxswarm.events, mjxswarm.sensing, mjxswarm.prng, mjxswarm.policy, mjxswarm.sim)
def patch(f):
    for m in mods:
        if hasattr(m, 'materialise'): m.materialise = f
H = float(sys.argv[1]) if len(sys.argv) > 1 else 1.28
def build(n, b):
    if n == 5:
        cfg = mx.Config(horizon_s=H + 1e-6)
    else:
        cfg = mx.Config(n_robots=n, n_events=2*n, arena_size=1.6*(n/5)**0.5, camera_range=1.0, horizon_s=H+1e-6)
    plan = mx.plan_for(cfg, b)
    params = mx.Params.stack([presets.get("fig9a").params]*b)
    keys = jax.vmap(lambda r: mx.run_key(0,0,r))(jnp.arange(b, dtype=jnp.uint32))
    c = mx.evaluate_fn(cfg, plan, batch=b).lower(params, keys).compile()
    return cfg, c, params, keys
progs = {}
for name in sys.argv[2].split(","):
    patch(V[name]); jax.clear_caches()
    for n, b in ((5, 200), (500, 2)):
        t0 = time.perf_counter(); progs[(name, n)] = build(n, b); print(name, n, "compile", round(time.perf_counter() - t0, 1), flush=True)
patch(orig)
best = {k: 1e9 for k in progs}
outs = {}
for rep in range(6):
    for k, (cfg, c, p, ks) in progs.items():
        t0 = time.perf_counter(); o = jax.block_until_ready(c(p, ks)); best[k] = min(best[k], time.perf_counter() - t0)
        outs[k] = o
for k, (cfg, c, p, ks) in progs.items():
    rate = ks.shape[0] * cfg.n_steps * cfg.n_robots / best[k]
    print(k, f"{rate:.4g} robot-steps/s")
names = sys.argv[2].split(",")
for n in (5, 500):
    base = outs[(names[0], n)]
    for nm in names[1:]:
        same = all(bool(jnp.array_equal(a, b)) for a, b in zip(jax.tree_util.tree_leaves(base), jax.tree_util.tree_leaves(outs[(nm, n)])))
        print(n, names[0], "vs", nm, "identical:", same)
for nm in names:
    r5 = progs[(nm,5)]; r500 = progs[(nm,500)]
    print(nm, "ratio", (2*r500[0].n_steps*500/best[(nm,500)]) / (200*r5[0].n_steps*5/best[(nm,5)]))
if len(sys.argv) > 3:   # a JSON of the rows
    import datetime, json, platform
    rows_out = [dict(variant=k[0], robots=k[1], batch=int(v[3].shape[0]),
                     rate=v[3].shape[0] * v[0].n_steps * v[0].n_robots / best[k], best_s=best[k])
                for k, v in progs.items()]
    with open(sys.argv[3], "w") as f:
        json.dump(dict(horizon_s=H, jax=jax.__version__, machine=platform.machine(),
                       cpus=os.cpu_count(), load=os.getloadavg(),
                       date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                       rows=rows_out), f, indent=1)
