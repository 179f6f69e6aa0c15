"""The neighbour grid (Plan.neighbours = "grid", mjxswarm/neighbours.py) against the
all-pairs path: every sensor reading, contact push, credit and respawn equal bit for bit
on random scenes (crowded ones, robots on cell borders and at the walls); overflow
counted and reported; a 50-robot episode on a tiny horizon."""
from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm as mx
from mjxswarm import comms, events, execution, neighbours, sensing
from mjxswarm.camera import arena_camera_masks
from mjxswarm.physics import planar
from mjxswarm.state import S1, S2, S3

# camera_range 0.5 m: camera grids of 4 x 4 cells in this arena (borders to cross)
N_ROBOTS, N_EVENTS, ARENA = 20, 24, 2.4
CONFIG = mx.Config(n_robots=N_ROBOTS, n_events=N_EVENTS, arena_size=ARENA, camera_range=0.5,
                   horizon_s=0.64)
# capacities for the crowded test scenes (15 robots in a 0.5 m square), so nothing overflows;
# the robots within IR reach compacted (as the CPU plan does) to fewer slots than the window's
GRID = mx.plan_for(CONFIG, 1, platform="cpu").replace(neighbours="grid", cell_capacity=32,
                                                      camera_candidates=48, near_candidates=24)
# the GPU plan's form: IR and contacts over every robot of the 2 x 2 cells' window, the
# camera's events and robots in two cell lists (GRID: one, as the CPU plan)
WHOLE = GRID.replace(near_candidates=0, camera_grid="separate")


def _scenes(seed: int, count: int, config=CONFIG, crowd: float = 0.5):
    """count random scenes: robots uniform or (a share `crowd` of them) crowded in a
    0.5 m square; some robots on exact cell borders and at the walls; events uniform
    and some right next to robots (so contacts happen)."""
    rng = np.random.default_rng(seed)
    r, m = config.n_robots, config.n_events
    half = config.arena_size / 2
    limit = half - config.robot_radius
    lay = neighbours.layout(config, WHOLE)        # the cells are the same in either form
    out = []
    for _ in range(count):
        xy = rng.uniform(-limit, limit, (r, 2))
        k = min(int(crowd * r), r - 5)
        centre = rng.uniform(-limit + 0.3, limit - 0.3, 2)
        xy[:k] = centre + rng.uniform(-0.25, 0.25, (k, 2))
        # on cell borders of every grid, and pressed against the walls
        for g, i in ((lay.robots, k), (lay.camera_events, k + 1), (lay.camera_robots, k + 2)):
            xy[i, 0] = -half + g.cell * rng.integers(1, max(g.side, 2))
        xy[k + 3] = (limit, rng.uniform(-limit, limit))
        xy[k + 4] = (-limit, -limit)
        xy = np.clip(xy, -limit, limit)
        heading = rng.uniform(-np.pi, np.pi, r)
        ev = rng.uniform(-half + 0.03, half - 0.03, (m, 2))
        near = rng.choice(r, m // 2)
        ev[: m // 2] = xy[near] + rng.normal(0, 0.03, (m // 2, 2))
        ev = np.clip(ev, -half + 0.03, half - 0.03)
        out.append((np.concatenate([xy, heading[:, None]], 1).astype(np.float32),
                    ev.astype(np.float32), rng.integers(0, 3, m).astype(np.int32)))
    pose, ev, colour = (np.stack(a) for a in zip(*out))
    return jnp.asarray(pose), jnp.asarray(ev), jnp.asarray(colour)


def _find(config, pose, ev, plan=None):
    return neighbours.find(config, neighbours.layout(config, plan or GRID), pose, ev)


def test_cell_lists_hold_every_object_within_reach_once():
    pose, ev, _ = _scenes(0, 20)
    lay = neighbours.layout(CONFIG, GRID)

    def lists(xy):
        table = neighbours.build(lay.robots, xy)
        return (neighbours.overflow(lay.robots, table) + neighbours.overflow(lay.radio, table),
                neighbours.candidates(lay.radio, table, xy, N_ROBOTS),
                neighbours.close(lay.robots, table, xy, N_ROBOTS))
    overflow, cands, closes = jax.jit(jax.vmap(lists))(pose[..., :2])
    assert int(overflow.sum()) == 0
    for p, cand, near in zip(np.asarray(pose), np.asarray(cands), np.asarray(closes)):
        d = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1)
        for i in range(N_ROBOTS):     # the 2 x 2 cells: everything within half a cell
            real = near[i][near[i] < N_ROBOTS]
            assert len(set(real)) == len(real) and np.all(np.diff(near[i]) >= 0)
            assert set(np.flatnonzero(d[i] <= lay.robots.cell / 2)) <= set(real)
        d = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1)
        for i in range(N_ROBOTS):
            real = cand[i][cand[i] < N_ROBOTS]
            assert len(set(real)) == len(real)                     # each once
            assert np.all(np.diff(cand[i]) >= 0)                   # in increasing index
            assert set(np.flatnonzero(d[i] <= lay.robots.reach)) <= set(real)


@pytest.mark.xla_optimised
@pytest.mark.parametrize("variant", ["default", "whole window",
                                     pytest.param("sticky", marks=pytest.mark.slow)])
def test_ir_reception_and_camera_equal_all_pairs_on_random_scenes(variant):
    plan = WHOLE if variant == "whole window" else GRID
    b = 24
    pose, ev, colour = _scenes(1, b)
    rng = np.random.default_rng(2)
    fsm = jnp.asarray(rng.choice([S1, S2, S3], (b, N_ROBOTS)), jnp.int32)
    chosen = jnp.where(fsm == S1, -1, jnp.asarray(rng.integers(0, 3, (b, N_ROBOTS)), jnp.int32))
    emission = jnp.where(fsm == S2, jnp.asarray(rng.uniform(0, 1, (b, N_ROBOTS)), jnp.float32), 0.0)
    sticky = jnp.asarray(rng.uniform(0, 1, (b, N_ROBOTS, 3)), jnp.float32)
    params = mx.Params(comm_range=0.4, saturation=25.0)

    # params go in as traced arguments, as in every run: closed over as constants, XLA
    # folds them differently in the two programs (a last-bit difference of reception)
    def both(config, params, pose, ev, colour, fsm, chosen, emission, sticky):
        state = mx.reset(config, params, jax.random.PRNGKey(0))._replace(
            pose=pose, fsm=fsm, chosen=chosen, emission=emission,
            emission_colours=sticky if config.emission == "sticky" else state_colours(config),
            events_xy=ev, events_colour=colour)
        near = _find(config, pose, ev, plan)
        exact = (sensing.ir_readings(config, pose), comms.hear(config, params, state),
                 arena_camera_masks(config, pose, ev, colour))
        masks, dropped = neighbours.camera_masks(config, near.layout, pose, ev, colour,
                                                 near.cam_events, near.cam_robots)
        grid = (neighbours.ir_readings(config, pose, near.robots),
                neighbours.hear(config, params, state, near.radio), masks)
        return exact, grid, jnp.sum(dropped) + near.overflow

    def state_colours(config):
        return jnp.zeros((N_ROBOTS, 0), jnp.float32)

    # "sticky": the reference's emissions and IR table
    for config in ([CONFIG.replace(emission="sticky", ir_table="world")] if variant == "sticky"
                   else [CONFIG]):
        with execution.active(plan):
            exact, grid, lost = jax.jit(jax.vmap(lambda p, *a: both(config, p, *a),
                                                 in_axes=(None,) + (0,) * 7))(
                params, pose, ev, colour, fsm, chosen, emission, sticky)
        assert int(jnp.sum(lost)) == 0
        for e, g in zip(jax.tree_util.tree_leaves(exact), jax.tree_util.tree_leaves(grid)):
            np.testing.assert_array_equal(np.asarray(e), np.asarray(g))
        ir, heard, (lo, _) = exact
        # the scenes exercise what they test: robots seen by IR, messages heard, colours seen
        assert (np.asarray(ir) > 67).mean() > 0.02
        assert (np.asarray(heard) > 0).mean() > 0.05
        assert (np.asarray(lo) != 0).mean() > 0.05


@pytest.mark.xla_optimised
@pytest.mark.parametrize("plan", [GRID, WHOLE], ids=["near robots", "whole window"])
def test_contact_pushes_equal_all_pairs_in_crowds_and_at_walls(plan):
    pose, ev, _ = _scenes(3, 30, crowd=0.9)
    xy = pose[..., :2]
    with execution.active(plan):
        def both(p, e):
            near = _find(CONFIG, p, e, plan)
            return (planar.resolve_contacts(CONFIG, p[:, :2]),
                    planar.resolve_contacts(CONFIG, p[:, :2], near.robots), near.overflow)
        exact, grid, lost = jax.jit(jax.vmap(both))(pose, ev)
    assert int(jnp.sum(lost)) == 0
    np.testing.assert_array_equal(np.asarray(exact), np.asarray(grid))
    moved = np.abs(np.asarray(exact) - np.asarray(xy)).max(axis=-1)
    assert (moved > 1e-4).mean() > 0.05          # crowded scenes: pushes happen


@pytest.mark.parametrize("work_per_robot", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_event_contact_credit_and_respawn_equal_all_pairs(work_per_robot):
    config = CONFIG.replace(work_per_robot=work_per_robot)
    pose, ev, colour = _scenes(4, 40)
    rng = np.random.default_rng(5)
    work = jnp.asarray(rng.choice([0.02, 0.5, 1.0], (40, N_EVENTS)), jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(6), 40)
    with execution.active(GRID):
        def both(params, k, p, e, c, w):
            near = _find(config, p, e)
            return (events.process(config, params, k, p[:, :2], e, c, w),
                    events.process(config, params, k, p[:, :2], e, c, w, near=near))
        exact, grid = jax.jit(jax.vmap(both, in_axes=(None,) + (0,) * 5))(
            mx.Params(), keys, pose, ev, colour, work)
    for e, g in zip(exact, grid):
        np.testing.assert_array_equal(np.asarray(e), np.asarray(g))
    assert int(np.asarray(exact.completed).max()) <= neighbours.layout(config, GRID).respawn_keep
    assert int(np.asarray(exact.completed).sum()) > 20           # credits happen
    assert int(np.asarray(exact.processed).sum()) == int(np.asarray(exact.completed).sum())


def test_respawns_beyond_their_slots_are_counted_and_the_first_ones_tested():
    # every event finishes (work 0.02, a robot on each): 2 slots, the rest counted
    tight = GRID.replace(respawn_slots=2)
    lay = neighbours.layout(CONFIG, tight)
    pose, ev, colour = _scenes(8, 6)
    ev = jnp.concatenate([pose[:, :, :2], pose[:, :N_EVENTS - N_ROBOTS, :2]], 1)  # on robots
    work = jnp.full((6, N_EVENTS), 0.02, jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(9), 6)
    with execution.active(tight):
        def both(k, p, e, c, w):
            near = neighbours.find(CONFIG, lay, p, e)
            return (events.process(CONFIG, mx.Params(), k, p[:, :2], e, c, w),
                    events.process(CONFIG, mx.Params(), k, p[:, :2], e, c, w, near=near))
        exact, grid = jax.jit(jax.vmap(both))(keys, pose, ev, colour, work)
    done = np.asarray(exact.completed)
    assert (done == N_EVENTS).all()
    with execution.active(tight):   # what sim.step adds to neighbour_overflow
        counted = jax.jit(jax.vmap(lambda c: neighbours.respawn_overflow(lay, c)))(grid.completed)
    np.testing.assert_array_equal(np.asarray(counted), done - 2)
    # the two tested respawns (the lowest indices) are the all-pairs ones
    np.testing.assert_array_equal(np.asarray(grid.events_xy)[:, :2], np.asarray(exact.events_xy)[:, :2])
    np.testing.assert_array_equal(np.asarray(grid.events_colour)[:, :2],
                                  np.asarray(exact.events_colour)[:, :2])
    np.testing.assert_array_equal(np.asarray(grid.processed), np.asarray(exact.processed))
    # the others stay in place with their colour (counted above), their work renewed
    np.testing.assert_array_equal(np.asarray(grid.events_xy)[:, 2:], np.asarray(ev)[:, 2:])
    np.testing.assert_array_equal(np.asarray(grid.events_colour)[:, 2:], np.asarray(colour)[:, 2:])
    np.testing.assert_array_equal(np.asarray(grid.events_work), 1.0)


@pytest.mark.parametrize("rng", ["jax", "unrolled"])
def test_rows_of_bits_are_the_rows_of_the_whole_draw(rng):
    from mjxswarm import prng
    rows = jnp.asarray([0, 7, 3, 999, 1000, 5], jnp.int32)    # 1000: an empty slot
    with execution.active(GRID.replace(rng=rng)):
        def both(k):
            k = prng.key(k)
            return (jax.random.bits(k, (1000, 5), jnp.uint32),
                    events.rows_of_bits(k, 1000, 5, rows))
        whole, part = jax.jit(both)(jax.random.PRNGKey(4))
    real = np.asarray(rows) < 1000
    np.testing.assert_array_equal(np.asarray(part)[real], np.asarray(whole)[np.asarray(rows)[real]])


@pytest.mark.slow
@pytest.mark.parametrize("camera_grid", ["merged", "separate"])
def test_whole_run_on_the_grid_equals_all_pairs_and_reports_no_overflow(camera_grid):
    # 30 robots, 10 steps, every preset family: public (comms), adaptive, specialised
    names = ["fig3a", "fig5a", "fig7a", "fig9a"]
    all_pairs = GRID.replace(neighbours="all_pairs")
    a = mx.simulate(CONFIG, names, runs=1, seed=3, plan=all_pairs)
    g = mx.simulate(CONFIG, names, runs=1, seed=3, plan=GRID.replace(camera_grid=camera_grid))
    assert "neighbour_overflow" not in a.columns
    assert (g["neighbour_overflow"] == 0).all()
    for col in a.columns:
        np.testing.assert_array_equal(a[col].to_numpy(), g[col].to_numpy(), err_msg=col)


def test_window_overflow_is_counted_and_the_lowest_indices_kept():
    # cell capacity 2: window rows of 2 cells hold 4 (IR, contacts), of 3 cells 6 (radio)
    lay = neighbours.layout(CONFIG, GRID.replace(cell_capacity=2))
    g = lay.robots
    assert (g.span, g.capacity, lay.radio.span, lay.radio.capacity) == (2, 4, 3, 6)
    centre = lambda i, j: [-g.half + (i + 0.5) * g.cell, -g.half + (j + 0.5) * g.cell]
    # 5 robots in cell (1, 1), 2 in cell (2, 1), 1 in cell (4, 4)
    xy = np.array([centre(1, 1)] * 5 + [centre(2, 1)] * 2 + [centre(4, 4)], np.float32)
    xy = jnp.asarray(xy + np.linspace(0, 1e-3, len(xy))[:, None].astype(np.float32))
    with execution.active(GRID):
        table, lost, lost3, near = jax.jit(lambda a: (lambda t: (
            t, neighbours.overflow(g, t), neighbours.overflow(lay.radio, t),
            neighbours.close(g, t, a, len(xy))))(neighbours.build(g, a)))(xy)
    np.testing.assert_array_equal(np.asarray(table.order), np.arange(len(xy)))
    # 2-cell window rows: [0, 1] holds 5 (1 beyond), [1, 2] holds 7 (3 beyond), [2, 3] 2
    assert int(lost) == 1 + 3
    # 3-cell window rows: [0..2] and [1..3] hold 7 (1 beyond each)
    assert int(lost3) == 1 + 1
    kept = np.asarray(near)[0]
    assert kept[kept < len(xy)].tolist() == [0, 1, 2, 3]     # the first 4 of the window row


@pytest.mark.slow
def test_overflow_is_counted_and_reported():
    tight = GRID.replace(cell_capacity=1, camera_candidates=2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = mx.simulate(CONFIG, "fig9a", runs=2, seed=0, plan=tight)
    assert (df["neighbour_overflow"] > 0).all()
    assert any("overflowed the neighbour grid" in str(w.message)
               and "near_candidates" in str(w.message) for w in caught)
    # a radio range beyond the grid's reach counts every robot, every step
    out = mx.evaluate(CONFIG, mx.Params.stack([mx.Params(comm_range=0.9)]),
                      jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(1, dtype=jnp.uint32)),
                      plan=GRID)
    assert out["neighbour_overflow"][0] >= N_ROBOTS * CONFIG.n_steps


def test_plan_picks_the_grid_for_large_swarms_and_validates():
    small, large = mx.Config(), mx.Config(n_robots=50, n_events=100, arena_size=1.6 * math.sqrt(10))
    assert mx.plan_for(small, 64, platform="cpu").neighbours == "all_pairs"
    assert mx.plan_for(large, 64, platform="cpu").neighbours == "grid"
    assert mx.plan_for(large, 64, platform="cpu") == mx.plan_for(large, 64, platform="cpu")
    with pytest.raises(ValueError, match="neighbours"):
        mx.Plan(neighbours="kd_tree")
    with pytest.raises(ValueError, match="cell_capacity"):
        mx.Plan(cell_capacity=-1)
    with pytest.raises(ValueError, match="respawn_slots"):
        mx.Plan(respawn_slots=1.5)
    with pytest.raises(ValueError, match="comm_reach"):
        mx.Plan(comm_reach=0.0)
    with pytest.raises(ValueError, match="camera_range"):
        mx.Config(camera_range=-1.0)


def test_fifty_robot_episode_runs_on_the_grid():
    n = 50
    config = mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5),
                       camera_range=1.0, horizon_s=0.64)
    df = mx.simulate(config, "fig3a", runs=2, seed=0)           # plan_for picks the grid
    assert len(df) == 2 and (df["neighbour_overflow"] == 0).all()
    assert np.isfinite(df["distance_m"]).all() and (df["distance_m"] > 0).all()
    assert (df["frac_s1"] + df["frac_s2"] + df["frac_s3"]).round(5).eq(1).all()


def test_camera_beyond_its_candidates_counts_the_drops():
    tight = GRID.replace(camera_candidates=2)
    pose, ev, colour = _scenes(8, 12)
    lay = neighbours.layout(CONFIG, tight)

    def both(p, e, c):
        near = neighbours.find(CONFIG, lay, p, e)
        masks, dropped = neighbours.camera_masks(CONFIG, lay, p, e, c, near.cam_events,
                                                 near.cam_robots)
        return arena_camera_masks(CONFIG, p, e, c), masks, dropped
    with execution.active(tight):
        exact, grid, dropped = jax.jit(jax.vmap(both))(pose, ev, colour)
    dropped = np.asarray(dropped)
    assert dropped.sum() > 0 and (dropped == 0).mean() > 0.3
    differ = np.zeros(dropped.shape, bool)
    for e, g in zip(exact, grid):
        differ |= np.any(np.asarray(e) != np.asarray(g), axis=-1)
    assert not np.any(differ & (dropped == 0))      # a view with nothing dropped is exact
    assert np.any(differ)                           # drops do show


def test_camera_kernel_refuses_a_bounded_view():
    pose, ev, colour = _scenes(9, 1)
    with execution.active(GRID.replace(camera="kernel", neighbours="all_pairs")):
        with pytest.raises(ValueError, match="camera_range"):
            sensing.all_stimuli(CONFIG, pose[0], ev[0], colour[0])
    assert mx.plan_for(CONFIG, 65536, platform="gpu").camera == "xla"
    assert mx.plan_for(CONFIG.replace(camera_range=math.inf), 65536, platform="gpu").camera == "kernel"


def test_program_outputs_do_not_grow_with_the_robot_count():
    """evaluate_fn returns the per-robot counts as two arrays (one output per robot made
    the program, and its compile, grow with n); metrics.columns gives the table's columns."""
    from mjxswarm import metrics
    outs = {}
    for n in (5, 50):
        config = mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5),
                           camera_range=1.0, horizon_s=0.128)
        params = mx.Params.stack([mx.Params()] * 2)
        keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(2, dtype=jnp.uint32))
        outs[n] = jax.eval_shape(mx.evaluate_fn(config, batch=2), params, keys)
        assert outs[n]["robot_tasks"].shape == (2, n)
        assert outs[n]["robot_tasks_by_colour"].shape == (2, n, config.n_colours)
        cols = metrics.columns(config, {k: np.zeros(v.shape, v.dtype) for k, v in outs[n].items()})
        assert list(cols) == list(metrics.metric_names(config)) + (
            [metrics.OVERFLOW] if n == 50 else [])
    assert set(outs[50]) - set(outs[5]) == {metrics.OVERFLOW}   # the grid's count only


def test_first_bits_takes_the_first_set_entries_and_counts_the_rest():
    rng = np.random.default_rng(11)
    masks = [rng.uniform(size=(64, 70)) < 0.1, rng.uniform(size=(64, 5)) < 0.5]
    with execution.active(GRID):
        slot, beyond = jax.jit(lambda a, b: neighbours.first_bits([a, b], 6))(*masks)
    whole = np.concatenate(masks, axis=1)
    for row, s, d in zip(whole, np.asarray(slot), np.asarray(beyond)):
        on = np.flatnonzero(row)
        assert s.tolist() == (on[:6].tolist() + [whole.shape[1]] * 6)[:6]
        assert d == max(len(on) - 6, 0)


def test_sort_rows_sorts_with_ties():
    x = np.random.default_rng(13).integers(0, 9, (300, 16)).astype(np.int32)
    x[:, -3:] = 20                                  # empty slots: equal, last
    with execution.active(GRID):
        got = jax.jit(neighbours.sort_rows)(jnp.asarray(x))
    np.testing.assert_array_equal(np.asarray(got), np.sort(x, axis=-1))


def test_radio_beyond_its_candidates_counts_the_drops():
    pose, ev, _ = _scenes(12, 6, crowd=0.9)
    tight = GRID.replace(radio_candidates=3)
    lay = neighbours.layout(CONFIG, tight)
    with execution.active(tight):
        radios, overflows = jax.jit(jax.vmap(lambda p, e: (
            lambda near: (near.radio, near.overflow))(neighbours.find(CONFIG, lay, p, e))))(pose, ev)
    for p, radio, overflow in zip(np.asarray(pose), np.asarray(radios), np.asarray(overflows)):
        d = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1)
        within = (d <= lay.robots.reach) & ~np.eye(N_ROBOTS, dtype=bool)
        assert overflow == np.maximum(within.sum(1) - 3, 0).sum() > 0
        for i in range(N_ROBOTS):   # the kept ones: within reach, increasing index
            kept = radio[i][radio[i] < N_ROBOTS]
            assert len(kept) == min(within[i].sum(), 3) and np.all(np.diff(kept) > 0)
            assert within[i][kept].all()


def test_near_robots_are_those_within_ir_reach_and_the_rest_counted():
    pose, ev, _ = _scenes(13, 6, crowd=0.9)
    for keep in (24, 3):
        plan = GRID.replace(near_candidates=keep)
        lay = neighbours.layout(CONFIG, plan)
        assert lay.near_keep == keep
        with execution.active(plan):
            nears, overflows, wholes = jax.jit(jax.vmap(lambda p, e: (
                lambda f: (f.robots, f.overflow, neighbours.find(
                    CONFIG, neighbours.layout(CONFIG, WHOLE), p, e).overflow))(
                neighbours.find(CONFIG, lay, p, e))))(pose, ev)
        assert nears.shape[-1] == keep
        reach = neighbours.near_reach(CONFIG)
        for p, near, overflow, whole in zip(*(np.asarray(a) for a in (pose, nears, overflows, wholes))):
            d = np.linalg.norm(p[:, None, :2] - p[None, :, :2], axis=-1)
            within = (d <= reach) & ~np.eye(N_ROBOTS, dtype=bool)
            # the tables' other sources are the same; the robots beyond the kept counted
            assert overflow - whole == np.maximum(within.sum(1) - keep, 0).sum()
            for i in range(N_ROBOTS):
                kept = near[i][near[i] < N_ROBOTS]
                assert len(set(kept)) == len(kept) == min(within[i].sum(), keep)
                assert within[i][kept].all()
        if keep == 3:
            assert int(overflows.sum()) > int(wholes.sum())   # crowds do overflow 3 slots
        else:
            assert int(overflows.sum()) == int(wholes.sum()) == 0
    # the window's own size or more: not compacted
    assert neighbours.layout(CONFIG, GRID.replace(near_candidates=64)).near_keep == 0
    with pytest.raises(ValueError, match="near_candidates=-1.*0: not compacted"):
        mx.Plan(near_candidates=-1)
    assert mx.plan_for(CONFIG, 1, platform="cpu").near_candidates == execution.NEAR_CANDIDATES_CPU
    assert mx.plan_for(CONFIG, 1, platform="gpu").near_candidates == 0


def test_plans_keep_24_camera_candidates_on_cpus_and_16_elsewhere():
    # 500 robots at the paper's density: 18 objects passed the cheap in-view test in runs
    # of 180 s (docs/scaling.md), more than the 16 kept elsewhere
    big = mx.Config(n_robots=500, n_events=1000, arena_size=16.0, camera_range=1.0)
    cpu, gpu = (neighbours.layout(big, mx.plan_for(big, 2, platform=p)) for p in ("cpu", "gpu"))
    assert cpu.camera_keep == execution.CAMERA_CANDIDATES_CPU == 24
    assert gpu.camera_keep == 16
    # an explicit choice stands on any platform
    assert neighbours.layout(big, mx.plan_for(big, 2, platform="cpu").replace(
        camera_candidates=16)).camera_keep == 16
    # so the grid's sizes differ by platform, and sweeps record them (sweep/run.py)
    on_cpu, on_gpu = (neighbours.signature(big, mx.plan_for(big, 2, platform=p))
                      for p in ("cpu", "gpu"))
    assert "kept 24" in on_cpu and "kept 16" in on_gpu and on_cpu != on_gpu
    # one cell list for the camera's events and robots on CPUs, two elsewhere
    assert cpu.camera_merged and not gpu.camera_merged and gpu.camera_robots is not None
    assert "events and robots" in on_cpu and "events and robots" not in on_gpu
    with pytest.raises(ValueError, match="camera_grid"):
        mx.Plan(camera_grid="one")
    assert neighbours.signature(mx.Config(), mx.plan_for(mx.Config(), 2, platform="cpu")) is None


def test_view_windows_hold_everything_the_camera_can_see():
    # 20,000 random headings and positions (walls included), objects on the view cone's
    # far arc and edges: each lies in the 3 x 3 cells from the view corner
    lay = neighbours.layout(CONFIG, GRID)
    g = lay.camera_events
    rng = np.random.default_rng(21)
    n = 20000
    half = CONFIG.arena_size / 2
    pose = np.stack([rng.uniform(-half, half, n), rng.uniform(-half, half, n),
                     rng.uniform(-np.pi, np.pi, n)], -1).astype(np.float32)
    pose[:200, 2] = np.repeat(np.float32([0, np.pi / 2, np.pi, -np.pi / 2, -np.pi]), 40)
    rad = max(CONFIG.event_radius, CONFIG.robot_radius)
    a = CONFIG.camera_fov / 2
    t = rng.uniform(-1, 1, (n, 1)) * a                      # direction within the fov
    t[:, 0][::3] = np.sign(t[:, 0][::3]) * a                # on the cone's edges
    d = (CONFIG.camera_range + rad) * np.sqrt(rng.uniform(0, 1, (n, 1)))
    d[::2] = CONFIG.camera_range + rad                      # on the far arc
    h = pose[:, 2:3] + t
    cx = pose[:, 0:1] + CONFIG.camera_offset * np.cos(pose[:, 2:3])
    cy = pose[:, 1:2] + CONFIG.camera_offset * np.sin(pose[:, 2:3])
    spread = rng.uniform(-1, 1, (n, 2)) * rad               # within a radius of the cone
    ox, oy = cx + d * np.cos(h) + spread[:, :1], cy + d * np.sin(h) + spread[:, 1:]
    with execution.active(GRID):
        ix, iy = jax.jit(lambda p: neighbours._view_corner(CONFIG, g, p))(jnp.asarray(pose))
    ox, oy = np.clip(ox[:, 0], -half, half), np.clip(oy[:, 0], -half, half)
    cell_x = np.clip(np.floor((ox + g.half) / g.cell), 0, g.side - 1)
    cell_y = np.clip(np.floor((oy + g.half) / g.cell), 0, g.side - 1)
    ix, iy = np.asarray(ix), np.asarray(iy)
    assert g.span == 3 and g.side > 3
    assert ((cell_x >= ix) & (cell_x < ix + 3) & (cell_y >= iy) & (cell_y < iy + 3)).all()


@pytest.mark.xla_optimised   # at level 0 without fusion emitters distance_m differs in the last bit
def test_chain_limit_gives_the_same_bits_and_a_smaller_program():
    # the GPU's reduction form on the CPU: chains, with and without native reductions
    # over the grid's long candidate axes (Plan.chain_limit)
    # 8 per cell: window rows of 16-24 slots, so the limit of 16 still splits the axes, in
    # a smaller program than 32 per cell (this test compiles two, at XLA level 1: 22 s vs 27 s)
    chains = GRID.replace(reductions="chains", materialise=False, rng="jax", cell_capacity=8)
    limited = chains.replace(chain_limit=16)
    config = CONFIG.replace(horizon_s=1.92)
    params = mx.Params.stack([mx.presets.get("fig9a").params] * 2)
    keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(2, dtype=jnp.uint32))
    outs, sizes = [], []
    for plan in (chains, limited):
        f = mx.evaluate_fn(config, plan, batch=2)
        sizes.append(len(f.lower(params, keys).as_text()))
        outs.append(f(params, keys))
    for k in outs[0]:
        np.testing.assert_array_equal(np.asarray(outs[0][k]), np.asarray(outs[1][k]), err_msg=k)
    assert (np.asarray(outs[0]["distance_m"]) > 0).all()      # robots moved, met, turned
    assert sizes[1] < 0.95 * sizes[0]          # the chains of 17-32 terms are gone


def test_grid_program_size_does_not_grow_with_the_robot_count():
    # issue 17 item 2: compile time independent of the robot count. No op per robot,
    # event or slot: reductions over long axes are pairwise trees (numerics.CHAIN_TERMS),
    # the tables fixed-capacity windows; measured as the lowered program's op count under
    # the GPU's reduction form ("chains", the one that unrolls), 50 and 400 robots
    counts = []
    for n in (50, 400):
        cfg = mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * np.sqrt(n / 5),
                        camera_range=1.0, horizon_s=0.32)
        plan = mx.plan_for(cfg, 2, platform="gpu").replace(camera="xla", neighbours="grid")
        params = mx.Params.stack([mx.presets.get("fig9a").params] * 2)
        keys = jax.vmap(lambda r: mx.run_key(0, 0, r))(jnp.arange(2, dtype=jnp.uint32))
        counts.append(mx.evaluate_fn(cfg, plan, batch=2).lower(params, keys).as_text().count(" = "))
    assert counts[1] < 1.05 * counts[0], counts
    with pytest.raises(ValueError, match="chain_limit"):
        mx.Plan(chain_limit=-1)


def test_headroom_recount_matches_the_grid_overflow():
    """benchmarks/grid_headroom.py's count of window-row occupancy agrees with the
    grid's own overflow count (`neighbours.overflow`) for crowded scenes, so its headroom
    table measures what the tables hold."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "benchmarks" / "grid_headroom.py"
    spec = importlib.util.spec_from_file_location("grid_headroom", path)
    headroom = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(headroom)
    lay = neighbours.layout(CONFIG, WHOLE.replace(cell_capacity=2))
    merged = neighbours.layout(CONFIG, GRID.replace(cell_capacity=2)).camera_events
    pose, ev, _ = _scenes(11, 6, crowd=0.7)
    counted = 0
    for p, e in zip(np.asarray(pose), np.asarray(ev)):
        for grid, xy in ((lay.robots, p[:, :2]), (lay.radio, p[:, :2]),
                         (lay.camera_events, e), (lay.camera_robots, p[:, :2]),
                         (merged, np.concatenate([e, p[:, :2]]))):
            occ = headroom.row_occupancy(grid, xy)
            want = int(neighbours.overflow(grid, neighbours.build(grid, jnp.asarray(xy))))
            assert int(np.maximum(occ - grid.capacity, 0).sum()) == want
            assert occ.sum() >= len(xy)           # every object in some window row
            counted += want
    assert counted > 0                            # the crowds do overflow at 2 per cell


def test_table_reuse_bound_runs_the_models_program_when_tables_are_fresh():
    """benchmarks/table_reuse_bound.py's blocks of K steps sharing one table build: with
    K = 1 they run the plan's program (the same outputs bit for bit), so its rows for
    K > 1 time the model's step with only the table builds left out; an --every that does
    not divide the episode is refused."""
    import importlib.util
    import pathlib
    import sys

    root = pathlib.Path(__file__).parents[1] / "benchmarks"
    sys.path.insert(0, str(root))
    try:
        spec = importlib.util.spec_from_file_location("table_reuse_bound",
                                                      root / "table_reuse_bound.py")
        bound = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(bound)
        plain = bound.plan_ab.program(20, {}, 40, 0.64, "fig9a")
        from mjxswarm import sim
        with bound.tables_every(1):
            assert sim.run_from.__module__ == "table_reuse_bound"   # traced through blocks
            blocks = bound.plan_ab.program(20, {}, 40, 0.64, "fig9a")
    finally:
        sys.path.remove(str(root))
    assert sim.run_from.__module__ == "mjxswarm.sim"     # the patch ends with its block
    a, b = plain["call"](), blocks["call"]()
    assert "neighbours='grid'" in plain["plan"]
    for name in a:
        np.testing.assert_array_equal(np.asarray(a[name]), np.asarray(b[name]))
    with pytest.raises(SystemExit):
        bound.main(["--every", "3", "--horizon", "0.64"])
