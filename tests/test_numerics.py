"""The GPU forms of the step's reductions (elementwise chains) give the same bits as the
CPU forms (XLA reductions): results must not depend on the execution plan. Both forms are
reached through the plan (`execution.Plan`), run here on the CPU."""
import jax
import numpy as np
import pytest

import mjxswarm as mx
from mjxswarm import execution, numerics, presets, sensing
from mjxswarm.execution import Plan, plan_for

CPU_FORM = plan_for(mx.Config(), 1, 1, "cpu")
GPU_FORM = plan_for(mx.Config(), 1024, 1, "gpu")


def _both(fn, *args):
    """fn(*args) with the CPU forms, then with the GPU forms (still run on the CPU)."""
    with execution.active(CPU_FORM):
        cpu = fn(*args)
    with execution.active(GPU_FORM):
        gpu = fn(*args)
    return cpu, gpu


def test_default_plans_follow_platform_devices_and_per_device_batch():
    c = mx.Config()
    assert CPU_FORM == Plan(reductions="native", materialise=True, camera="xla", unroll=1,
                            rng="unrolled", layout="batch_minor",
                            camera_candidates=execution.CAMERA_CANDIDATES_CPU,
                            near_candidates=execution.NEAR_CANDIDATES_CPU,
                            camera_grid="merged", xla_options=execution.CPU_XLA_OPTIONS)
    assert GPU_FORM == Plan(reductions="chains", materialise=False, camera="xla", unroll=1)
    big = plan_for(c, 65536, 1, "gpu")
    assert (big.camera, big.unroll) == ("kernel", 4)
    # two devices: 32768 arenas each, unrolled, but the kernel has no sharding rule
    two = plan_for(c, 65536, 2, "gpu")
    assert (two.camera, two.unroll) == ("xla", 4)
    # the per-device batch decides, not the host's device count or the global batch
    assert plan_for(c, 16384, 2, "gpu").unroll == 1
    assert plan_for(c.replace(camera="interval"), 65536, 1, "gpu").camera == "xla"
    assert plan_for(c, 65536, 1, "cpu") == CPU_FORM
    # outside any call: the portable form, whatever the host
    assert execution.current() == Plan()


def test_plans_are_validated_where_they_are_built():
    with pytest.raises(ValueError, match="Plan.reductions='fast'"):
        Plan(reductions="fast")
    with pytest.raises(ValueError, match="Plan.unroll=0"):
        Plan(unroll=0)
    with pytest.raises(ValueError, match="Plan.camera"):
        Plan(camera="pallas")
    with pytest.raises(ValueError, match="Plan.mjx"):
        Plan(mjx="newton")
    with pytest.raises(ValueError, match="Plan.xla_options"):
        Plan(xla_options={"xla_cpu_experimental_ynn_fusion_type": ""})
    with pytest.raises(ValueError, match="Plan.xla_options"):
        Plan(xla_options=(("a", None),))


def test_the_cpu_plans_xla_options_reach_the_compiler_and_keep_the_results():
    """Plan.xla_options: every program of the call is compiled with them (an option XLA
    does not know is refused by the compiler, so they reach it), the CPU plan's change
    no output bit (the 18 settings' fixed-seed table, tests/test_guard.py, runs under
    them too), and an XLA without them gets a plan without them."""
    config = mx.Config(n_robots=3, n_events=4, horizon_s=2.0)
    params = mx.Params.stack([presets.get("fig9a").params, presets.get("fig5b").params])
    plan = plan_for(config, 2)
    assert plan.xla_options == execution.CPU_XLA_OPTIONS    # this jaxlib knows them
    ours = mx.simulate(config, params, runs=2, seed=4, plan=plan)
    without = mx.simulate(config, params, runs=2, seed=4, plan=plan.replace(xla_options=()))
    for col in ours.columns:
        assert (ours[col].to_numpy() == without[col].to_numpy()).all(), col
    assert {(), execution.CPU_XLA_OPTIONS} <= set(mx.sim._evaluate_planned._jits)
    bogus = plan.replace(xla_options=(("xla_cpu_no_such_option_here", "1"),))
    with pytest.raises(jax.errors.JaxRuntimeError, match="xla_cpu_no_such_option_here"):
        mx.simulate(config, params, runs=2, seed=4, plan=bogus)
    fn = mx.evaluate_fn(config, bogus, batch=2)
    keys = jax.random.split(jax.random.key(0), 2)
    with pytest.raises(jax.errors.JaxRuntimeError, match="xla_cpu_no_such_option_here"):
        fn(params, jax.random.key_data(keys))


def test_an_xla_without_the_cpu_options_gets_plans_without_them(monkeypatch):
    monkeypatch.setattr(execution, "CPU_XLA_OPTIONS", (("xla_cpu_no_such_option_here", ""),))
    execution.cpu_xla_options.cache_clear()
    try:
        assert execution.cpu_xla_options() == ()
        assert plan_for(mx.Config(), 8, platform="cpu").xla_options == ()
    finally:
        monkeypatch.undo()
        execution.cpu_xla_options.cache_clear()
    assert plan_for(mx.Config(), 8, platform="cpu").xla_options == execution.CPU_XLA_OPTIONS


def test_chains_equal_reductions():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 5, 6)).astype(np.float32)
    x[0, 0, :] = x[0, 0, 2]                                    # ties: the first index wins
    x[1, 1, :] = np.inf
    mask = rng.random((7, 5, 6)) < 0.3
    mask[2, 2, :] = False                                      # none true: index 0
    ints = rng.integers(0, 2**31, (7, 5, 6)).astype(np.uint32)
    for axis in (0, 1, 2, -1):
        for fn, arg in [(numerics.chain_min, x), (numerics.chain_max, x),
                        (numerics.argmax_first, x), (numerics.chain_any, mask),
                        (numerics.chain_all, mask), (numerics.first_true, mask),
                        (numerics.int_sum, mask), (numerics.chain_or, ints)]:
            cpu, gpu = _both(lambda a: fn(a, axis), arg)
            np.testing.assert_array_equal(np.asarray(cpu), np.asarray(gpu), err_msg=f"{fn.__name__} {axis}")
        cpu, gpu = _both(lambda a: numerics.argmin_first(a, axis), x)
        for c, g in zip(cpu, gpu):
            np.testing.assert_array_equal(np.asarray(c), np.asarray(g))
    np.testing.assert_array_equal(np.asarray(numerics.first_true(mask, 2)), np.argmax(mask, 2))
    np.testing.assert_array_equal(np.asarray(numerics.argmin_first(x, 2)[1]), np.argmin(x, 2))
    index = rng.integers(-1, 7, (5, 6))
    cpu, gpu = _both(lambda v, i: numerics.select(v, i, 0), x, index)
    np.testing.assert_array_equal(np.asarray(cpu), np.asarray(gpu))
    np.testing.assert_array_equal(np.asarray(cpu), np.take_along_axis(x, np.where(index >= 0, index, 0)[None], 0)[0])


def _tree_reference(x):
    """numerics.tree's documented order, in float32 numpy, over the first axis."""
    x = list(x)
    while len(x) > 1:
        h = (len(x) + 1) // 2
        x = [np.float32(x[k] + x[h + k]) for k in range(len(x) - h)] + x[len(x) - h:h]
    return x[0]


def test_long_axes_are_pairwise_trees_with_the_same_bits():
    # over more than numerics.CHAIN_TERMS terms the GPU form is a pairwise tree: the exact
    # reductions still equal XLA's, and pairwise_sum follows its documented fixed order
    rng = np.random.default_rng(5)
    for n in (33, 64, 77, 500):
        x = rng.normal(size=(3, n)).astype(np.float32)
        mask = rng.random((3, n)) < 0.02
        ints = rng.integers(0, 2**31, (3, n)).astype(np.uint32)
        for fn, arg in [(numerics.chain_min, x), (numerics.chain_max, x),
                        (numerics.chain_any, mask), (numerics.chain_all, ~mask),
                        (numerics.int_sum, ints % 1000), (numerics.chain_or, ints)]:
            cpu, gpu = _both(lambda a: fn(a, -1), arg)
            np.testing.assert_array_equal(np.asarray(cpu), np.asarray(gpu), err_msg=f"{fn.__name__} {n}")
        got = np.asarray(jax.jit(lambda a: numerics.pairwise_sum(a, -1))(x))
        want = np.array([_tree_reference(row) for row in x])
        np.testing.assert_array_equal(got, want, err_msg=str(n))
        # the same bits for a run whatever the batch around it
        alone = np.asarray(jax.jit(lambda a: numerics.pairwise_sum(a, -1))(x[1:2]))
        assert alone[0] == got[1]
    # up to CHAIN_TERMS terms: left to right, as ordered_sum (the paper's sizes unchanged)
    x = rng.normal(size=(4, numerics.CHAIN_TERMS)).astype(np.float32)
    np.testing.assert_array_equal(np.asarray(numerics.pairwise_sum(x, -1)),
                                  np.asarray(numerics.ordered_sum(x, -1)))


def test_lists_of_slices_equal_the_array_form():
    """The helpers also take the entries as a list (what events.spawn passes, for the
    GPU's layout): same results on both code paths."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(6, 4)).astype(np.float32)
    mask = rng.random((6, 4)) < 0.3
    mask[0] = False                                            # none true: index 0
    index = rng.integers(-1, 5, 6)
    for plan in (CPU_FORM, GPU_FORM):
        with execution.active(plan):
            listed = [mask[:, k] for k in range(4)]
            np.testing.assert_array_equal(np.asarray(numerics.first_true(listed)), np.argmax(mask, 1))
            got = numerics.select([x[:, k] for k in range(4)], index)
            want = np.take_along_axis(x, np.where((index >= 0) & (index < 4), index, 0)[:, None], 1)[:, 0]
            np.testing.assert_array_equal(np.asarray(got), want)
            np.testing.assert_array_equal(np.asarray(numerics.fold(np.add, [x[:, k] for k in range(4)])),
                                          np.asarray(numerics.ordered_sum(x, -1)))


def test_camera_masks_gpu_form_equals_cpu_form():
    cfg = mx.Config()
    rng = np.random.default_rng(1)
    n, h = 3000, cfg.arena_size / 2
    pose = np.c_[rng.uniform(-h, h, (n, 2)), rng.uniform(-np.pi, np.pi, n)].astype(np.float32)
    robots = rng.uniform(-h, h, (n, 5, 2)).astype(np.float32)
    robots[:, 0] = pose[:, :2]
    robots[:, 1] = pose[:, :2] + rng.normal(0, 0.2, (n, 2))    # close occluders
    events = rng.uniform(-h, h, (n, 10, 2)).astype(np.float32)
    events[:, :3] = pose[:, None, :2] + rng.normal(0, 0.3, (n, 3, 2))
    colour = rng.integers(0, 3, (n, 10)).astype(np.int32)

    def run(*a):  # traced afresh each call, so the backend's form is chosen at trace time
        return jax.vmap(lambda p, r, e, c: sensing.camera_masks(cfg, p, r, e, c))(*a)

    cpu, gpu = _both(run, pose, robots, events, colour)
    for c, g in zip(cpu, gpu):
        np.testing.assert_array_equal(np.asarray(c), np.asarray(g))
    assert np.count_nonzero(np.asarray(cpu[0]) | np.asarray(cpu[1])) > n // 2  # colours are seen


@pytest.mark.xla_optimised
def test_whole_run_gpu_forms_equal_cpu_forms():
    config = mx.Config(horizon_s=20.0)
    p = presets.get("fig9a").params
    key = mx.run_key(0, 0, 1)
    run = lambda: jax.jit(lambda k: mx.sim.final_state(config, p, k))(key)  # noqa: E731
    cpu, gpu = _both(run)
    for name in ("pose", "tasks", "distance", "state_steps", "thresholds", "events_xy"):
        np.testing.assert_array_equal(np.asarray(getattr(cpu, name)), np.asarray(getattr(gpu, name)), err_msg=name)
    assert int(cpu.completed) > 0


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
@pytest.mark.xla_optimised   # two programs (unrolled and not) bit for bit
def test_unrolled_episode_loop_gives_the_same_run():
    # GPUs run the episode's scan 4 steps per iteration for large batches (Plan.unroll);
    # the run must not change (here 313 steps: not a multiple of 4)
    config = mx.Config(horizon_s=20.0)
    p = presets.get("fig5b").params
    key = mx.run_key(0, 0, 2)
    one = jax.jit(lambda k: mx.sim.final_state(config, p, k))(key)
    with execution.active(CPU_FORM.replace(unroll=4)):
        four = jax.jit(lambda k: mx.sim.final_state(config, p, k))(key)
    for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(four)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(one.t) == config.n_steps and int(one.completed) > 0


def test_a_users_plan_reaches_simulate():
    """simulate(plan=...) runs the GPU forms on the CPU: the same runs (every count, the
    same events processed by the same robots); distances agree to float32 rounding (XLA's
    CPU compiler fuses the two forms' programs differently, contracting different
    multiply-adds: the last bit of a sum of 3 robots' paths may differ)."""
    config = mx.Config(n_robots=3, n_events=4, horizon_s=4.0)
    params = mx.Params.stack([presets.get("fig5a").params, presets.get("fig9b").params])
    auto = mx.simulate(config, params, runs=2, seed=3)
    before = mx.sim._evaluate_planned._cache_size()
    forced = mx.simulate(config, params, runs=2, seed=3, plan=GPU_FORM)
    assert mx.sim._evaluate_planned._cache_size() == before + 1   # its own program
    for col in auto.columns:
        if auto[col].dtype.kind == "f":
            np.testing.assert_allclose(forced[col], auto[col], rtol=1e-6, err_msg=col)
        else:
            assert (forced[col] == auto[col]).all(), col


def test_batch_minor_layout_gives_the_same_bits():
    """Plan.layout "batch_minor" (the CPU's default for all pairs): under vmap the camera's
    stimuli and the respawn bits are computed with the arena axis innermost (custom_vmap
    rules); on random scenes, including crowded ones, a bounded and an unbounded view,
    every output has the bits of the batch-major form (outside vmap it is the per-arena
    form itself, which the unbatched tests run)."""
    import jax.numpy as jnp
    from mjxswarm import prng
    assert CPU_FORM.layout == "batch_minor" and GPU_FORM.layout == "batch_major"
    assert plan_for(mx.Config(n_robots=60, n_events=60), 8, 1, "cpu").layout == "batch_major"
    rng = np.random.default_rng(5)
    b = 96
    pose = np.concatenate([rng.uniform(-0.8, 0.8, (b, 5, 2)),
                           rng.uniform(-np.pi, np.pi, (b, 5, 1))], -1).astype(np.float32)
    pose[: b // 2, 1:, :2] = pose[: b // 2, :1, :2] + rng.uniform(-0.08, 0.08, (b // 2, 4, 2))
    events_xy = rng.uniform(-0.8, 0.8, (b, 10, 2)).astype(np.float32)
    events_xy[: b // 4, :3] = pose[: b // 4, :3, :2]            # cameras inside events
    colour = rng.integers(0, 3, (b, 10)).astype(np.int32)
    keys = jax.vmap(lambda r: mx.run_key(1, 2, r))(jnp.arange(b, dtype=jnp.uint32))
    major = CPU_FORM.replace(layout="batch_major")
    # the reference model's camera (bounded here), then the default's
    for config in (mx.Config.reference().replace(camera_range=0.9), mx.Config()):
        def stages(p, e, c, k, config=config):
            size, centre = sensing.all_stimuli(config, p, e, c)
            return size, centre, prng.bits(jax.random.split(prng.key(k), 3)[2], (10, 5))
        outs = []
        for plan in (major, CPU_FORM):
            with execution.active(plan):
                outs.append([np.asarray(x) for x in jax.jit(jax.vmap(stages))(
                    pose, events_xy, colour, keys)])
        for got, want in zip(outs[1], outs[0]):
            assert got.shape == want.shape and np.array_equal(got.view(np.uint32),
                                                              want.view(np.uint32))
        assert np.count_nonzero(outs[0][0]) > b   # colours are seen
