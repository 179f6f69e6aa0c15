"""The robots' controller: the finite-state machine of the paper (S1 search, S2 go to task,
S3 process) and its wheel commands.

Per control step, two stages of `sim.step`:
- `decide`: the threshold response to the (modulated) stimulus and the transitions it
  drives (S1 -> S2 on a choice, S2 -> S1 when the chosen stimulus is lost, S2 -> S3 on
  arrival), with the colour-blind threshold adaptation of the robots that keep searching;
- `act`: wheel speeds for the state decided (spin, chromataxis, slow forward; avoidance);
and after the events were processed, `finish`: the S3 countdown, S3 -> S1 and the
threshold moves on processed tasks.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import policy
from .config import BRAITENBERG_W, IR_LUT_VALUE, Config, Params
from .numerics import ordered_sum, take_or_zero
from .state import S1, S2, S3, SimState

# Free space reads the table's last value: subtracting it makes free space give no turn
# (Config.ir_bias's default; the reference controller subtracts 300).
IR_BIAS = IR_LUT_VALUE[-1]


def avoidance(ir: jax.Array, bias: float = IR_BIAS) -> tuple[jax.Array, jax.Array]:
    """Braitenberg terms (left, right), each (R,), in wheel steps/s from IR readings (R, 8),
    (reading - bias) times the weights, / 80."""
    w = jnp.asarray(BRAITENBERG_W, jnp.float32)
    excess = ir - bias
    # order-fixed sums over the 8 sensors: the same bits for any batch (numerics.py)
    return ordered_sum(excess * w[8:], -1) / 80.0, ordered_sum(excess * w[:8], -1) / 80.0


def wheel_speeds(config: Config, params: Params, fsm: jax.Array, target_px: jax.Array,
                 ir: jax.Array) -> jax.Array:
    """(R, 2) left, right wheel speeds (steps/s), clipped to +-max_wheel_speed.

    S1: spin on the spot; S2: chromataxis towards the chosen run's centre pixel target_px
    (R,) plus avoidance; S3: slow forward plus avoidance.
    """
    avoid_l, avoid_r = avoidance(ir, config.ir_bias)
    if config.steer_centre == "code":
        # the controller: pos = (int)(min + max) / 2 (integer division), error pos - 26
        error = jnp.floor(target_px) - config.camera_width // 2
    else:
        error = target_px - (config.camera_width - 1) / 2.0
    steer = params.steer_gain * error
    s2_l = params.cruise_speed + steer + avoid_l
    s2_r = params.cruise_speed - steer + avoid_r
    s3_l = params.process_speed + avoid_l
    s3_r = params.process_speed + avoid_r
    left = jnp.where(fsm == S1, params.spin_speed, jnp.where(fsm == S2, s2_l, s3_l))
    right = jnp.where(fsm == S1, -params.spin_speed, jnp.where(fsm == S2, s2_r, s3_r))
    m = config.max_wheel_speed
    return jnp.clip(jnp.stack([left, right], axis=-1), -m, m)



class Decision(NamedTuple):
    """What the robots decided this step (R robots, C colours)."""
    fsm: jax.Array            # (R,) state after the step's transitions (drives the wheels)
    chosen: jax.Array         # (R,) colour gone for or processed, -1 for none
    chosen_onehot: jax.Array  # (R, C) bool, chosen as one-hot (none at -1)
    timer: jax.Array          # (R,) S3 steps left (set on arrival)
    thresholds: jax.Array     # (R, C) px, after the search adaptation
    searching: jax.Array      # (R,) bool, in S1 and staying there
    arrived: jax.Array        # (R,) bool, S2 -> S3 this step


def decide(config: Config, params: Params, state: SimState, stimulus: jax.Array,
           modulated: jax.Array, key: jax.Array) -> Decision:
    """Threshold response and FSM transitions of every robot.

    stimulus (R, C) px the camera's; modulated (R, C) px after eq. (1) (the stimulus the
    thresholds answer to). A searching robot picks a colour with the response probability
    (policy.response_probability, policy.choose), but only after `search_delay`
    unsuccessful search steps since entering S1 (the controller of figs. 9/10: steps >
    STEPS_SEARCH = 18, i.e. 19); one that keeps searching lowers its thresholds by
    delta_theta. A robot going to a task loses it when its modulated stimulus falls under
    the lost threshold and arrives when its camera stimulus exceeds the perform threshold.
    Config.switch_latency spreads these over the controller's steps (see there).
    """
    in_s1, in_s2 = state.fsm == S1, state.fsm == S2
    if config.response is None:
        probability = policy.response_probability(modulated, state.thresholds,
                                                  params.steepness,
                                                  config.zero_threshold_responds)
    else:   # a user's rule (Config.response)
        probability = config.response(modulated, state.thresholds, params)
    pick = policy.choose(config, key, probability, modulated)
    start = in_s1 & (pick >= 0)
    start = start & (state.searched.astype(jnp.float32) >= params.search_delay)
    if config.switch_latency:
        # The controller's switch runs one case per step: the step that leaves S3
        # (searched = -1, set in `finish`) only spins, and a robot that has just picked
        # a colour is tested for lost and arrival from the next step on.
        idle = state.searched < 0
        start = start & ~idle
        searching = in_s1 & ~start & ~idle
    else:
        searching = in_s1 & ~start
    thresholds = policy.adapt_search(params, state.thresholds, searching)
    chosen = jnp.where(start, pick, state.chosen)
    going = in_s2 if config.switch_latency else in_s2 | start
    lost = going & (take_or_zero(modulated, chosen) < params.lost_threshold)
    arrive = going & ~lost & (take_or_zero(stimulus, chosen) > params.perform_threshold)
    fsm = jnp.where(start, S2, state.fsm)
    fsm = jnp.where(lost, S1, jnp.where(arrive, S3, fsm))
    chosen = jnp.where(lost, -1, chosen)
    s3_steps = params.process_steps.astype(jnp.int32)
    if config.switch_latency:
        s3_steps = s3_steps + 1    # `if (steps < STEPS_IDLE) steps++; else leave`: 121 steps
    timer = jnp.where(arrive, s3_steps, state.timer)
    chosen_onehot = chosen[:, None] == jnp.arange(config.n_colours)          # (R, C)
    return Decision(fsm=fsm, chosen=chosen, chosen_onehot=chosen_onehot, timer=timer,
                    thresholds=thresholds, searching=searching, arrived=arrive)


class Action(NamedTuple):
    target: jax.Array   # (R,) centre pixel steered to (the image centre without a choice)
    wheels: jax.Array   # (R, 2) left, right wheel speeds (steps/s)


def act(config: Config, params: Params, decision: Decision, centre: jax.Array,
        ir: jax.Array) -> Action:
    """Wheel commands for the decided states: centre (R, C) the centre pixel of each
    colour's largest run, ir (R, 8) the IR readings."""
    target = jnp.where(decision.chosen >= 0, take_or_zero(centre, decision.chosen),
                       (config.camera_width - 1) / 2.0)
    return Action(target=target,
                  wheels=wheel_speeds(config, params, decision.fsm, target, ir))


class Progress(NamedTuple):
    """The controller at the end of the step, after the events were processed."""
    fsm: jax.Array          # (R,) state for the next step (S3 -> S1 when processing ends)
    chosen: jax.Array       # (R,) likewise, -1 after S3
    timer: jax.Array        # (R,) S3 steps left
    thresholds: jax.Array   # (R, C) px after the moves on processed tasks
    searched: jax.Array     # (R,) unsuccessful S1 steps since entering S1
    state_steps: jax.Array  # (R, 3) steps spent in S1, S2, S3 so far


def finish(config: Config, params: Params, state: SimState, decision: Decision,
           processed: jax.Array) -> Progress:
    """S3 countdown and S3 -> S1, threshold adaptation and specialisation on tasks.

    processed (R, C) the events credited to each robot this step. Config.adapt_on =
    "credit" moves thresholds on those credits; "fsm" (the reference controller) by +1 on
    S3 -> S1 and by specialisation on S2 -> S3. The S1 steps are counted from the step
    after entering S1 (the reference controller's `steps`)."""
    fsm = decision.fsm
    state_steps = state.state_steps + (fsm[:, None] == jnp.arange(3)).astype(jnp.int32)
    timer = jnp.where(fsm == S3, decision.timer - 1, decision.timer)
    finished = (fsm == S3) & (timer <= 0)
    chosen_1h = decision.chosen_onehot
    if config.adapt_on == "fsm":
        performed = (finished[:, None] & chosen_1h).astype(jnp.int32)
        reached = (decision.arrived[:, None] & chosen_1h).astype(jnp.int32)
        thresholds = policy.adapt_task(params, decision.thresholds, performed, reached,
                                       config.spec_floor)
    else:
        thresholds = policy.adapt_task(params, decision.thresholds, processed,
                                       floor=config.spec_floor)
    next_fsm = jnp.where(finished, S1, fsm)
    next_chosen = jnp.where(finished, -1, decision.chosen)
    searched = jnp.where((next_fsm == S1) & decision.searching, state.searched + 1, 0)
    if config.switch_latency:
        searched = jnp.where(finished, -1, searched)   # the next step only spins (`decide`)
    return Progress(fsm=next_fsm, chosen=next_chosen, timer=timer, thresholds=thresholds,
                    searched=searched, state_steps=state_steps)
