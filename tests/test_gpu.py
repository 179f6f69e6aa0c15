"""GPU guard (marker `gpu`; skipped without a GPU, so CI, which has none, skips them):
the compiled Pallas camera equals the XLA form bit for bit on the GPU itself, and the
step runs no slower than the floor kept for the card in benchmarks/gpu_baseline.json.

Run on a GPU machine: `pytest -m gpu tests/test_gpu.py -s` (about a minute on an H100;
-s prints the measured rate). Every change to the step runs them before it lands
(docs/performance.md)."""
from __future__ import annotations

import json
import pathlib
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm as mx
from mjxswarm import camera_kernel, presets, sensing

pytestmark = [pytest.mark.gpu,
              pytest.mark.skipif(jax.default_backend() != "gpu", reason="needs a GPU")]

BASELINE = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "gpu_baseline.json"


def _scenes(n, config, seed):
    """Random arenas with close occluders and events near a robot (the cases where the
    occlusion order and partial spans matter), as tests/test_camera_kernel.py draws them."""
    rng = np.random.default_rng(seed)
    r, m, h = config.n_robots, config.n_events, config.arena_size / 2
    poses = np.c_[rng.uniform(-h, h, (n * r, 2)), rng.uniform(-np.pi, np.pi, n * r)]
    poses = poses.astype(np.float32).reshape(n, r, 3)
    poses[:, 1, :2] = poses[:, 0, :2] + rng.normal(0, 0.1, (n, 2))       # close occluders
    events = rng.uniform(-h, h, (n, m, 2)).astype(np.float32)
    events[:, : m // 2] = poses[:, :1, :2] + rng.normal(0, 0.3, (n, m // 2, 2))
    colour = rng.integers(0, config.n_colours, (n, m)).astype(np.int32)
    return tuple(map(jnp.asarray, (poses, events, colour)))


@pytest.mark.parametrize("config,seed", [(mx.Config(), 0), (mx.Config(), 1),
                                         (mx.Config(n_robots=3, n_events=4, n_colours=2), 2)])
def test_compiled_kernel_equals_xla_camera_on_gpu(config, seed):
    n = camera_kernel.KERNEL_MIN_BATCH + 37  # not a multiple of the block: padding dropped
    scenes = _scenes(n, config, seed)
    xla = jax.jit(jax.vmap(lambda p, e, c: sensing.arena_camera_masks(config, p, e, c)))
    step_form = jax.vmap(lambda p, e, c: camera_kernel.arena_masks(config, p, e, c))
    assert "pallas_call" in str(jax.make_jaxpr(step_form)(*scenes))  # the kernel, compiled
    want, got = xla(*scenes), jax.jit(step_form)(*scenes)
    shown = 0
    for w, g in zip(want, got):
        assert g.shape == (n, config.n_robots, config.n_colours) and g.dtype == jnp.uint32
        w, g = np.asarray(w), np.asarray(g)
        differ = np.count_nonzero(w != g)
        assert differ == 0, f"{differ} of {w.size} mask words differ between kernel and XLA"
        shown += np.count_nonzero(w)
    assert shown > n  # the scenes show colours: the comparison is not of empty masks


def measure_rate(batch: int, steps: int, repeats: int = 3):
    """Arena-steps per second of `mx.evaluate_fn` (default plan; setting fig9a, occluding camera), as
    benchmarks/bench_sim.py measures it: compile apart, one warm-up, median of `repeats`."""
    config = mx.Config(horizon_s=steps * 0.064 + 1e-6)
    params = jax.tree_util.tree_map(lambda a: np.repeat(a[None], batch, 0), presets.get("fig9a").params)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(batch, dtype=jnp.uint32))
    compiled = mx.evaluate_fn(config, batch=batch).lower(params, keys).compile()
    jax.block_until_ready(compiled(params, keys))
    times = []
    for r in range(repeats):
        k = jax.vmap(lambda i: mx.run_key(r + 1, 0, i))(jnp.arange(batch, dtype=jnp.uint32))
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(params, k))
        times.append(time.perf_counter() - t0)
    return batch * config.n_steps / statistics.median(times)


def test_step_rate_above_floor():
    baseline = json.loads(BASELINE.read_text())
    card = jax.devices()[0].device_kind
    if card not in baseline["cards"]:
        pytest.skip(f"no floor for {card!r} in {BASELINE.name} (cards: {sorted(baseline['cards'])})")
    entry = baseline["cards"][card]
    rate = measure_rate(baseline["batch"], baseline["steps"])
    print(f"\n{card}: {rate:.3e} arena-steps/s at batch {baseline['batch']} "
          f"(floor {entry['floor']:.3e}, measured {entry['measured']:.3e} at {entry['revision']})")
    assert rate >= entry["floor"], (
        f"step rate {rate:.3e} arena-steps/s on {card} at batch {baseline['batch']} is below the "
        f"floor {entry['floor']:.3e} ({BASELINE.name}: {entry['measured']:.3e} at {entry['revision']})")
