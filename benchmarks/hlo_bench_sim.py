"""sha-256 (16 hex digits) of the lowered StableHLO of the programs benchmarks/bench_sim.py
times on one GPU: `evaluate_fn` for the default Config and Config.reference() under the GPU
plan at 1,024 and 65,536 arenas (as planned: the camera kernel and 4 steps per iteration at
65,536; and with the XLA camera), source locations dropped. Equal hashes mean the same
program, so a revision whose hashes equal a GPU-timed revision's runs that revision's
programs.

    PYTHONPATH=<tree> python benchmarks/hlo_bench_sim.py
"""
import hashlib, re, jax, jax.numpy as jnp
import mjxswarm as mx
from mjxswarm import presets
for name, cfg in (("default", mx.Config()), ("reference", mx.Config.reference())):
    for batch in (1024, 65536):
        plan = mx.plan_for(cfg, batch, 1, "gpu")
        for cam in ("as planned", "xla"):
            pl = plan if cam == "as planned" else plan.replace(camera="xla")
            try:
                p = mx.Params.stack([presets.get("fig9a").params] * batch)
                k = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
                txt = mx.evaluate_fn(cfg, pl, batch=batch).lower(p, k).as_text()
                body = "\n".join(l for l in txt.split("\n") if not l.startswith("#loc"))
                body = re.sub(r"loc\([^()]*(\([^()]*\))*[^()]*\)", "", body)
                print(name, batch, pl.camera, pl.unroll, hashlib.sha256(body.encode()).hexdigest()[:16], flush=True)
            except Exception as e:
                print(name, batch, pl.camera, "lowering failed:", type(e).__name__, str(e)[:80], flush=True)
