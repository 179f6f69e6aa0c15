"""Writes the compiled HLO of the batched simulator (for counting kernels per step)."""
import sys

import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import presets
from mjxswarm.sim import _evaluate

b, path = int(sys.argv[1]), sys.argv[2]
cfg = mx.Config(horizon_s=2.0)
params = jax.tree_util.tree_map(lambda a: np.repeat(a[None], b, 0), presets.get("fig9a").params)
keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(b, dtype=jnp.uint32))
open(path, "w").write(_evaluate.lower(cfg, params, keys).compile().as_text())
