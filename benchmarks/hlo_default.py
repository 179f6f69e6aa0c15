"""Hashes of the lowered StableHLO of `evaluate_fn` (batch 64, fig9a, 6.4 s) for the default
Config and for Config.reference(), each under the CPU and the GPU plan, source locations dropped:
equal hashes mean the same program. At 2f2a074 (before the neighbour grid, issue 17) and
after it: default 1025ce535af98f06, default-gpu-plan 38dfbbf28508b9f6, reference
8de4286349ed9a73 (jax 0.10.2, lowered on the CPU).

    PYTHONPATH=. python benchmarks/hlo_default.py
"""
import hashlib, re, jax, jax.numpy as jnp, numpy as np
import mjxswarm as mx
from mjxswarm import presets
out = []
for name, cfg, plat in (("default", mx.Config(horizon_s=6.4), "cpu"), ("default-gpu-plan", mx.Config(horizon_s=6.4), "gpu"),
                        ("reference", mx.Config.reference(horizon_s=6.4), "cpu"),
                        ("reference-gpu-plan", mx.Config.reference(horizon_s=6.4), "gpu")):
    p = jax.tree_util.tree_map(lambda a: np.repeat(a[None], 64, 0), presets.get("fig9a").params)
    k = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(64, dtype=jnp.uint32))
    plan = mx.plan_for(cfg, 64, 1, plat)
    f = mx.evaluate_fn(cfg, plan)
    txt = f.lower(p, k).as_text()
    body = "\n".join(l for l in txt.split("\n") if not l.startswith("#loc"))
    body = re.sub(r"loc\([^()]*(\([^()]*\))*[^()]*\)", "", body)
    print(name, hashlib.sha256(body.encode()).hexdigest()[:16], len(body))
