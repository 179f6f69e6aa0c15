"""Reset, step and whole runs; `simulate` batches settings x runs in one compiled call."""
from __future__ import annotations

import functools
import math
import os
from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from . import comms, controller, events, execution, metrics, neighbours, numerics, presets, prng, sensing
from .budget import memory_budget, per_arena_bytes
from .config import PARAM_NAMES, Config, Params
from .execution import Plan, plan_for
from .physics import backend, kinematics
from .state import S1, SimState


def _world_poses() -> np.ndarray:
    """The five e-pucks of the original's world file (webots/worlds/project_threshold.wbt):
    Webots translation (x, z) and rotation alpha about +y, forward (-sin alpha, -cos alpha);
    here (x, -z) with the heading atan2(cos alpha, -sin alpha). (5, 3) float32."""
    webots = [(0.6, -0.6, -1.18781), (0.0, 0.0, 25.6404), (0.6, 0.6, 22.5369),
              (-0.6, -0.6, 7.28915), (-0.6, 0.6, 2.39491)]
    return np.array([(x, -z, math.atan2(math.cos(a), -math.sin(a))) for x, z, a in webots],
                    np.float32)


WORLD_POSES = _world_poses()


def reset(config: Config, params: Params, key: jax.Array) -> SimState:
    """Initial state of one arena: robots on distinct cells of a spawn grid (jittered,
    random headings, so they never overlap), events uniform, everyone in S1."""
    k_cells, k_jitter, k_heading, k_events, k_run = jax.random.split(key, 5)
    g = config.spawn_grid
    cell = config.arena_size / g
    cells = jax.random.permutation(k_cells, g * g)[: config.n_robots]
    corner = jnp.stack([cells % g, cells // g], axis=-1) * cell - config.arena_size / 2
    margin = config.robot_radius
    xy = corner + margin + jax.random.uniform(k_jitter, (config.n_robots, 2)) * (cell - 2 * margin)
    heading = jax.random.uniform(k_heading, (config.n_robots,), minval=-jnp.pi, maxval=jnp.pi)
    pose = jnp.concatenate([xy, heading[:, None]], axis=-1).astype(jnp.float32)
    if config.start_poses == "world":   # the original's supervisor puts them back every run
        pose = jnp.asarray(WORLD_POSES)
        xy = pose[:, :2]
    ev_xy, ev_colour = events.spawn(config, k_events, xy, (config.n_events,),
                                   params.spawn_side_share)
    r, c = config.n_robots, config.n_colours
    return SimState(
        pose=pose,
        fsm=jnp.full((r,), S1, jnp.int32),
        chosen=jnp.full((r,), -1, jnp.int32),
        timer=jnp.zeros((r,), jnp.int32),
        searched=jnp.zeros((r,), jnp.int32),
        # kept only where a choice needs them (zero-size otherwise: no memory traffic)
        stimulus=jnp.zeros((r, c if config.camera_period > 1 else 0), jnp.float32),
        centre=jnp.full((r, c if config.camera_period > 1 else 0), (config.camera_width - 1) / 2.0,
                        jnp.float32),
        thresholds=jnp.broadcast_to(jnp.asarray(params.theta, jnp.float32), (r, c)),
        emission=jnp.zeros((r,), jnp.float32),
        emission_colours=jnp.zeros((r, c if config.emission == "sticky" else 0), jnp.float32),
        events_xy=ev_xy,
        events_colour=ev_colour,
        events_work=jnp.ones((config.n_events,), jnp.float32),
        tasks=jnp.zeros((r, c), jnp.int32),
        distance=jnp.zeros((r,), jnp.float32),
        state_steps=jnp.zeros((r, 3), jnp.int32),
        completed=jnp.zeros((), jnp.int32),
        t=jnp.zeros((), jnp.int32),
        key=k_run,
        wheel_speed=jnp.zeros((r if math.isfinite(config.wheel_acceleration) else 0, 2),
                              jnp.float32),
        physics=backend(config).init(config, pose),
        # counted only on the grid path (no array at all on the all-pairs one)
        overflow=jnp.zeros((), jnp.int32) if execution.current().neighbours == "grid" else None,
    )


class StepInfo(NamedTuple):
    """What one step saw and did, for trajectories (R robots, C colours)."""
    pose: jax.Array          # (R, 3) after the step
    fsm: jax.Array           # (R,) state that drove the step
    chosen: jax.Array        # (R,)
    stimulus: jax.Array      # (R, C) camera stimuli (px)
    stimulus_mod: jax.Array  # (R, C) after eq. (1) (px)
    thresholds: jax.Array    # (R, C) after the step
    wheels: jax.Array        # (R, 2) steps/s
    events_xy: jax.Array     # (M, 2) before the step's respawns
    events_colour: jax.Array # (M,)
    completed: jax.Array     # () events processed this step


class Perception(NamedTuple):
    """What the robots sense at the start of a step (R robots, C colours)."""
    stimulus: jax.Array    # (R, C) px, each colour's largest run in the camera row
    centre: jax.Array      # (R, C) centre pixel of that run (image centre when absent)
    ir: jax.Array          # (R, 8) IR readings
    reception: jax.Array   # (R, C) in [0, 1], neighbours' emissions heard
    modulated: jax.Array   # (R, C) px, the modulated stimulus of eq. (1)
    dropped: Any = None    # () int32 grid camera: objects in view beyond its candidates


def sense(config: Config, params: Params, state: SimState,
          near: neighbours.Neighbours | None = None) -> Perception:
    """Camera stimuli (a new image every camera_period steps, else the last one), IR,
    reception of the emissions of the last step, and eq. (1). near: the step's
    neighbour tables (Plan.neighbours = "grid"), None for all pairs."""
    stimulus, centre, dropped = _stimuli(config, state, near)
    if config.camera_period > 1:
        fresh = (state.t % config.camera_period) == 0
        stimulus = jnp.where(fresh, stimulus, state.stimulus)
        centre = jnp.where(fresh, centre, state.centre)
    if near is None:
        ir = sensing.ir_readings(config, state.pose)
        reception = comms.hear(config, params, state)
    else:
        ir = neighbours.ir_readings(config, state.pose, near.robots)
        reception = neighbours.hear(config, params, state, near.radio)
    if config.ir_noise > 0:   # the run's stream folded with 2: no other draw moves
        ir = ir * (1.0 + config.ir_noise * jax.random.uniform(
            jax.random.fold_in(prng.key(state.key), 2), ir.shape, minval=-1.0, maxval=1.0))
    if config.modulation is None:
        modulated = comms.modulate(config, params, stimulus, reception)
    else:   # a user's rule (Config.modulation)
        modulated = config.modulation(stimulus, reception, params)
    return Perception(stimulus=stimulus, centre=centre, ir=ir, reception=reception,
                      modulated=modulated, dropped=dropped)


def _stimuli(config: Config, state: SimState, near) -> tuple:
    """(stimulus, centre, dropped): the grid camera where the neighbour tables hold
    camera candidates (a finite Config.camera_range), else the exact camera (dropped
    None on the all-pairs path, 0 on the grid path)."""
    if near is None or near.cam_events is None or config.camera != "occlusion":
        size, centre = sensing.all_stimuli(config, state.pose, state.events_xy,
                                           state.events_colour)
        return size, centre, None if near is None else jnp.zeros((), jnp.int32)
    masks, dropped = neighbours.camera_masks(config, near.layout, state.pose, state.events_xy,
                                             state.events_colour, near.cam_events,
                                             near.cam_robots)
    return (*sensing.mask_stimuli(masks, config.camera_width), jnp.sum(dropped))


class Motion(NamedTuple):
    physics: Any          # the backend's state after the step
    pose: jax.Array       # (R, 3) after the step
    moved: jax.Array      # (R,) m, straight-line distance of the step


def move(config: Config, state: SimState, wheels: jax.Array,
         near: neighbours.Neighbours | None = None) -> Motion:
    """One control step of physics from the wheel speeds (R, 2) steps/s (near: the
    step's neighbour tables, for the planar contacts; None for all pairs)."""
    tuning = execution.current().mjx
    if config.backend == "mjx" and tuning is not None:   # the plan's solver settings
        physics, pose = backend(config).step(config, state.physics, wheels, tuning)
    elif config.backend == "planar" and near is not None:
        physics, pose = backend(config).step(config, state.physics, wheels,
                                             candidates=near.robots)
    else:
        physics, pose = backend(config).step(config, state.physics, wheels)
    step_x, step_y = pose[:, 0] - state.pose[:, 0], pose[:, 1] - state.pose[:, 1]
    moved = jnp.sqrt(step_x * step_x + step_y * step_y)                      # (R,) m
    return Motion(physics=physics, pose=pose, moved=moved)


def step(config: Config, params: Params, state: SimState) -> tuple[SimState, StepInfo]:
    """One 64 ms control step, the paper's control loop:
    sense -> decide -> act -> physics -> events -> finish and emit.
    Returns (new state, StepInfo)."""
    # prng.key: the same draws, with the hash written out where the plan says (CPUs)
    key, k_choice, k_events = jax.random.split(prng.key(state.key), 3)
    key = prng.raw(key)
    plan = execution.current()
    near = None
    if plan.neighbours == "grid":
        with jax.named_scope("neighbours"):
            near = neighbours.find(config, neighbours.layout(config, plan), state.pose,
                                   state.events_xy)
    with jax.named_scope("sense"):
        seen = sense(config, params, state, near)
        # computed once on CPUs (Plan.materialise): each consumer would redo the run
        # finder and eq. (1). (Not the IR readings: materialising them moves where XLA
        # contracts a multiply-add, which changes last bits of the reference model.)
        modulated, centre = numerics.materialise(seen.modulated, seen.centre)
        seen = seen._replace(modulated=modulated, centre=centre)
    with jax.named_scope("decide"):
        decision = controller.decide(config, params, state, seen.stimulus, seen.modulated,
                                     k_choice)
    with jax.named_scope("act"):
        action = controller.act(config, params, decision, seen.centre, seen.ir)
    with jax.named_scope("physics"):
        # the colour-choice key folded with 1: no other draw moves when slip is switched on
        ground, wheel_speed = kinematics.drive(config, params, action.wheels, state.wheel_speed,
                                               jax.random.fold_in(k_choice, 1))
        motion = move(config, state, ground, near)
        # computed once on CPUs (Plan.materialise): else the events' tests redo the arc and
        # the contact passes for each of their (event, candidate, robot) entries
        motion = motion._replace(pose=numerics.materialise(motion.pose))
        wheels = ground if ground.ndim == 2 else ground[-1]   # StepInfo: the last update's
    with jax.named_scope("events"):
        ev = events.process(config, params, k_events, motion.pose[:, :2], state.events_xy,
                            state.events_colour, state.events_work, near=near)
    with jax.named_scope("finish"):
        progress = controller.finish(config, params, state, decision, ev.processed)
    with jax.named_scope("emit"):
        sent = comms.emit(config, progress.fsm, progress.chosen, decision.chosen_onehot,
                          seen.stimulus, state.emission_colours)
    kept = config.camera_period > 1   # the last image, for the steps without a new one
    new = SimState(
        pose=motion.pose, fsm=progress.fsm, chosen=progress.chosen, timer=progress.timer,
        searched=progress.searched,
        stimulus=seen.stimulus if kept else state.stimulus,
        centre=seen.centre if kept else state.centre, thresholds=progress.thresholds,
        emission=sent.emission, emission_colours=sent.emission_colours,
        events_xy=ev.events_xy, events_colour=ev.events_colour, events_work=ev.events_work,
        tasks=state.tasks + ev.processed, distance=state.distance + motion.moved,
        state_steps=progress.state_steps, completed=state.completed + ev.completed,
        t=state.t + 1, key=key, wheel_speed=wheel_speed, physics=motion.physics,
        overflow=state.overflow)
    if near is not None:   # every dropped neighbour entry counted (neighbours.py)
        new = new._replace(overflow=state.overflow + near.overflow
                           + seen.dropped
                           + neighbours.respawn_overflow(near.layout, ev.completed)
                           + neighbours.comm_overflow(params, near.layout, config.n_robots))
    info = StepInfo(pose=motion.pose, fsm=decision.fsm, chosen=decision.chosen,
                    stimulus=seen.stimulus, stimulus_mod=seen.modulated,
                    thresholds=progress.thresholds, wheels=wheels,
                    events_xy=state.events_xy, events_colour=state.events_colour,
                    completed=ev.completed)
    return new, info


def final_state(config: Config, params: Params, key: jax.Array,
                unroll: int | None = None) -> SimState:
    """Run one episode of config.n_steps steps, keeping only the final state. `unroll`
    steps per iteration of the loop (default: the execution plan's): a speed setting
    only, the steps are the same."""
    return run_from(config, params, reset(config, params, key), unroll)


def run_from(config: Config, params: Params, state: SimState,
             unroll: int | None = None, length: int | None = None) -> SimState:
    """`length` steps (default config.n_steps) from `state`; the final state."""
    unroll = execution.current().unroll if unroll is None else unroll
    length = config.n_steps if length is None else length

    def body(state, _):
        return step(config, params, state)[0], None
    state, _ = jax.lax.scan(body, state, None, length=length, unroll=unroll)
    return state


# What the robots' controllers keep from one run to the next when runs are chained
# (Config.chain_runs): the original's supervisor teleported the robots and renewed the
# events and counters, but never restarted the controllers.
CONTROLLER_FIELDS = ("fsm", "chosen", "timer", "searched", "stimulus", "centre", "thresholds",
                     "emission", "emission_colours",
                     # nor the wheels: the supervisor moves the robots without resetting physics
                     "wheel_speed")


def carry_controllers(fresh: SimState, previous: SimState) -> SimState:
    """`fresh` (a reset arena) with the controller state of `previous`."""
    return fresh._replace(**{f: getattr(previous, f) for f in CONTROLLER_FIELDS})


class _jit_with_options:
    """`jax.jit(fun, static_argnums=static)` compiled with the XLA compiler `options`
    ((name, value) pairs) when called at the top level. Called inside another trace (a
    user's `jit`, `vmap` or `scan`), the plain jit: JAX takes compiler options at the top
    level only, so the outer program's own options apply. `.lower(...)` lowers the
    top-level form; other attributes are the jit's."""

    def __init__(self, fun: Callable, static: tuple = (), options: tuple = ()) -> None:
        self._plain = jax.jit(fun, static_argnums=static)
        self._top = jax.jit(fun, static_argnums=static, compiler_options=dict(options)) \
            if options else self._plain

    def __call__(self, *args: Any) -> Any:
        if self._top is self._plain:     # no options (GPU plans): nothing to choose
            return self._top(*args)
        inside = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(args))
        return (self._plain if inside else self._top)(*args)

    def lower(self, *args: Any) -> Any:
        return self._top.lower(*args)

    def _cache_size(self) -> int:
        # the top-level programs (jits of one function and the same options share a cache)
        return self._top._cache_size()

    def __getattr__(self, name: str) -> Any:
        if name in ("_top", "_plain"):    # not yet set (a half-built or copied object)
            raise AttributeError(name)
        return getattr(self._top, name)


class planned_jit:
    """`jax.jit` of fun(config, plan, *args) with the leading `static` arguments static
    (config and plan first), each program compiled with its plan's XLA options
    (`Plan.xla_options`, which change how XLA builds the program, not what is traced):
    one `_jit_with_options` per set of options. Called, or `.lower(...)`, as the jit
    would be."""

    def __init__(self, fun: Callable, static: int = 2) -> None:
        self._fun, self._static, self._jits = fun, tuple(range(static)), {}
        functools.update_wrapper(self, fun)

    def _jit(self, plan: Plan) -> _jit_with_options:
        if not isinstance(plan, Plan):
            raise TypeError(f"plan must be mjxswarm.Plan, got {type(plan).__name__}")
        jitted = self._jits.get(plan.xla_options)
        if jitted is None:
            jitted = self._jits[plan.xla_options] = _jit_with_options(
                self._fun, self._static, plan.xla_options)
        return jitted

    def __call__(self, config: Config, plan: Plan, *args: Any) -> Any:
        return self._jit(plan)(config, plan, *args)

    def lower(self, config: Config, plan: Plan, *args: Any) -> Any:
        return self._jit(plan).lower(config, plan, *args)

    def _cache_size(self) -> int:
        return sum(j._cache_size() for j in self._jits.values())


@planned_jit
def _evaluate_chained(config, plan, params, keys):
    """Metrics of K chained runs of each of S settings: params (S,), keys (S, K, 2);
    run k starts with the controllers as run k - 1 ended. Returns (S, K) arrays."""
    with execution.active(plan):
        return _chained(config, params, keys)


def _chained(config, params, keys):
    def one_setting(p, ks):
        first = final_state(config, p, ks[0])

        def body(previous, k):
            final = run_from(config, p, carry_controllers(reset(config, p, k), previous))
            return final, metrics.run_metrics(config, final)
        _, rest = jax.lax.scan(body, first, ks[1:])
        head = metrics.run_metrics(config, first)
        return {m: jnp.concatenate([head[m][None], rest[m]]) for m in head}
    return jax.vmap(one_setting)(params, keys)


# Chained runs one run at a time (a compiled call per run of every setting), so a caller
# can report progress between runs; the same results as `_evaluate_chained`.
@planned_jit
def _chained_first(config, plan, params, keys):
    with execution.active(plan):
        final = jax.vmap(lambda p, k: final_state(config, p, k))(params, keys)
        return final, jax.vmap(lambda st: metrics.run_metrics(config, st))(final)


@planned_jit
def _chained_next(config, plan, params, keys, previous):
    with execution.active(plan):
        final = jax.vmap(lambda p, k, prev: run_from(
            config, p, carry_controllers(reset(config, p, k), prev)))(params, keys, previous)
        return final, jax.vmap(lambda st: metrics.run_metrics(config, st))(final)


def _chained_run_by_run(config, plan, params, keys, on_run=None) -> dict:
    """`_evaluate_chained` through one call per run: params (S,), keys (S, K, 2);
    on_run(k) after run k of every setting."""
    state, first = _chained_first(config, plan, params, keys[:, 0])
    out = [first]
    if on_run is not None:
        on_run(0)
    for k in range(1, keys.shape[1]):
        state, m = _chained_next(config, plan, params, keys[:, k], state)
        out.append(m)
        if on_run is not None:
            on_run(k)
    return {name: jnp.stack([o[name] for o in out], axis=1) for name in first}


@planned_jit
def _rollout(config, plan, params, key):
    # the metrics in the same program: computed outside it, each of their operations
    # would be a program of its own (about 50 compiles for a cold process)
    with execution.active(plan):
        initial, final, traj = _trajectory(config, params, key)
        return initial, final, traj, metrics.run_metrics(config, final)


def _trajectory(config, params, key):
    def body(state, _):
        return step(config, params, state)
    state0 = reset(config, params, key)
    state, infos = jax.lax.scan(body, state0, None, length=config.n_steps)
    return state0, state, infos


class Rollout(NamedTuple):
    initial: SimState
    final: SimState
    trajectory: StepInfo      # every field with a leading (T,) step axis
    metrics: dict


def rollout(config: Config, params: Params, key: jax.Array, plan: Plan | None = None) -> Rollout:
    """One run with its full trajectory (poses, FSM states, stimuli, thresholds, events
    per step). params must be a single setting; key a PRNG key (e.g. `run_key(0, 0, 0)`).
    plan: the execution plan (default `plan_for(config, 1)`)."""
    if not isinstance(params, Params):
        raise TypeError(f"params must be mjxswarm.Params, got {type(params).__name__}")
    if params.batch_size is not None:
        raise ValueError(f"rollout takes one setting; got a batch of {params.batch_size}: "
                         "index it, e.g. params[0]")
    r, m, c = config.n_robots, config.n_events, config.n_colours
    per_step = 4 * (r * (3 + 1 + 1 + 3 * c + 2) + m * 3 + 1)      # StepInfo, float32/int32
    need, limit = config.n_steps * per_step, host_memory_limit()
    if need > limit:
        raise ValueError(
            f"rollout: a trajectory of {config.n_steps} steps needs about {need / 2**30:.1f} "
            f"GiB; the limit is {limit / 2**30:.1f} GiB (half this machine's memory): shorten "
            f"horizon_s to at most {limit // per_step * config.dt:.6g} s, or use simulate "
            "(final states only)")
    plan = plan_for(config, 1) if plan is None else plan
    initial, final, traj, run_metrics = _rollout(config, plan, params, key)
    m = {k: np.asarray(v).item() for k, v in
         metrics.columns(config, jax.device_get(run_metrics)).items()}
    return Rollout(initial, final, traj, m)


@functools.partial(jax.jit, static_argnums=0)
def _run_keys(seed: int, settings: jax.Array, runs: jax.Array) -> jax.Array:
    """`run_key(seed, settings[i], runs[i])` for every i, in one compiled program
    (settings, runs: uint32 arrays of one shape S; returns S + (2,)). Called eagerly, each
    operation of the vmapped run_key would be compiled as a program of its own."""
    return jnp.vectorize(lambda si, ri: run_key(seed, si, ri), signature="(),()->(k)")(
        settings, runs)


# Run keys fold 32-bit words: seeds, setting ids and run numbers are in 0 .. 2**32 - 1
# (beyond, they would wrap: seed 2**32 would be seed 0).
MAX_ID = 2**32 - 1


def check_id(name: str, value: Any, lo: int = 0, hi: int = MAX_ID) -> int:
    """value as a Python int in lo..hi, else ValueError naming it (bools and floats refused)."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r} is not allowed: an integer {lo}..{hi} "
                         f"(got {type(value).__name__})")
    if not lo <= value <= hi:
        raise ValueError(f"{name}={value!r} is out of range: allowed {lo}..{hi} (run keys use "
                         "32-bit words, so larger values would wrap onto smaller ones)")
    return int(value)


def _check_ids(name: str, values) -> np.ndarray:
    a = np.asarray(values)
    if a.dtype.kind not in "iu" and not (a.size == 0 and a.dtype.kind == "f"):
        raise ValueError(f"{name} has dtype {a.dtype}: allowed integers 0..{MAX_ID}")
    if a.size and (a.min() < 0 or a.max() > MAX_ID):
        bad = a[(a < 0) | (a > MAX_ID)].flat[0]
        raise ValueError(f"{name} holds {int(bad)}: allowed 0..{MAX_ID} (run keys use "
                         "32-bit words)")
    return a.astype(np.int64)


def host_memory_limit() -> int:
    """Bytes of host memory one table of runs may take: half this machine's memory."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 8 * 2**30


def check_rows(config: Config, n: int, what: str = "simulate") -> None:
    """Refuse, before any work, a table of n runs that the host cannot hold: about
    3 copies of (ids, every Params field, every metric) per run."""
    row = 3 * (48 + 4 * len(PARAM_NAMES) + 8 * len(metrics.metric_names(config)))
    need, limit = n * row, host_memory_limit()
    if need > limit:
        raise ValueError(
            f"{what}: {n} runs need about {need / 2**30:.1f} GiB of host memory for their "
            f"table; the limit is {limit / 2**30:.1f} GiB (half this machine's memory): run "
            f"at most {limit // row} per call (a sweep writes them in chunks)")


def run_key(seed: int, setting: int, run: int) -> jax.Array:
    """The key of run `run` of setting `setting`: depends on (seed, setting, run) only.
    seed: 0 .. 2**32 - 1 (checked where it is a Python or numpy integer)."""
    if isinstance(seed, (int, np.integer, bool, float)):
        check_id("seed", seed)
    base = jax.random.PRNGKey(seed)
    return jax.random.fold_in(jax.random.fold_in(base, setting), run)


def _metrics_of(config: Config, params: Params, keys: jax.Array) -> dict:
    """Metrics (B,) of a batch of runs, params (B,), keys (B, 2), under the active plan."""
    def one(p, k):
        return metrics.run_metrics(config, final_state(config, p, k))
    return jax.vmap(one)(params, keys)


def _planned_metrics(config, plan, params, keys):
    with execution.active(plan):
        return _metrics_of(config, params, keys)


_evaluate_planned = planned_jit(_planned_metrics)


def _on_devices(fun: Callable, n_dev: int) -> Callable:
    """fun (batched arguments -> batched outputs, every leaf with the batch axis first) run
    on n_dev local devices as n_dev programs, each over its own shard of the batch
    (`shard_map`), instead of one program that XLA's SPMD partitioner splits: the runs
    are independent, and the partitioner gathers the whole batch onto every device around
    an op it cannot split (MJX's collision `top_k` at 50 robots): a collective inside the
    episode loop, where every device waits for the others and computes the op for the
    whole batch. fun itself for n_dev 1."""
    if n_dev <= 1:
        return fun
    spec = jax.sharding.PartitionSpec("batch")
    return jax.shard_map(fun, mesh=_batch_sharding(n_dev).mesh, in_specs=spec,
                         out_specs=spec, check_vma=False)


@functools.partial(planned_jit, static=3)
def _evaluate_sharded(config, plan, n_dev, params, keys):
    """`_evaluate_planned` over n_dev devices (`_on_devices`)."""
    return _on_devices(functools.partial(_planned_metrics, config, plan), n_dev)(params, keys)


# The same episodes cut into segments of the episode loop, one compiled call each, so a
# caller can report progress inside a long call: reset, then each segment's steps, then
# the metrics of the final state.
# n_dev (static): the devices the batch is placed on (`_on_devices`).
@functools.partial(planned_jit, static=3)
def _reset_planned(config, plan, n_dev, params, keys):
    def f(params, keys):
        with execution.active(plan):
            return jax.vmap(lambda p, k: reset(config, p, k))(params, keys)
    return _on_devices(f, n_dev)(params, keys)


@functools.partial(planned_jit, static=4)
def _advance_planned(config, plan, length, n_dev, params, state):
    def f(params, state):
        with execution.active(plan):
            return jax.vmap(lambda p, st: run_from(config, p, st, length=length))(params, state)
    return _on_devices(f, n_dev)(params, state)


@functools.partial(planned_jit, static=3)
def _final_metrics_planned(config, plan, n_dev, state):
    def f(state):
        with execution.active(plan):
            return jax.vmap(lambda st: metrics.run_metrics(config, st))(state)
    return _on_devices(f, n_dev)(state)


def _segmented_metrics(config, plan, params, keys, lengths, on_segment=None, n_dev=1):
    """`_evaluate_planned`'s metrics through one call per segment of `lengths` steps;
    on_segment(steps done, steps in all) after each; n_dev: the devices the batch is
    placed on (`_place`), which the state between segments keeps."""
    state = _state_placed(_reset_planned(config, plan, n_dev, params, keys), n_dev)
    done = 0
    for length in lengths:
        state = _state_placed(_advance_planned(config, plan, length, n_dev, params, state),
                              n_dev)
        done += length
        if on_segment is not None:
            jax.block_until_ready(state.pose)
            on_segment(done, config.n_steps)
    return _final_metrics_planned(config, plan, n_dev, state)


def _batch_sharding(n_devices: int):
    # local devices: under jax.distributed, jax.devices() also lists other hosts' devices,
    # which this process cannot address
    mesh = jax.sharding.Mesh(np.array(jax.local_devices()[:n_devices]), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


def _state_placed(state, n_dev: int, abstract: bool = False):
    """The batched state (or its shapes, `abstract`) with its batch axis over n_dev
    devices as `_place` lays out params and keys. A call's outputs come with the sharding
    XLA chose, which the jit cache tells apart from `_batch_sharding`'s: without this each
    segment's program would be compiled again at its first and second call."""
    if n_dev <= 1:
        return state
    sharding = _batch_sharding(n_dev)
    if abstract:
        return jax.tree_util.tree_map(
            lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=sharding), state)
    return jax.device_put(state, sharding)


def device_limit(config: Config | None = None) -> int:
    """The most local devices one call of `config` may split its batch over: all of
    them, except for the MJX backend on CPU devices, which gets one. MJX's Newton solver
    calls jaxlib's batched LAPACK kernels (Cholesky, triangular solves), which hand their
    batch to the CPU client's intra-op thread pool and wait for it from inside that pool:
    with several host devices running at once, every worker can end up waiting and the
    call never returns (seen at 50 robots on 2 host devices, and for a bare batched
    `jnp.linalg.cholesky` of 30 x 30 matrices at 256 per device; docs/mjx.md)."""
    local = jax.local_device_count()
    if config is not None and config.backend == "mjx" and \
            jax.local_devices()[0].platform == "cpu":
        return 1
    return local


def _n_devices(devices: int | None, config: Config | None = None) -> int:
    """The devices a call splits its batch over: `devices`, checked, or by default all
    that `device_limit(config)` allows."""
    local, limit = jax.local_device_count(), device_limit(config)
    if devices is None:
        return limit
    if not isinstance(devices, (int, np.integer)) or isinstance(devices, bool) \
            or not 1 <= devices <= local:
        raise ValueError(f"devices={devices!r} is out of range: allowed 1..{local} "
                         "(this process's local devices)")
    if devices > limit:
        raise ValueError(f"devices={devices!r} is not allowed for Config(backend="
                         f"{config.backend!r}) on CPU devices: allowed 1 (jaxlib's batched "
                         "LAPACK kernels, which MJX's solver uses, can deadlock when several "
                         "host devices run at once; see sim.device_limit)")
    return int(devices)


def _place(params: Params, keys, n_dev: int):
    """Pad the batch to a multiple of n_dev (repeating the last entry) and shard it."""
    b = params.batch_size
    pad = (-b) % n_dev
    if pad:
        params = jax.tree_util.tree_map(lambda a: np.concatenate([a, np.repeat(a[-1:], pad, 0)]), params)
        keys = jnp.concatenate([keys, jnp.repeat(keys[-1:], pad, 0)])
    if n_dev > 1:
        sharding = _batch_sharding(n_dev)
        params = jax.device_put(params, sharding)
        keys = jax.device_put(keys, sharding)
    return params, keys


def evaluate(config: Config, params: Params, keys: jax.Array, devices: int | None = None,
             plan: Plan | None = None, *, segments: int = 1,
             on_segment: Callable[[int, int], Any] | None = None) -> dict:
    """Metrics of a flat batch: params with leading axis B, keys (B,) (or (B, 2) raw).

    The batch is split over `devices` (default: all local devices) along its axis, padded
    to a multiple of the device count; each run's result depends only on its own params
    and key. plan: the execution plan (default `plan_for` this batch and these devices).
    segments: cut the episode loop into about this many compiled calls
    (`execution.segment_lengths`), calling on_segment(steps done, steps per episode)
    after each, to show progress inside a long call; the results are the same.
    Returns numpy arrays (B,); `evaluate_fn` gives a jittable form returning JAX arrays.
    """
    b = params.batch_size
    if b is None:
        raise ValueError("evaluate needs a batched Params (leading axis B)")
    keys = jnp.asarray(keys)
    if keys.shape[0] != b:
        raise ValueError(f"keys has {keys.shape[0]} entries for {b} settings")
    n_dev = _n_devices(devices, config)
    params, keys = _place(params, keys, n_dev)
    plan = plan_for(config, keys.shape[0], n_dev) if plan is None else plan
    lengths = execution.segment_lengths(config.n_steps, segments)
    if len(lengths) == 1:
        out = _evaluate_planned(config, plan, params, keys) if n_dev == 1 else \
            _evaluate_sharded(config, plan, n_dev, params, keys)
    else:
        out = _segmented_metrics(config, plan, params, keys, lengths, on_segment, n_dev)
    return metrics.columns(config, {k: np.asarray(v)[:b] for k, v in out.items()})


def evaluate_fn(config: Config, plan: Plan | None = None, *, batch: int = 1,
                devices: int = 1) -> Callable[[Params, jax.Array], dict]:
    """A jitted function (params (B,), keys (B, 2)) -> {metric: JAX array (B,)}, the
    metrics of B runs, usable inside a user's `jit`, `vmap` or `scan` (e.g. an objective
    built from the metrics). The per-robot counts come as two arrays, "robot_tasks"
    (B, R) and "robot_tasks_by_colour" (B, R, C), not as the table's robot_tasks_<i>
    columns (so the program does not grow with the robot count): `metrics.columns(config,
    out)` gives those columns, as `evaluate` returns them. plan: the execution plan
    (default `plan_for(config, batch, devices)`, resolved now, not inside the trace: pass
    the per-call batch for the fastest form on GPUs). Same results as `evaluate` for the
    same params and keys. Called at the top level (or `.lower(...)`) it compiles with the
    plan's XLA options (`Plan.xla_options`); inside a user's `jit` the outer program's
    options apply (pass `compiler_options=dict(plan.xla_options)` to that `jit` for the
    same build). devices > 1: B (a multiple of devices) is split over that many local
    devices, each running its own shard's program (`shard_map`), as `evaluate` does."""
    if not isinstance(config, Config):
        raise TypeError(f"config must be mjxswarm.Config, got {type(config).__name__}")
    devices = _n_devices(devices, config)
    if devices > 1 and (not isinstance(batch, (int, np.integer)) or batch % devices):
        raise ValueError(f"batch={batch!r} is not allowed with devices={devices}: the per-call "
                         f"batch, a multiple of {devices} (each device runs an equal shard; "
                         "`evaluate` pads a batch to one)")
    plan = plan_for(config, batch, devices) if plan is None else plan
    return _jit_with_options(_on_devices(functools.partial(_planned_metrics, config, plan),
                                         devices), options=plan.xla_options)


def rollouts(config: Config, params: Params, keys: jax.Array,
             plan: Plan | None = None) -> Rollout:
    """Full trajectories of B runs: params (B,), keys (B, 2). A `Rollout` whose every
    field has a leading (B,) axis (trajectory: (B, T, ...)); metrics JAX arrays (B,).
    Jittable (config and plan static). Memory: B x config.n_steps steps of StepInfo."""
    if not isinstance(params, Params):
        raise TypeError(f"params must be mjxswarm.Params, got {type(params).__name__}")
    b = params.batch_size
    if b is None:
        raise ValueError("rollouts needs a batched Params (leading axis B); for one run use "
                         "rollout")
    if keys.shape[0] != b:
        raise ValueError(f"keys has {keys.shape[0]} entries for {b} settings")
    plan = plan_for(config, b) if plan is None else plan
    with execution.active(plan):
        initial, final, traj = jax.vmap(lambda p, k: _trajectory(config, p, k))(params, keys)
        m = metrics.columns(config, metrics.run_metrics(config, final))
    return Rollout(initial, final, traj, m)


def compile_evaluate(config: Config, batch: int, devices: int | None = None,
                     plan: Plan | None = None, *, segments: int = 1) -> Any:
    """Compile `evaluate` for batches of `batch` runs (and `segments`, as there) ahead
    of the first call (the jit cache is shared, so the next `evaluate` of that size does
    not compile again). Returns the compiled executable's `memory_analysis()` (per
    device, of the episode loop's program; None where the backend does not report it).
    Lets a caller time compilation apart from running."""
    if not isinstance(batch, (int, np.integer)) or batch < 1:
        raise ValueError(f"batch={batch!r} is out of range: allowed an integer >= 1")
    params = Params.stack([Params()] * int(batch))
    keys = _run_keys(0, np.zeros(batch, np.uint32), np.arange(batch, dtype=np.uint32))
    n_dev = _n_devices(devices, config)
    params, keys = _place(params, keys, n_dev)
    plan = plan_for(config, keys.shape[0], n_dev) if plan is None else plan
    lengths = execution.segment_lengths(config.n_steps, segments)
    if len(lengths) == 1:
        compiled = (_evaluate_planned.lower(config, plan, params, keys) if n_dev == 1 else
                    _evaluate_sharded.lower(config, plan, n_dev, params, keys)).compile()
    else:
        state = _state_placed(jax.eval_shape(
            lambda p, k: _reset_planned(config, plan, n_dev, p, k), params, keys), n_dev,
            abstract=True)
        _reset_planned.lower(config, plan, n_dev, params, keys).compile()
        _final_metrics_planned.lower(config, plan, n_dev, state).compile()
        for length in sorted(set(lengths), reverse=True):
            c = _advance_planned.lower(config, plan, length, n_dev, params, state).compile()
            compiled = c if length == lengths[0] else compiled
    try:
        return compiled.memory_analysis()
    except Exception:  # not every backend implements it
        return None


def simulate_runs(config: Config, params: Params, setting: np.ndarray, run: np.ndarray,
                  seed: int = 0, *, settings: np.ndarray | None = None,
                  labels: Sequence[str] | None = None, batch: int | None = None,
                  devices: int | None = None,
                  progress: Callable[[int], Any] | None = None,
                  plan: Plan | None = None, segments: int | None = None) -> pd.DataFrame:
    """The episodes named by (setting, run) pairs, one row each, in `simulate`'s columns.

    params: a batch of S settings; setting (N,): each row's index into it; run (N,): each
    row's run number; settings (S,): the global id of each setting for the keys (default
    0..S-1); labels: optional name per setting. batch: compute in calls of exactly this
    many episodes (the last one padded by repeating its last run, dropped after), so that
    callers with varying sizes reuse one compiled program; default one call of N. A run's
    result depends only on (seed, its setting's id, its run number) and its parameters.
    progress: called with the number of episodes finished after each call (e.g. a tqdm
    bar's update); inside a long call also after each segment of the episode loop, with
    that segment's share of the call's episodes (the counts add up to N). segments: per
    call, as in `evaluate` (default: `execution.segments_for` the call when progress is
    given, else 1). plan: the execution plan of every call (default `plan_for` each
    call's batch and devices).
    """
    if not isinstance(params, Params):
        raise TypeError(f"params must be mjxswarm.Params, got {type(params).__name__}")
    if params.batch_size is None:
        raise ValueError("simulate_runs needs a batched Params (leading axis S)")
    s = params.batch_size
    seed = check_id("seed", seed)
    setting = _check_ids("setting", setting)
    run = _check_ids("run", run)
    ids = np.arange(s) if settings is None else _check_ids("settings", settings)
    if ids.shape != (s,):
        raise ValueError(f"settings has shape {ids.shape}; expected ({s},), one per setting")
    n = setting.shape[0]
    if setting.shape != (n,) or run.shape != (n,):
        raise ValueError(f"setting and run must be 1-D of one length; got {setting.shape} "
                         f"and {run.shape}")
    if n and (setting.min() < 0 or setting.max() >= s):
        raise ValueError(f"setting holds {int(setting.max())}: allowed 0..{s - 1} (indices "
                         "into params)")
    if batch is not None and (not isinstance(batch, (int, np.integer)) or isinstance(batch, bool)
                              or batch < 1):
        raise ValueError(f"batch={batch!r} is out of range: allowed an integer >= 1")
    check_rows(config, n)
    size = n if batch is None else int(batch)
    if batch is None and n:
        size = min(n, _calls_fit(config, _n_devices(devices, config), plan))
    flat = params[setting]
    # on the host: the calls below take rows of it (numpy indexing: no program per call)
    keys = np.asarray(_run_keys(seed, np.asarray(ids[setting], np.uint32),
                               np.asarray(run, np.uint32)))
    if segments is None:
        segments = 1 if progress is None or not n else execution.segments_for(
            config, size, _n_devices(devices, config))
    parts = []
    if config.chain_runs:
        parts.append(_chained_rows(config, params, setting, run, ids, seed, plan,
                                   progress if segments > 1 else None))
        if progress is not None and segments == 1 and n:
            progress(n)
    for start in range(0, n if not config.chain_runs else 0, size):
        take = np.minimum(np.arange(start, start + size), n - 1)   # pad the last call
        episodes = min(size, n - start)
        reported = [0]

        def on_segment(done, steps, episodes=episodes, reported=reported):
            share = episodes * done // steps   # whole episodes' worth, adding up to `episodes`
            if progress is not None and share > reported[0]:
                progress(share - reported[0])
                reported[0] = share
        out = evaluate(config, flat[take], keys[take], devices=devices, plan=plan,
                       segments=segments, on_segment=on_segment)
        parts.append({k: v[:episodes] for k, v in out.items()})
        if progress is not None and episodes > reported[0]:
            progress(episodes - reported[0])
    table = {"setting": ids[setting]}
    if labels is not None:
        table["label"] = np.asarray(labels, dtype=object)[setting]
    table["run"] = run
    table["seed"] = np.full(n, seed)
    for name in PARAM_NAMES:
        table[name] = np.asarray(getattr(flat, name))
    for k in metrics.metric_names(config):
        table[k] = np.concatenate([p[k] for p in parts])
    if parts and metrics.OVERFLOW in parts[0]:   # the grid path's dropped neighbours
        table[metrics.OVERFLOW] = np.concatenate([p[metrics.OVERFLOW] for p in parts])
        lost = int(np.count_nonzero(table[metrics.OVERFLOW]))
        if lost:
            import warnings
            warnings.warn(f"{lost} of {n} runs overflowed the neighbour grid's tables (column "
                          f"{metrics.OVERFLOW}): those runs differ from the all-pairs ones; "
                          "raise the Plan's capacities (camera_candidates first: the camera's "
                          "kept objects fill first at 500 robots; cell_capacity, "
                          "radio_candidates, near_candidates, respawn_slots; "
                          "benchmarks/grid_headroom.py shows which table fills)", stacklevel=2)
    return pd.DataFrame(table)


def _chained_rows(config, params, setting, run, ids, seed, plan=None, progress=None) -> dict:
    """Metrics of the (setting, run) rows with chained runs: each needed setting's runs
    0 .. max(run) in sequence (one call; with `progress`, one call per run, calling
    progress with the rows of that run number), so a row still depends only on (seed,
    its setting's id, its run number) and its parameters, whatever rows are asked with it."""
    needed = np.unique(setting)
    k = int(run.max()) + 1
    keys = _run_keys(seed, np.repeat(np.asarray(ids[needed], np.uint32)[:, None], k, 1),
                    np.tile(np.arange(k, dtype=np.uint32), (len(needed), 1)))
    plan = plan_for(config, len(needed)) if plan is None else plan
    if progress is None:
        out = _evaluate_chained(config, plan, params[needed], keys)
    else:
        rows_of_run = np.bincount(run, minlength=k)
        out = _chained_run_by_run(config, plan, params[needed], keys,
                                  lambda r: rows_of_run[r] and progress(int(rows_of_run[r])))
    row = np.searchsorted(needed, setting)
    return metrics.columns(config, {m: np.asarray(v)[row, run] for m, v in out.items()})


def _calls_fit(config: Config, n_dev: int, plan: Plan | None = None) -> int:
    """Most runs per call within the device memory budget (the sweep's, see
    `budget.memory_budget`; per arena for the plan's neighbour path), a multiple of n_dev;
    ValueError when not even one arena per device fits. Results do not depend on how runs
    are split into calls."""
    per_arena = per_arena_bytes(config, None if plan is None else plan.neighbours)
    budget = memory_budget(jax.local_devices()[0].platform, devices=n_dev)
    if per_arena > budget:
        raise ValueError(
            f"one arena of Config(n_robots={config.n_robots}, n_events={config.n_events}, "
            f"camera_width={config.camera_width}, backend={config.backend!r}) needs about "
            f"{per_arena / 2**30:.1f} GiB (a conservative estimate), over the "
            f"{budget / 2**30:.1f} GiB per device allowed: use fewer robots or events")
    return max(1, budget // per_arena) * n_dev


def _as_params(params: Any, labels: Sequence[str] | None):
    """params given as Params, a Preset, a preset name, or a list of Presets / names:
    (Params, labels), the labels defaulting to the presets' names."""
    if isinstance(params, Params):
        return params, labels
    items = [params] if isinstance(params, (str, presets.Preset)) else params
    if not isinstance(items, (list, tuple)) or not items:
        raise TypeError("params must be mjxswarm.Params, a Preset, a preset name or a "
                        f"non-empty list of those, got {type(params).__name__}")
    chosen = []
    for item in items:
        if isinstance(item, str):
            item = presets.get(item)
        elif isinstance(item, Params):
            item = presets.Preset("", "", item, None)
        elif not isinstance(item, presets.Preset):
            raise TypeError(f"params holds {item!r}: allowed Params, a Preset or a preset "
                            f"name ({', '.join(presets.PRESETS)})")
        chosen.append(item)
    names = [p.name for p in chosen]
    if labels is None and all(names):
        labels = names
    return Params.stack([p.params for p in chosen]), labels


def simulate(config: Config, params: Any, runs: int = 40, seed: int = 0, *,
             settings: Sequence[int] | np.ndarray | None = None, first_run: int = 0,
             labels: Sequence[str] | None = None, batch: int | None = None,
             devices: int | None = None,
             progress: Callable[[int], Any] | None = None,
             plan: Plan | None = None, segments: int | None = None) -> pd.DataFrame:
    """Run `runs` episodes of every setting in one compiled, batched call.

    params: one setting or a batch (S,), or a Preset, a preset name (e.g. "fig3a") or a
    list of those (labelled by their names unless labels are given). plan: the
    execution plan, as in `simulate_runs`. settings: the global index of each setting (for
    keys; default 0..S-1), so a setting's runs do not depend on how a sweep is split;
    runs are numbered first_run .. first_run+runs-1. labels: optional name per setting.
    batch, progress, segments: as in `simulate_runs` (calls of a fixed size, default one
    call or calls that fit the device memory budget; a callback after each call and each
    segment of a long one). seed, settings and run
    numbers: 0 .. 2**32 - 1. Returns one row per (setting,
    run): setting, label, run, seed, every Params field and every metric
    (`metrics.metric_names`).
    """
    params, labels = _as_params(params, labels)
    if not isinstance(runs, (int, np.integer)) or isinstance(runs, bool) or runs < 1:
        raise ValueError(f"runs={runs!r} is out of range: allowed an integer >= 1")
    first_run = check_id("first_run", first_run)
    if first_run + runs - 1 > MAX_ID:
        raise ValueError(f"first_run + runs - 1 = {first_run + runs - 1} is out of range: "
                         f"allowed <= {MAX_ID} (run numbers are 32-bit words of the keys)")
    batched = params if params.batch_size is not None else Params.stack([params])
    s = batched.batch_size
    if settings is not None and np.shape(settings) != (s,):
        raise ValueError(f"settings has shape {np.shape(settings)}; expected ({s},), one per setting")
    if labels is not None and len(labels) != s:
        raise ValueError(f"labels has {len(labels)} entries; expected {s}, one per setting")
    check_rows(config, s * int(runs))   # before building the (setting, run) list
    return simulate_runs(config, batched, np.repeat(np.arange(s), runs),
                         np.tile(np.arange(first_run, first_run + runs), s), seed,
                         settings=settings, labels=labels, batch=batch, devices=devices,
                         progress=progress, plan=plan, segments=segments)
