"""Progress inside one long call: the episode loop cut into segments (issue 13, item 6).

A user sees the progress bar move during a chunk, and the results do not change."""
from __future__ import annotations

import numpy as np
import pytest

import mjxswarm as mx
from mjxswarm import execution


def test_segment_lengths_cover_the_episode_with_at_most_two_programs():
    for n_steps in (1, 2, 7, 97, 312, 2812, 2813, 4096):
        for segments in (1, 2, 3, 5, 10, 32):
            lengths = execution.segment_lengths(n_steps, segments)
            assert sum(lengths) == n_steps
            assert all(length >= 1 for length in lengths)
            assert len(set(lengths)) <= 2           # compiled programs: one or two lengths
            assert len(set(lengths[:-1])) <= 1      # only the last part may be shorter
            if segments == 1:
                assert lengths == (n_steps,)
    assert execution.segment_lengths(2813, 10) == (97,) * 29   # a divisor: one program
    with pytest.raises(ValueError, match="segments=0 is out of range"):
        execution.segment_lengths(100, 0)


def test_segments_only_for_calls_long_enough_to_sit_silent():
    config = mx.Config()
    assert execution.segments_for(config, 8, platform="cpu") == 1
    assert execution.segments_for(config, 720, platform="gpu") == 1
    long = execution.segments_for(config, 720, platform="cpu")
    assert 2 <= long <= 32


def test_segments_follow_the_robots_per_arena():
    """A call of a few large arenas is as long as one of many paper-size arenas: it too
    reports progress inside, on either path (all pairs at 20 robots, the grid at 500)."""
    paper = mx.Config(horizon_s=60.0)
    assert execution.segments_for(paper, 4, platform="cpu") == 1
    assert execution.segments_for(paper, 64, platform="cpu") == 1
    for n, batch in ((20, 64), (500, 4)):
        big = mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * (n / 5) ** 0.5,
                        camera_range=1.0, horizon_s=60.0)
        assert 2 <= execution.segments_for(big, batch, platform="cpu") <= 32, n
    # the more robots per arena, the longer the same batch takes: never fewer segments
    counts = [execution.segments_for(
        mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * (n / 5) ** 0.5, horizon_s=600.0),
        64, platform="gpu") for n in (5, 50, 500, 2000)]
    assert counts == sorted(counts) and counts[-1] > 1, counts


SMALL = dict(n_robots=3, n_events=4, horizon_s=2.56)   # 40 steps: 4 segments of 10


@pytest.mark.parametrize("chained", [False, True])
def test_segmented_runs_equal_one_call_and_progress_adds_up(chained):
    config = mx.Config.reference(**SMALL) if chained else mx.Config(**SMALL)
    assert config.chain_runs == chained
    whole = mx.simulate(config, ["fig5b", "fig9a"], runs=3, seed=2)
    seen = []
    parts = mx.simulate(config, ["fig5b", "fig9a"], runs=3, seed=2, segments=4,
                        progress=seen.append)
    assert parts.equals(whole)                       # bit for bit, every column
    assert sum(seen) == len(whole) == 6
    assert len(seen) >= 3                            # the bar moved inside the call
    assert all(isinstance(k, int) and k > 0 for k in seen)


def test_progress_without_segments_is_one_update_per_call():
    # calls of 6 runs of Config(**SMALL): the one-call program of the test above
    seen = []
    mx.simulate(mx.Config(**SMALL), ["fig5b", "fig9a"], runs=6, batch=6, progress=seen.append,
                segments=1)
    assert seen == [6, 6]


def test_tasks_per_min_has_the_same_bits_whether_the_program_knows_t():
    """The whole-episode program knows the final step count t at compile time, a
    segmented one reads it from the state: N / T must not depend on which (a division by
    a constant is compiled as a product with its reciprocal). Both equal N * ((60 / dt) /
    t) in float32, computed on the host."""
    import jax
    import jax.numpy as jnp
    from mjxswarm import metrics
    config = mx.Config(horizon_s=180.0)
    state = mx.reset(config, mx.Params(), mx.run_key(0, 0, 0))
    n = jnp.arange(0, 6000, dtype=state.completed.dtype)

    def of(completed, t):
        return metrics.run_metrics(config, state._replace(completed=completed, t=t))["tasks_per_min"]
    for steps in (config.n_steps, 469, 40):
        t = jnp.asarray(steps, state.t.dtype)
        known = jax.jit(jax.vmap(lambda c: of(c, t)))(n)              # t a constant
        read = jax.jit(jax.vmap(of, in_axes=(0, None)))(n, t)         # t an argument
        host = np.asarray(n, np.float32) * (np.float32(60.0 / config.dt) / np.float32(steps))
        assert np.array_equal(np.asarray(known), host), steps
        assert np.array_equal(np.asarray(read), host), steps


_NO_RECOMPILE = """
import jax, numpy as np
import mjxswarm as mx
from mjxswarm import sim
seen = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, duration, **kw: seen.append(kw.get("fun_name"))
    if event.endswith("jaxpr_to_mlir_module_duration") else None)
config = mx.Config(n_robots=3, n_events=4, horizon_s=2.56)
sim.compile_evaluate(config, 4, devices=2, segments=4)
before = len(seen)
params = mx.Params.stack([mx.Params()] * 4)
keys = sim._run_keys(0, np.zeros(4, np.uint32), np.arange(4, dtype=np.uint32))
parts = []
sim.evaluate(config, params, keys, devices=2, segments=4, on_segment=lambda d, n: parts.append(d))
print(parts, seen[before:])
"""


def test_segmented_calls_over_two_devices_use_the_programs_compiled_ahead():
    """The sweep compiles a chunk's programs before its progress bar starts
    (`compile_evaluate`); over several devices the segments' calls must not compile them
    again (each call's state came with XLA's sharding, and the 500-robot sweep compiled
    its 10-s segment program twice more inside its first chunk)."""
    import os
    import subprocess
    import sys
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2 "
           + os.environ.get("MJXSWARM_TEST_XLA_FLAGS", "")}
    r = subprocess.run([sys.executable, "-c", _NO_RECOMPILE], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == "[10, 20, 30, 40] []", r.stdout


_DEVICES = """
import json, re
import jax, jax.numpy as jnp
import mjxswarm as mx
from mjxswarm import sim
mjx = mx.Config(backend="mjx")
out = {"planar": sim._n_devices(None, mx.Config()), "mjx": sim._n_devices(None, mjx)}
try:
    sim._n_devices(2, mjx)
    out["mjx_2"] = "allowed"
except ValueError as e:
    out["mjx_2"] = str(e)
def f(x):   # a batched op XLA's SPMD partitioner does not split along the batch
    return jax.vmap(lambda r: jax.lax.top_k(r, 3)[0])(x)
x = jax.device_put(jnp.arange(4 * 64, dtype=jnp.float32).reshape(4, 64), sim._batch_sharding(2))
def collectives(fn):
    text = jax.jit(fn).lower(x).compile().as_text()
    return len(re.findall(r"= \\S+ (?:all-gather|all-reduce|collective-permute|all-to-all)\\(", text))
out["jit"], out["on_devices"] = collectives(f), collectives(sim._on_devices(f, 2))
out["same"] = bool((jax.jit(f)(x) == jax.jit(sim._on_devices(f, 2))(x)).all())
try:
    mx.evaluate_fn(mx.Config(), batch=3, devices=2)
    out["odd_batch"] = "allowed"
except ValueError as e:
    out["odd_batch"] = str(e)
print(json.dumps(out))
"""


def test_several_host_devices_run_independent_programs_and_mjx_keeps_to_one():
    """Over several devices each device runs its own shard's program (`sim._on_devices`):
    a sharded jit gathers the whole batch onto every device around an op the partitioner
    cannot split (MJX's collision top_k), a collective inside the episode loop. And MJX on
    CPU devices runs on one (`sim.device_limit`): its solver's batched LAPACK kernels
    deadlocked on two host devices (a 50-robot sweep never returned); asking for two is
    refused with the reason, not left to hang."""
    import json
    import os
    import subprocess
    import sys
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2 "
           + os.environ.get("MJXSWARM_TEST_XLA_FLAGS", "")}
    r = subprocess.run([sys.executable, "-c", _DEVICES], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["planar"] == 2 and out["mjx"] == 1
    assert "devices=2 is not allowed" in out["mjx_2"] and "allowed 1" in out["mjx_2"]
    assert out["jit"] >= 1, out          # what the partitioner does (why _on_devices exists)
    assert out["on_devices"] == 0 and out["same"], out
    assert out["odd_batch"].startswith("batch=3 is not allowed with devices=2"), out
