"""The controller's stages (controller.decide, act, finish): the paper's FSM transitions,
threshold moves and wheel commands, on hand-built states of 3 robots."""
import math

import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import controller
from mjxswarm.state import S1, S2, S3

CONFIG = mx.Config(n_robots=3, n_events=2, horizon_s=1.0)
KEY = jax.random.PRNGKey(0)


def _state(params, **fields):
    s = mx.reset(CONFIG, params, jax.random.PRNGKey(1))
    return s._replace(**{k: jnp.asarray(v) for k, v in fields.items()})


def _px(*rows):
    return jnp.asarray(rows, jnp.float32)          # (R, C) stimuli in px


def test_a_searching_robot_takes_a_colour_above_its_threshold():
    p = mx.Params(theta=5.0, steepness=math.inf, delta_theta=0.5)
    s = _state(p)
    seen = _px([0, 9, 0], [4, 0, 0], [0, 0, 0])   # robot 0 sees green over theta; 1, 2 nothing above
    d = controller.decide(CONFIG, p, s, seen, seen, KEY)
    assert d.fsm.tolist() == [S2, S1, S1] and d.chosen.tolist() == [1, -1, -1]
    assert d.searching.tolist() == [False, True, True]
    # the robots that keep searching lower every threshold by delta_theta (not robot 0)
    np.testing.assert_allclose(np.asarray(d.thresholds), [[5, 5, 5], [4.5] * 3, [4.5] * 3])
    assert d.chosen_onehot.tolist()[0] == [False, True, False]


def test_thresholds_stop_at_the_lost_threshold():
    p = mx.Params(theta=3.2, steepness=math.inf, delta_theta=0.5, lost_threshold=3.0)
    s = _state(p)
    d = controller.decide(CONFIG, p, s, _px(*[[0, 0, 0]] * 3), _px(*[[0, 0, 0]] * 3), KEY)
    np.testing.assert_allclose(np.asarray(d.thresholds), 3.0)


def test_no_choice_before_the_search_delay():
    p = mx.Params(theta=5.0, steepness=math.inf, search_delay=19)
    seen = _px(*[[30, 0, 0]] * 3)
    s = _state(p, searched=np.array([0, 18, 19], np.int32))
    d = controller.decide(CONFIG, p, s, seen, seen, KEY)
    assert d.fsm.tolist() == [S1, S1, S2]


def test_going_to_a_task_is_lost_or_reached():
    p = mx.Params(theta=5.0, steepness=math.inf, lost_threshold=3.0, perform_threshold=48.0,
                  process_steps=120)
    s = _state(p, fsm=np.array([S2, S2, S2], np.int32), chosen=np.array([0, 0, 2], np.int32))
    camera = _px([2, 0, 0], [50, 0, 0], [0, 0, 20])
    # eq. (1) lowered robot 2's modulated stimulus, not its camera's: it keeps going
    modulated = camera.at[2, 2].set(10.0)
    d = controller.decide(CONFIG, p, s, camera, modulated, KEY)
    assert d.fsm.tolist() == [S1, S3, S2]
    assert d.chosen.tolist() == [-1, 0, 2]
    assert d.arrived.tolist() == [False, True, False]
    assert int(d.timer[1]) == 120


def test_processing_ends_after_process_steps_and_moves_thresholds():
    p = mx.Params(theta=5.0, delta_theta=0.1, theta_up=1.0)
    config = CONFIG.replace(adapt_on="fsm")
    s = _state(p, fsm=np.array([S3, S3, S1], np.int32), chosen=np.array([1, 2, -1], np.int32),
               timer=np.array([1, 5, 0], np.int32))
    decision = controller.Decision(
        fsm=s.fsm, chosen=s.chosen, chosen_onehot=s.chosen[:, None] == jnp.arange(3),
        timer=s.timer, thresholds=s.thresholds, searching=jnp.array([False, False, True]),
        arrived=jnp.zeros(3, bool))
    g = controller.finish(config, p, s, decision, jnp.zeros((3, 3), jnp.int32))
    assert g.fsm.tolist() == [S1, S3, S1] and g.chosen.tolist() == [-1, 2, -1]
    assert g.timer.tolist()[:2] == [0, 4]
    # +theta_up on every colour of the robot that finished (S3 -> S1), the others unchanged
    np.testing.assert_allclose(np.asarray(g.thresholds), [[6, 6, 6], [5, 5, 5], [5, 5, 5]])
    assert g.searched.tolist() == [0, 0, 1]
    assert g.state_steps[:, 2].tolist() == [1, 1, 0] and int(g.state_steps[2, 0]) == 1


def test_wheels_spin_in_search_and_steer_towards_the_chosen_run():
    p = mx.Params()
    decision = controller.Decision(
        fsm=jnp.array([S1, S2, S2]), chosen=jnp.array([-1, 0, 0]),
        chosen_onehot=jnp.zeros((3, 3), bool), timer=jnp.zeros(3, jnp.int32),
        thresholds=jnp.zeros((3, 3)), searching=jnp.zeros(3, bool), arrived=jnp.zeros(3, bool))
    centre = _px([25.5, 25.5, 25.5], [40, 0, 0], [10, 0, 0])     # runs right, left of centre
    free = jnp.full((3, 8), controller.IR_BIAS)                    # free space: no avoidance
    a = controller.act(CONFIG, p, decision, centre, free)
    w = np.asarray(a.wheels)
    np.testing.assert_allclose(w[0], [p.spin_speed, -p.spin_speed])
    assert w[1, 0] > w[1, 1]         # target right of centre: left wheel faster, turn right
    assert w[2, 0] < w[2, 1]
    np.testing.assert_allclose(w[1].sum(), 2 * float(p.cruise_speed))
