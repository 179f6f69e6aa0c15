"""The model choices where the paper and the original code differ (Config options and
Config.reference()): each changes what a user would see, and the defaults stay as before."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxswarm
from mjxswarm import comms, events
from mjxswarm.config import Config, Params
from mjxswarm.state import S1, S2

SMALL = dict(n_robots=2, n_events=3)


def _steps_to_finish(config, positions):
    xy = jnp.array([[0.0, 0.0], [0.7, 0.7], [-0.7, 0.7]], jnp.float32)
    colour, work = jnp.zeros(3, jnp.int32), jnp.ones(3, jnp.float32)
    key = jax.random.PRNGKey(0)
    for t in range(100):
        key, k = jax.random.split(key)
        xy, colour, work, processed, done = events.process(
            config, Params(), k, jnp.asarray(positions, jnp.float32), xy, colour, work)
        if int(done):
            return t + 1
    return None


def test_work_per_robot_makes_two_robots_twice_as_fast():
    two = [[0.01, 0.0], [-0.01, 0.0]]
    assert _steps_to_finish(Config(**SMALL), two) == 50                       # the paper
    assert _steps_to_finish(Config(**SMALL, work_per_robot=True), two) == 25  # the code
    assert _steps_to_finish(Config(**SMALL, work_per_robot=True), [[0.01, 0.0], [0.5, 0.5]]) == 50


def test_stimulus_cap_keeps_eq1_at_or_below_the_camera_stimulus():
    params = Params(alpha=1.0, beta=0.2)
    sigma = jnp.array([[10.0, 0.0, 30.0]])
    received = jnp.array([[0.0, 0.0, 0.1]])
    free = comms.modulate(Config(), params, sigma, received)
    capped = comms.modulate(Config(stimulus_cap="camera"), params, sigma, received)
    np.testing.assert_allclose(free, [[12.0, 0.0, 30.8]], rtol=1e-6)        # beta inflates
    np.testing.assert_allclose(capped, [[10.0, 0.0, 30.0]], rtol=1e-6)      # as the code


def _trajectory(config, params, run=0):
    return mjxswarm.rollout(config, params, mjxswarm.run_key(3, 0, run)).trajectory


def test_camera_period_holds_the_stimulus_between_images():
    cfg = Config(**SMALL, horizon_s=6.4, camera_period=8)
    stim = np.asarray(_trajectory(cfg, Params(theta=1e6)).stimulus)     # (T, R, C), robots spin
    changed = np.any(stim[1:] != stim[:-1], axis=(1, 2))                  # step t -> t + 1
    steps = np.nonzero(changed)[0] + 1
    assert steps.size > 3 and np.all(steps % 8 == 0)
    every = np.asarray(_trajectory(cfg.replace(camera_period=1), Params(theta=1e6)).stimulus)
    moved = np.nonzero(np.any(every[1:] != every[:-1], axis=(1, 2)))[0] + 1
    assert np.any(moved % 8 != 0)


def _search_spells_before_a_choice(fsm):
    """Lengths of the S1 spells (in StepInfo.fsm, the state after each step's decision)
    that end in a choice (S2 next)."""
    out = []
    for r in range(fsm.shape[1]):
        run = 0
        for t in range(fsm.shape[0]):
            if fsm[t, r] == S1:
                run += 1
            else:
                if fsm[t, r] == S2 and run:
                    out.append(run)
                run = 0
    return out


def test_search_delay_allows_no_choice_before_that_many_search_steps():
    params = Params(theta=2.0)
    spells = {}
    for delay in (0, 19):
        traj = _trajectory(Config(**SMALL, horizon_s=40.0), params.replace(search_delay=delay), run=2)
        spells[delay] = _search_spells_before_a_choice(np.asarray(traj.fsm))
    assert len(spells[19]) >= 2 and min(spells[19]) >= 19
    assert min(spells[0]) < 18


def test_adapt_on_fsm_raises_thresholds_at_each_end_of_s3():
    """The reference controller adds +1 at each S3 -> S1, whether or not the robot was the
    one credited with the event."""
    params = Params(theta=4.0, delta_theta=0.01, steepness=np.inf)
    cfg = Config(**SMALL, horizon_s=30.0, adapt_on="fsm")
    traj = _trajectory(cfg, params, run=1)
    fsm, th = np.asarray(traj.fsm), np.asarray(traj.thresholds)[:, :, 0]
    ends = (fsm[:-1] == 2) & (fsm[1:] == S1)
    rises = np.diff(th, axis=0) > 0.5
    assert ends.sum() >= 1
    # every rise of a threshold coincides with an S3 that ended the step before
    t, r = np.nonzero(rises)
    assert all(fsm[tt, rr] == 2 for tt, rr in zip(t, r))


def test_reference_config_and_validation():
    ref = Config.reference()
    assert (ref.arena_size, ref.spawn_margin, ref.camera_period, ref.camera_fov) == (2.0, 0.05, 8, 1.1)
    assert (ref.ir_table, ref.ir_bias, ref.emission) == ("world", 300.0, "sticky")
    assert ref.work_per_robot and ref.choice == "ordered" and ref.stimulus_cap == "camera"
    assert ref.adapt_on == "fsm" and Config.reference(n_robots=3).n_robots == 3
    for field, bad in (("camera_period", 0), ("emission", "all"), ("spec_floor", 0), ("ir_table", "webots"),
                       ("stimulus_cap", "raw"), ("adapt_on", "x"), ("work_per_robot", 1),
                       ("spawn_margin", 0.01), ("spawn_margin", 0.9)):
        with pytest.raises(ValueError, match=field):
            Config(**{field: bad})


def test_reference_events_spawn_over_the_codes_square():
    far = jnp.array([[10.0, 10.0]])
    xy = np.asarray(events.spawn(Config.reference(), jax.random.PRNGKey(0), far, (20000,))[0])
    assert np.abs(xy).max() <= 0.95 and np.abs(xy).max() > 0.94


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_chained_runs_keep_the_controllers_and_nothing_else():
    """chain_runs: run 0 is the unchained run 0; later runs start with the thresholds the
    previous run ended with (here adaptive ones), so they differ from fresh runs; a row is
    the same whatever other rows are asked with it."""
    cfg = Config(**SMALL, horizon_s=12.8)
    params = Params(theta=30.0, delta_theta=0.5, steepness=30)        # thresholds fall fast
    fresh = mjxswarm.simulate(cfg, params, runs=3, seed=4)
    chained = mjxswarm.simulate(cfg.replace(chain_runs=True), params, runs=3, seed=4)
    cols = ["tasks", "distance_m"]
    np.testing.assert_array_equal(fresh.loc[0, cols], chained.loc[0, cols])
    # a fresh run starts at theta = 30 and spends its first 50 steps lowering it
    assert chained.frac_s1[1:].mean() < fresh.frac_s1[1:].mean()
    again = mjxswarm.sim.simulate_runs(cfg.replace(chain_runs=True), Params.stack([params]),
                                       [0], [2], seed=4)
    np.testing.assert_array_equal(again.loc[0, cols], chained.loc[2, cols])


def test_code_reception_averages_packets_and_counts_s2_senders_twice():
    params = Params(comm_range=0.4, saturation=25.0)
    pos = jnp.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.3], [0.0, -0.5]], jnp.float32)
    vectors = jnp.array([[0, 0, 0], [1.0, 0, 0], [0, 0.5, 0], [1.0, 1.0, 1.0]], jnp.float32)
    packets = jnp.array([1, 2, 1, 1])
    got = np.asarray(comms.reception_packets(Config(), params, pos, vectors, packets))
    # robot 0 hears robot 1 twice (strength capped at 1) and robot 2 once (strength (0.2/0.3)^2);
    # robot 3 is out of range; the sum over 3 packets is divided by 3
    s2 = (1 / 0.09) / 25
    np.testing.assert_allclose(got[0], [2 * 1.0 / 3, 0.5 * s2 / 3, 0.0], rtol=1e-5)


def test_sticky_emissions_keep_the_last_closeness_of_each_colour_chosen():
    cfg = Config(**SMALL, horizon_s=20.0, emission="sticky")
    r = mjxswarm.rollout(cfg, Params(theta=3.0), mjxswarm.run_key(1, 0, 0))
    vec = np.asarray(r.final.emission_colours)
    assert np.all((vec >= 0) & (vec <= 1)) and np.any(vec > 0)


def test_a_threshold_at_zero_responds_to_nothing_only_in_the_code():
    from mjxswarm import policy
    p0 = policy.response_probability(jnp.zeros(3), jnp.array([0.0, -1.0, 5.0]), jnp.inf)
    p1 = policy.response_probability(jnp.zeros(3), jnp.array([0.0, -1.0, 5.0]), jnp.inf, True)
    np.testing.assert_array_equal(p0, [0, 0, 0])
    np.testing.assert_array_equal(p1, [1, 1, 0])


def test_specialisation_floor_can_be_switched_off():
    from mjxswarm import policy
    params = Params(spec_down=2.0, spec_up=1.0)
    th = jnp.full((1, 3), 3.5)
    done = jnp.array([[1, 0, 0]])
    np.testing.assert_allclose(policy.adapt_task(params, th, done), [[3.0, 4.5, 4.5]])
    np.testing.assert_allclose(policy.adapt_task(params, th, done, floor=False), [[1.5, 4.5, 4.5]])


def test_world_ir_table_reads_300_in_free_space():
    from mjxswarm import sensing
    from mjxswarm.config import IR_WORLD_DISTANCE, IR_WORLD_VALUE
    got = np.asarray(sensing.lut_reading(jnp.array([0.0, 0.025, 0.05, 0.5]), IR_WORLD_DISTANCE, IR_WORLD_VALUE))
    np.testing.assert_allclose(got, [3800, 2050, 300, 300], rtol=1e-5)


def test_spawn_clear_off_places_events_on_robots_too():
    robots = jnp.array([[0.0, 0.0], [0.3, -0.2], [-0.5, 0.5]])
    for clear in (True, False):
        cfg = Config(spawn_clear=clear)
        xy = np.asarray(events.spawn(cfg, jax.random.PRNGKey(5), robots, (50000,))[0])
        d = np.linalg.norm(xy[:, None, :] - np.asarray(robots)[None], axis=-1).min(axis=1)
        inside = np.mean(d < cfg.contact_distance)
        if clear:
            assert inside == 0
        else:   # the contact discs' share of the spawn square
            share = 3 * np.pi * cfg.contact_distance**2 / (2 * (cfg.arena_size / 2 - cfg.spawn_margin)) ** 2
            assert inside == pytest.approx(share, rel=0.15)


def test_world_start_poses_put_the_five_robots_where_the_world_file_does():
    cfg = Config(arena_size=2.0, horizon_s=0.64, start_poses="world")
    for run in range(3):     # every run starts there, whatever its key
        pose = np.asarray(mjxswarm.reset(cfg, Params(), mjxswarm.run_key(0, 0, run)).pose)
        np.testing.assert_allclose(pose[:, :2], [[0.6, 0.6], [0, 0], [0.6, -0.6], [-0.6, 0.6],
                                                 [-0.6, -0.6]], atol=1e-6)
    # epuck_1's rotation -1.18781 about Webots' +y: forward (-sin a, -cos a) in (x, z),
    # = (0.9276, -0.3737), i.e. (0.9276, 0.3737) here (y = -z)
    assert abs(pose[0, 2] - np.arctan2(0.3737, 0.9276)) < 1e-4
    random = np.asarray(mjxswarm.reset(cfg.replace(start_poses="random"), Params(),
                                       mjxswarm.run_key(0, 0, 0)).pose)
    assert not np.allclose(random[:, :2], pose[:, :2])
    with pytest.raises(ValueError, match="start_poses"):
        Config(n_robots=6, start_poses="world")
    with pytest.raises(ValueError, match="start_poses.*one of"):
        Config(start_poses="grid")


def test_wheel_slip_noise_perturbs_the_wheels_and_zero_slip_changes_nothing():
    cfg = Config(**SMALL, horizon_s=3.2)
    params = Params(theta=3.0)
    none = _trajectory(cfg, params)
    zero = _trajectory(cfg.replace(wheel_noise="slip"), params.replace(wheel_slip=0.0))
    np.testing.assert_array_equal(np.asarray(none.pose), np.asarray(zero.pose))   # no other draw moves
    slip = _trajectory(cfg.replace(wheel_noise="slip"), params.replace(wheel_slip=0.1))
    ratio = np.asarray(slip.wheels) / np.where(np.asarray(none.wheels) == 0, 1, np.asarray(none.wheels))
    first = ratio[0]          # the same commands at step 0, then the paths part
    assert np.all((first >= 0.9 - 1e-6) & (first <= 1.1 + 1e-6)) and np.any(np.abs(first - 1) > 1e-3)
    assert not np.allclose(np.asarray(slip.pose), np.asarray(none.pose))
    with pytest.raises(ValueError, match="wheel_noise"):
        Config(wheel_noise="gaussian")


def _spells(seq, value):
    """(start, length) of each maximal spell of `value` in a 1-D sequence."""
    out, start = [], None
    for t, v in enumerate(list(seq) + [None]):
        if v == value and start is None:
            start = t
        elif v != value and start is not None:
            out.append((start, t - start))
            start = None
    return out


def test_switch_latency_adds_the_controllers_steps_around_s3():
    """The original controller's switch runs one FSM case per step: S3 lasts
    process_steps + 1 steps, the step after it spins without a choice or an adaptation,
    and a robot that has just picked a colour is in S2 for at least that step. (Without
    the option S3 lasts process_steps: test_sim's FSM test.)"""
    params = Params(theta=2.0, steepness=np.inf, delta_theta=0.05, process_steps=20.0)
    cfg = Config(**SMALL, horizon_s=20.0, adapt_on="fsm", switch_latency=True)
    traj = _trajectory(cfg, params, run=1)
    fsm, th = np.asarray(traj.fsm), np.asarray(traj.thresholds)[:, :, 0]
    s3 = [(r, s, n) for r in range(fsm.shape[1]) for s, n in _spells(fsm[:, r], 2)
          if s > 0 and s + n < fsm.shape[0]]          # whole spells only
    assert len(s3) >= 2 and {n for _, _, n in s3} == {21}
    for r, s, n in s3:
        after = s + n                                 # the step leaving S3
        assert fsm[after, r] == S1                    # spins, chooses nothing
        # the +1 at S3 -> S1 comes in the last S3 step; the idle step moves nothing
        assert th[after, r] == th[after - 1, r]
    assert not np.any((fsm[:-1] == S1) & (fsm[1:] == 2))   # never S1 -> S3 at once


def test_steer_centre_code_steers_as_the_controllers_integer_centre():
    """The controller steers on (int)(min + max) / 2 - 26: a run centred in the image
    (pixels 25, 26: centre 25.5) turns the robot left by 10 steps/s per wheel, one
    centred on pixel 26 not at all; the exact centre does the opposite."""
    from mjxswarm import controller
    from mjxswarm.state import S2 as s2
    fsm = jnp.array([s2, s2], jnp.int32)
    target = jnp.array([25.5, 26.0], jnp.float32)
    ir = jnp.full((2, 8), 300.0, jnp.float32)              # the world table's free space
    for centre, expected in (("exact", [[300, 300], [305, 295]]),
                             ("code", [[290, 310], [300, 300]])):
        cfg = Config.reference(steer_centre=centre)
        wheels = controller.wheel_speeds(cfg, Params(), fsm, target, ir)
        np.testing.assert_allclose(np.asarray(wheels), expected, atol=1e-4)
    with pytest.raises(ValueError, match="steer_centre"):
        Config(steer_centre="round")
