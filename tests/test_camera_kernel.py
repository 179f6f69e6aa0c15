"""The GPU camera kernel (Pallas, run here in its interpreter) computes exactly
`sensing.camera_masks` for every robot of a batch of arenas, and the simulation uses it
only where its execution plan chooses it (`Plan.camera`)."""
import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import camera_kernel, execution, sensing
from mjxswarm.execution import Plan


def _scenes(n, config, seed):
    rng = np.random.default_rng(seed)
    r, m, h = config.n_robots, config.n_events, config.arena_size / 2
    poses = np.c_[rng.uniform(-h, h, (n * r, 2)), rng.uniform(-np.pi, np.pi, n * r)]
    poses = poses.astype(np.float32).reshape(n, r, 3)
    poses[:, 1, :2] = poses[:, 0, :2] + rng.normal(0, 0.1, (n, 2))     # close occluders
    events = rng.uniform(-h, h, (n, m, 2)).astype(np.float32)
    events[:, : m // 2] = poses[:, :1, :2] + rng.normal(0, 0.3, (n, m // 2, 2))
    colour = rng.integers(0, config.n_colours, (n, m)).astype(np.int32)
    return poses, events, colour


def _reference(config, poses, events, colour):
    return jax.jit(jax.vmap(lambda p, e, c: sensing.arena_camera_masks(config, p, e, c)))(
        poses, events, colour)


def test_kernel_equals_camera_masks_bit_for_bit():
    config = mx.Config()
    scenes = _scenes(60, config, 0)  # not a multiple of the block: padded arenas dropped
    want = _reference(config, *scenes)
    got = camera_kernel.batched_masks(config, *map(jnp.asarray, scenes))
    for w, g in zip(want, got):
        assert g.shape == (60, config.n_robots, config.n_colours) and g.dtype == jnp.uint32
        np.testing.assert_array_equal(np.asarray(g), np.asarray(w))
    assert np.count_nonzero(np.asarray(want[0]) | np.asarray(want[1])) > 100  # colours seen


def test_kernel_other_counts():
    config = mx.Config(n_robots=3, n_events=4, n_colours=2)
    scenes = _scenes(20, config, 1)
    for w, g in zip(_reference(config, *scenes), camera_kernel.batched_masks(config, *map(jnp.asarray, scenes))):
        np.testing.assert_array_equal(np.asarray(g), np.asarray(w))


def test_arena_masks_is_the_kernel_under_vmap_and_xla_alone():
    config = mx.Config()
    poses, events, colour = _scenes(8, config, 2)
    want = _reference(config, poses, events, colour)
    fn = lambda p, e, c: camera_kernel.arena_masks(config, p, e, c)  # noqa: E731
    batched = jax.jit(jax.vmap(fn))(poses, events, colour)
    one = jax.jit(fn)(poses[3], events[3], colour[3])
    shared = jax.jit(jax.vmap(fn, in_axes=(0, None, None)))(poses, events[0], colour[0])
    for k in range(2):
        np.testing.assert_array_equal(np.asarray(batched[k]), np.asarray(want[k]))
        np.testing.assert_array_equal(np.asarray(one[k]), np.asarray(want[k][3]))
        np.testing.assert_array_equal(
            np.asarray(shared[k]), np.asarray(_reference(config, poses, np.repeat(events[:1], 8, 0),
                                                         np.repeat(colour[:1], 8, 0))[k]))


def test_kernel_runs_where_the_plan_says():
    config = mx.Config()
    poses, events, colour = _scenes(8, config, 3)

    def jaxpr(fn):  # a new function each time: jax caches traces per function
        return str(jax.make_jaxpr(jax.vmap(fn))(poses, events, colour))

    # arena_masks: the kernel under vmap over at least min_batch arenas
    assert "pallas_call" not in jaxpr(lambda p, e, c: camera_kernel.arena_masks(config, p, e, c, 9))
    assert "pallas_call" in jaxpr(lambda p, e, c: camera_kernel.arena_masks(config, p, e, c, 8))
    # the step's camera: the kernel exactly where the execution plan chose it
    stimuli = lambda p, e, c: sensing.all_stimuli(config, p, e, c)  # noqa: E731
    assert "pallas_call" not in jaxpr(stimuli)
    with execution.active(Plan(camera="kernel")):
        assert "pallas_call" in jaxpr(stimuli)
        kernel = jax.vmap(stimuli)(poses, events, colour)
    xla = jax.vmap(stimuli)(poses, events, colour)
    for k in range(2):
        np.testing.assert_array_equal(np.asarray(kernel[k]), np.asarray(xla[k]))
