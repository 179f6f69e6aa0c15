"""Static structure (`Config`) and tunable numbers (`Params`) of the experiment.

`Config` is hashable and fixes shapes and control flow: changing it recompiles.
`Params` is a pytree of float32 arrays: any values (and a leading batch axis of
several settings) run through one compilation.

Sources of every default are in docs/model.md; the short form is in the comments.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

BACKENDS = ("planar", "mjx")
CAMERA_MODES = ("occlusion", "interval")
CHOICE_RULES = ("unbiased", "ordered")
EMISSIONS = ("chosen", "sticky")
STIMULUS_CAPS = ("none", "camera")
ADAPT_ON = ("credit", "fsm")

# Webots e-puck distance-sensor look-up table: distance (m) -> reading.
IR_LUT_DISTANCE = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07)
IR_LUT_VALUE = (4095.0, 2133.0, 1466.0, 601.0, 384.0, 235.0, 158.0, 120.0, 104.0, 67.0)
# The original project's world file (project_threshold.wbt) gives its e-pucks a two-point
# table instead: 0 m -> 3800, 0.05 m -> 300 (3 % noise), so free space reads 300, which the
# controller subtracts. Config.ir_table = "world" selects it.
IR_WORLD_DISTANCE = (0.0, 0.05)
IR_WORLD_VALUE = (3800.0, 300.0)
IR_TABLES = ("design", "world")
START_POSES = ("random", "world")
WHEEL_NOISES = ("none", "slip")
# Config fields holding a user's function (extension points, docs/extending.md): not
# settable from a sweep file, and recorded by name only in output metadata.
FUNCTION_FIELDS = ("response", "modulation")
# e-puck IR headings from the front, counter-clockwise positive (rad): ps0..ps7.
IR_HEADINGS = (-0.30, -0.80, -1.57, -2.64, 2.64, 1.57, 0.80, 0.30)
# Braitenberg weights of the reference controller: right wheel W[0:8], left W[8:16].
BRAITENBERG_W = (5.0, -4.0, -6.0, 3.0, 5.0, 4.0, 4.0, -20.0,
                 -20.0, -15.0, -5.0, 5.0, 3.0, -5.0, -15.0, -15.0)


def _check(cond: bool, field: str, value: Any, allowed: str) -> None:
    if not cond:
        raise ValueError(f"{field}={value!r} is out of range: allowed {allowed}")


# Limits at the types' real ranges (docs/reliability.md derives them).
# Lengths, times and speeds in Config: within [CONFIG_MIN, CONFIG_MAX], so that their
# float32 values, squares and pairwise products and quotients stay finite and nonzero.
CONFIG_MIN, CONFIG_MAX = 1e-9, 1e9
# Steps per episode: the step counter, timers and per-state step counts are int32.
MAX_STEPS = 2**31 - 1
# Params without a natural upper bound stay <= PARAM_MAX (float32 max is 3.4e38): then
# alpha * W and sigma * (1 + beta) (W <= 63 px), steer_gain * px, comm_range**2, and the
# thresholds theta + k * (theta_up + spec_up) after k <= 1e20 processed tasks stay finite.
PARAM_MAX = 1e18
# Fields that must be > 0 are at least the smallest normal float32 (1.18e-38): XLA
# flushes subnormals to 0 (saturation would then give 0/0 = NaN).
PARAM_MIN_POSITIVE = float(np.finfo(np.float32).tiny)
# process_steps counts control steps: an integer, exact in float32 up to 2**24.
PROCESS_STEPS_MAX = 2**24


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


@dataclasses.dataclass(frozen=True)
class Config:
    """Everything that fixes shapes or control flow. Lengths in metres, times in seconds."""

    n_robots: int = 5
    n_events: int = 10
    n_colours: int = 3
    arena_size: float = 1.6          # side of the square arena (m)
    dt: float = 0.064                # control step (s)
    horizon_s: float = 180.0         # episode length (s): 2812 steps at 64 ms
    backend: str = "planar"          # "planar" | "mjx"
    camera: str = "occlusion"        # "occlusion" | "interval"
    choice: str = "unbiased"         # "unbiased" | "ordered" (reference controller)
    # e-puck body and wheels
    robot_radius: float = 0.037
    robot_height: float = 0.045
    wheel_radius: float = 0.0205
    axle: float = 0.052
    max_wheel_speed: float = 1000.0  # e-puck steps/s; 1000 steps/s = 2*pi rad/s
    # camera
    camera_width: int = 52
    camera_height: int = 39
    camera_fov: float = 0.84         # horizontal field of view (rad)
    camera_offset: float = 0.03      # mount ahead of the body centre (m)
    camera_z: float = 0.028          # mount height (m)
    camera_row: int = 18             # analysed image row (0 = top)
    # events (tasks)
    event_radius: float = 0.025
    event_height: float = 0.1        # our choice: tall enough to be seen across the arena
    contact_distance: float = 0.95 * 0.025 + 0.035  # centre distance for contact (m)
    # planar physics
    contact_iterations: int = 4      # Jacobi passes of the pairwise overlap projection
    # mjx physics
    mjx_substeps: int = 8            # mjx.step calls per 64 ms control step
    # Model choices where the paper and the reference project's code differ or are silent
    # (docs/fidelity.md). Defaults: the paper's reading / our first version;
    # Config.reference() gives the reference project's code.
    spawn_margin: float = 0.025      # events spawn in the arena less this margin (m); code: 0.05 (+-0.95 m of 2.0)
    spawn_clear: bool = True         # new events never in contact with a robot (our choice); code: anywhere
    work_per_robot: bool = False     # each robot in contact removes work_per_step (code) or any contact does (paper)
    camera_period: int = 1           # control steps between camera images; code: 8 (500 ms sampling)
    emission: str = "chosen"         # "chosen": S2 robots send their chosen colour's closeness, receivers sum;
                                     # "sticky" (code): every robot sends its last closeness of every colour it chose,
                                     # twice while in S2, receivers average over packets in range
    chain_runs: bool = False         # run k of a setting starts with the controllers as run k-1 ended (code)
    spec_floor: bool = True          # specialisation moves floored at the lost threshold (False: none, code at 858ab7d)
    switch_latency: bool = False     # the controller's switch runs one FSM case per step (code, epuck_crown.c updateRobot):
                                     # a robot that picks a colour is tested for lost/arrival only from the next step, S3
                                     # (`steps < STEPS_IDLE`) lasts process_steps + 1 steps, and the step leaving S3 spins
                                     # without a choice or an adaptation; False: all in the same step (our first version)
    zero_threshold_responds: bool = False  # a threshold <= 0 responds even to a zero stimulus (code: checkThreshold)
    stimulus_cap: str = "none"       # eq. (1) result capped at the camera stimulus ("camera", code) or not
    adapt_on: str = "credit"         # thresholds move on an event's credit or on FSM transitions ("fsm", code)
    ir_table: str = "design"         # IR look-up table: DESIGN.md's Webots e-puck table, or the world file's ("world")
    ir_bias: float = 67.0            # subtracted from IR readings in avoidance: free space (67) gives no turn; code: 300
    steer_centre: str = "exact"      # S2 steering error: "exact" = run centre - (W - 1)/2 (our choice); "code" = the
                                     # controller's (int)(min + max)/2 - 26, i.e. floor(centre) - W/2 (epuck_crown.c chromataxis)
    start_poses: str = "random"      # robots' poses at each run start: "random" (spawn grid) or "world" (the world file's five)
    wheel_noise: str = "none"        # "slip": each wheel's speed times U(1 - wheel_slip, 1 + wheel_slip) each step (Webots' slipNoise)
    # Webots' kinematic mode (DifferentialWheels without the Enki plugin; docs/model.md §9c)
    wheel_acceleration: float = math.inf  # rad/s^2 limit on each wheel's speed change (Webots' maxAcceleration, default 10); inf: none
    physics_substeps: int = 1        # kinematic updates per control step, each with its own acceleration and slip draw (Webots: basicTimeStep 32 ms -> 2)
    ir_noise: float = 0.0            # each IR reading times U(1 - ir_noise, 1 + ir_noise) (the world file's lookupTable: 0.03)
    camera_range: float = math.inf   # our choice for large swarms: objects whose near side is farther (m) are not seen;
                                     # inf = the exact camera (default); finite lets the neighbour grid bound the camera (docs/scaling.md)
    # Extension points (docs/extending.md): a strategy of one's own without editing mjxswarm.
    # response(stimulus (R, C) px, threshold (R, C) px, params) -> probability (R, C) in [0, 1]
    #   of taking each colour, replacing policy.response_probability; stimulus is the
    #   modulated one (after eq. (1)). None: the paper's s^n / (theta^n + s^n).
    # modulation(stimulus (R, C) px, reception (R, C) in [0, 1], params) -> (R, C) px,
    #   replacing eq. (1) (comms.modulate). None: eq. (1).
    # Both are traced inside the step (jnp operations on arrays, params one setting's Params);
    # a Config holding them compiles its own program (functions compare by identity).
    response: Any = None
    modulation: Any = None

    def __post_init__(self) -> None:
        for name in ("n_robots", "n_events", "n_colours", "camera_width", "camera_height",
                     "contact_iterations", "mjx_substeps", "camera_period"):
            v = getattr(self, name)
            _check(_is_int(v) and v >= 1, name, v, "an integer >= 1 (not a bool or float)")
            object.__setattr__(self, name, int(v))   # numpy integers as Python ints
        _check(self.n_colours <= 3, "n_colours", self.n_colours, "1, 2 or 3 (red, green, blue)")
        _check(self.camera_width <= 63, "camera_width", self.camera_width,
               "1 to 63 px (sensing.stimuli finds runs in a 64-bit mask, up to 63 long)")
        for name in ("arena_size", "dt", "horizon_s", "robot_radius", "robot_height",
                     "wheel_radius", "axle", "max_wheel_speed", "camera_fov", "camera_z",
                     "event_radius", "event_height", "contact_distance", "ir_bias"):
            v = getattr(self, name)
            _check(_is_real(v) and math.isfinite(v) and CONFIG_MIN <= v <= CONFIG_MAX,
                   name, v, f"a finite number > 0, from {CONFIG_MIN:g} to {CONFIG_MAX:g} "
                   "(not a bool or string)")
            object.__setattr__(self, name, float(v))  # numpy floats as Python floats
        _check(_is_real(self.camera_offset) and math.isfinite(self.camera_offset)
               and 0 <= self.camera_offset < self.robot_radius,
               "camera_offset", self.camera_offset, f"[0, robot_radius={self.robot_radius})")
        object.__setattr__(self, "camera_offset", float(self.camera_offset))
        _check(self.camera_fov < math.pi, "camera_fov", self.camera_fov, "(0, pi) rad")
        _check(_is_int(self.camera_row) and 0 <= self.camera_row < self.camera_height,
               "camera_row", self.camera_row,
               f"an integer, 0 <= row < camera_height={self.camera_height}")
        object.__setattr__(self, "camera_row", int(self.camera_row))
        for name, allowed in (("backend", BACKENDS), ("camera", CAMERA_MODES),
                              ("choice", CHOICE_RULES)):
            v = getattr(self, name)
            _check(isinstance(v, str) and v in allowed, name, v, f"one of {allowed}")
        steps = self.horizon_s / self.dt
        _check(steps + 1e-9 >= 1, "horizon_s", self.horizon_s, f">= dt={self.dt}")
        _check(steps <= MAX_STEPS, "horizon_s", self.horizon_s,
               f"<= {MAX_STEPS} steps of dt={self.dt} s (the step counters are int32), "
               f"i.e. <= {MAX_STEPS * self.dt:.6g} s")
        _check(self.event_radius < self.arena_size / 2, "event_radius", self.event_radius,
               f"< arena_size/2 = {self.arena_size / 2:g} m (an event must fit in the arena)")
        _check(4 * self.robot_radius < self.arena_size, "robot_radius", self.robot_radius,
               f"< arena_size/4 = {self.arena_size / 4:g} m (robots are placed on a grid of "
               "at least 2 x 2 cells, one body per cell)")
        _check(self.stimulus_cap in STIMULUS_CAPS, "stimulus_cap", self.stimulus_cap,
               f"one of {STIMULUS_CAPS}")
        _check(self.adapt_on in ADAPT_ON, "adapt_on", self.adapt_on, f"one of {ADAPT_ON}")
        _check(self.ir_table in IR_TABLES, "ir_table", self.ir_table, f"one of {IR_TABLES}")
        _check(isinstance(self.work_per_robot, bool), "work_per_robot", self.work_per_robot,
               "True or False")
        _check(self.emission in EMISSIONS, "emission", self.emission, f"one of {EMISSIONS}")
        _check(self.start_poses in START_POSES, "start_poses", self.start_poses, f"one of {START_POSES}")
        _check(self.steer_centre in ("exact", "code"), "steer_centre", self.steer_centre,
               "'exact' or 'code'")
        _check(self.start_poses != "world" or (self.n_robots == 5 and self.arena_size >= 1.4),
               "start_poses", self.start_poses,
               f"'world' only with n_robots = 5 and arena_size >= 1.4 m (the world file's five poses "
               f"at (0, 0) and (+-0.6, +-0.6) m; got n_robots={self.n_robots}, arena_size={self.arena_size})")
        _check(self.wheel_noise in WHEEL_NOISES, "wheel_noise", self.wheel_noise, f"one of {WHEEL_NOISES}")
        _check(isinstance(self.wheel_acceleration, (int, float))
               and not isinstance(self.wheel_acceleration, bool) and self.wheel_acceleration > 0,
               "wheel_acceleration", self.wheel_acceleration, "a number > 0 (rad/s^2), or inf for none")
        _check(isinstance(self.physics_substeps, int) and not isinstance(self.physics_substeps, bool)
               and 1 <= self.physics_substeps <= 16, "physics_substeps", self.physics_substeps,
               "an integer in 1..16")
        _check(isinstance(self.ir_noise, (int, float)) and not isinstance(self.ir_noise, bool)
               and 0.0 <= self.ir_noise < 1.0, "ir_noise", self.ir_noise, "a number in [0, 1)")
        if self.backend == "mjx":
            for name, plain in (("wheel_acceleration", math.inf), ("physics_substeps", 1)):
                _check(getattr(self, name) == plain, name, getattr(self, name),
                       f"{plain} with backend='mjx' (Webots' kinematic mode is the planar "
                       "backend's; MJX has its own dynamics and mjx_substeps)")
        _check(_is_real(self.camera_range) and not math.isnan(self.camera_range)
               and (math.isinf(self.camera_range) or CONFIG_MIN <= self.camera_range <= CONFIG_MAX)
               and self.camera_range > 0, "camera_range", self.camera_range,
               f"a length in [{CONFIG_MIN:g}, {CONFIG_MAX:g}] m, or inf (the exact camera)")
        for name in ("response", "modulation"):
            _check(getattr(self, name) is None or callable(getattr(self, name)), name,
                   getattr(self, name), "None or a function (docs/extending.md)")
        for name in ("spec_floor", "zero_threshold_responds", "chain_runs", "spawn_clear",
                     "switch_latency"):
            _check(isinstance(getattr(self, name), bool), name, getattr(self, name), "True or False")
        _check(isinstance(self.spawn_margin, (int, float)) and not isinstance(self.spawn_margin, bool)
               and math.isfinite(self.spawn_margin)
               and self.event_radius <= self.spawn_margin < self.arena_size / 2,
               "spawn_margin", self.spawn_margin,
               f"a number in [event_radius={self.event_radius}, arena_size/2={self.arena_size / 2})")
        cell = self.arena_size / self.spawn_grid
        if not cell > 2 * self.robot_radius:
            g = math.ceil(self.arena_size / (2 * self.robot_radius)) - 1
            while g > 2 and not self.arena_size / g > 2 * self.robot_radius:
                g -= 1
            raise ValueError(
                f"n_robots={self.n_robots!r} is out of range: allowed at most {g * g // 2} "
                f"robots of radius {self.robot_radius} m in a {self.arena_size} m arena "
                f"(placed without overlap, one per cell of a {g} x {g} grid, half the cells used)")

    @property
    def n_steps(self) -> int:
        """Control steps per episode (2812 for 180 s at 64 ms)."""
        return int(self.horizon_s / self.dt + 1e-9)

    @property
    def spawn_grid(self) -> int:
        """Cells per side of the grid robots are placed on at reset (one robot per cell)."""
        return max(2, math.ceil(math.sqrt(2 * self.n_robots)))

    def replace(self, **changes: Any) -> "Config":
        return dataclasses.replace(self, **changes)

    @classmethod
    def reference(cls, **changes: Any) -> "Config":
        """The model as the paper's own Webots code (repository Bromind/DIS) runs it, where
        that code and the paper's text differ or the text is silent: a 2 m arena (walls at
        +-1.0 m) with events spawned over +-0.95 m, each robot in contact removing work,
        camera images every 8 steps (500 ms), colours tested red, green, blue against one
        draw, eq. (1) capped at the camera stimulus, thresholds moved on FSM transitions,
        emissions as the controller sends and averages them, a threshold <= 0 always
        responding, the runs of a setting chained (controllers never restarted); and from the world file a camera of 1.1 rad
        mounted 0.035 m ahead, IR sensors reading 3800 at contact and 300 from 0.05 m on,
        300 subtracted in avoidance, and the five robots' start poses (put back at every
        run's start). Sources in docs/model.md §9b."""
        values = dict(arena_size=2.0, spawn_margin=0.05, work_per_robot=True, camera_period=8,
                      choice="ordered", stimulus_cap="camera", adapt_on="fsm", emission="sticky",
                      zero_threshold_responds=True, chain_runs=True, spawn_clear=False,
                      camera_fov=1.1, camera_offset=0.035, ir_table="world", ir_bias=300.0,
                      start_poses="world")
        merged = {**values, **changes}
        if "start_poses" not in changes and (merged.get("n_robots", 5) != 5
                                             or merged["arena_size"] < 1.4):
            merged["start_poses"] = "random"   # the world file places exactly five robots
        return cls(**merged)

    @classmethod
    def calibrated(cls, **changes: Any) -> "Config":
        """`Config.reference()` plus the choices neither the paper nor the original code
        fixes, set by the calibration against the original's runs (`mjxswarm.calibrate`,
        sweeps/pso_calibrate.toml, docs/fidelity.md): Webots' wheel slip noise (the
        world asks for the Enki 2-D plugin, which the repository does not ship; without
        it Webots runs its kinematic mode with slipNoise, Params.wheel_slip, whose default
        is the calibrated value, CALIBRATED_PARAMS)."""
        return cls.reference(**{**dict(wheel_noise="slip"), **changes})

    @classmethod
    def webots_kinematic(cls, **changes: Any) -> "Config":
        """`Config.reference()` with the robots moved as Webots' kinematic mode moves a
        DifferentialWheels robot (its source, WbDifferentialWheels::prePhysicsStep): two
        32 ms updates per control step (basicTimeStep, unset in the world file, defaults
        to 32 ms), each wheel's speed approaching the command by at most maxAcceleration
        (unset: 10 rad/s^2) per update, times its own slip draw U(1 - s, 1 + s) (slipNoise,
        unset: 0.1, `Params.wheel_slip` = 0.1 to follow it), and 3 % uniform IR noise
        (the world file's lookupTable). Nothing in it is fitted."""
        values = dict(wheel_noise="slip", wheel_acceleration=10.0, physics_substeps=2,
                      ir_noise=0.03)
        return cls.reference(**{**values, **changes})


# The calibrated model's Params values, also the Params defaults of these fields (so any
# preset on `Config.calibrated()` is the calibrated model; claims/fidelity model
# "calibrated" sets them explicitly). From `python -m mjxswarm.calibrate` on
# sweeps/pso_calibrate.toml's seed; docs/fidelity.md "Calibration" gives the run.
CALIBRATED_PARAMS = {"wheel_slip": 0.1449}


# Params: (name, default, lower bound, upper bound, allow inf, doc). Bounds are inclusive;
# None means PARAM_MAX (process_steps: PROCESS_STEPS_MAX).
_PARAM_SPEC = (
    ("theta", 5.0, 0.0, None, False, "initial response threshold (px)"),
    ("steepness", math.inf, 0.0, None, True, "sigmoid steepness n; inf = deterministic (>0)"),
    ("delta_theta", 0.0, 0.0, None, False, "threshold decrease per search step (px/step); 0 = fixed"),
    ("theta_up", 1.0, 0.0, None, False, "threshold increase after a processed task (px), when delta_theta > 0"),
    ("spec_down", 0.0, 0.0, None, False, "specialisation a: decrease on the processed colour (px)"),
    ("spec_up", 0.0, 0.0, None, False, "specialisation b: increase on the other colours (px)"),
    ("alpha", 0.0, 0.0, None, False, "eq. (1) weight of neighbours' reception"),
    ("beta", 0.0, -1.0, None, False, "eq. (1) gain on the own stimulus"),
    ("comm_range", 0.4, 0.0, None, False, "radio reception range (m)"),
    ("saturation", 25.0, 0.0, None, False, "cap of the 1/r^2 signal strength (1/m^2); >0"),
    ("lost_threshold", 3.0, 0.0, None, False, "S2 -> S1 under this stimulus (px); threshold floor"),
    ("perform_threshold", 48.0, 0.0, None, False, "S2 -> S3 above this camera stimulus (px)"),
    ("process_steps", 120.0, 1.0, None, False, "S3 duration (control steps)"),
    ("work_per_step", 0.02, 0.0, 1.0, False, "event work removed per step in contact; >0"),
    ("spin_speed", 200.0, 0.0, None, False, "S1 wheel speed (steps/s)"),
    ("cruise_speed", 300.0, 0.0, None, False, "S2 base wheel speed (steps/s)"),
    ("steer_gain", 10.0, 0.0, None, False, "S2 chromataxis gain (steps/s per px)"),
    ("process_speed", 100.0, 0.0, None, False, "S3 wheel speed (steps/s)"),
    ("search_delay", 0.0, 0.0, None, False,
     "unsuccessful S1 steps before a colour may be chosen (control steps); 19 in the code of figs. 9/10"),
    ("spawn_side_share", 0.5, 0.0, 1.0, False,
     "share of new events placed in the left half of the arena; 0.5 = uniform"),
    ("wheel_slip", CALIBRATED_PARAMS["wheel_slip"], 0.0, 1.0, False,
     "relative wheel-speed noise when Config.wheel_noise = 'slip' (calibrated; Webots' slipNoise default is 0.1)"),
)
PARAM_NAMES = tuple(s[0] for s in _PARAM_SPEC)
PARAM_DOCS = {s[0]: s[5] for s in _PARAM_SPEC}
_STRICTLY_POSITIVE = ("steepness", "saturation", "work_per_step")
_INTEGER_VALUED = ("process_steps",)


def _upper(name: str, hi: float | None) -> float:
    if hi is not None:
        return hi
    return PROCESS_STEPS_MAX if name in _INTEGER_VALUED else PARAM_MAX


def _allowed(name: str, lo: float, hi: float | None, allow_inf: bool) -> str:
    top = _upper(name, hi)
    text = (f"> {lo:g} (at least {PARAM_MIN_POSITIVE:.3g}, the smallest normal float32)"
            if name in _STRICTLY_POSITIVE else f">= {lo:g}")
    text += f" and <= {int(top) if name in _INTEGER_VALUED else top:g}"
    if name in _INTEGER_VALUED:
        text = "an integer " + text
    return text + (", or inf" if allow_inf else ", finite") + ", as float32"


def _number_array(name: str, raw: Any, doc: str) -> np.ndarray:
    """raw as a numeric array (not converted), refusing bools, strings, None and objects."""
    def refuse(what):
        return ValueError(f"{name}={raw!r} is not a number ({what}): allowed a real number "
                          f"or a 1-D array of them ({doc})")
    if raw is None or isinstance(raw, (bool, np.bool_, str, bytes)):
        return refuse(type(raw).__name__)
    if isinstance(raw, (list, tuple)):
        for x in raw:
            if x is None or isinstance(x, (bool, np.bool_, str, bytes)):
                return refuse(f"an entry is {type(x).__name__}")
    try:
        a = np.asarray(raw)
    except Exception:
        return refuse(type(raw).__name__)
    if a.dtype.kind not in "iuf":
        return refuse(f"dtype {a.dtype}")
    return a


class Params:
    """Tunable numbers as float32 arrays. All fields share one shape: () for one
    setting, (S,) for a batch of S settings. Units in `PARAM_DOCS`.

    Buildable inside `jit`, `vmap` or `grad` (e.g. `Params(theta=x)` of a traced x, or
    `.replace`): traced values are taken as float32 arrays without validation (their
    values are unknown when tracing); concrete values are validated as always."""

    __slots__ = PARAM_NAMES

    def __init__(self, **values: Any) -> None:
        unknown = sorted(set(values) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown Params field(s) {unknown}: allowed {list(PARAM_NAMES)}")
        arrays = {}
        for name, default, lo, hi, allow_inf, doc in _PARAM_SPEC:
            raw = values.get(name, default)
            if isinstance(raw, jax.core.Tracer):   # inside a transformation: no values yet
                if raw.ndim > 1:
                    raise ValueError(f"{name} has shape {raw.shape}: allowed a scalar or a 1-D "
                                     "batch")
                arrays[name] = raw.astype(jnp.float32)
                continue
            given = _number_array(name, raw, doc)
            if isinstance(given, Exception):
                raise given
            if given.ndim > 1:
                raise ValueError(f"{name} has shape {given.shape}: allowed a scalar or a 1-D batch")
            a = given.astype(np.float64)
            with np.errstate(over="ignore", under="ignore"):
                a32 = a.astype(np.float32)              # what is stored and simulated
            # checked as stored: a finite value that overflows float32 to inf, or a
            # positive one that underflows to 0, is refused like inf or 0
            stored = a32.astype(np.float64)
            bad = np.isnan(a) | (np.isinf(stored) & ~(np.isinf(a) & allow_inf))
            bad |= stored < lo
            bad |= np.isfinite(stored) & (stored > _upper(name, hi))
            if name in _STRICTLY_POSITIVE:
                bad |= stored < PARAM_MIN_POSITIVE
            if name in _INTEGER_VALUED:
                bad |= np.isfinite(a) & (a != np.round(a))
            if np.any(bad):
                cast = float(a32[bad].flat[0] if a32.ndim else a32)
                exact = float(a[bad].flat[0] if a.ndim else a)
                note = f" (float32: {cast!r})" if (math.isinf(cast) and not math.isinf(exact)) \
                    or (abs(cast) < PARAM_MIN_POSITIVE and exact != 0) else ""
                raise ValueError(f"{name}={exact!r}{note} is out of range: allowed "
                                 f"{_allowed(name, lo, hi, allow_inf)} ({doc})")
            arrays[name] = a32
        try:
            shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
        except ValueError:
            batched = {n: a.shape[0] for n, a in arrays.items() if a.ndim == 1}
            raise ValueError(
                "Params fields have different batch sizes: "
                + ", ".join(f"{n} has {b}" for n, b in batched.items())
                + "; allowed: scalars and 1-D arrays of one common length") from None
        for name, a in arrays.items():
            if isinstance(a, jax.core.Tracer):
                object.__setattr__(self, name, jnp.broadcast_to(a, shape))
            else:
                object.__setattr__(self, name, np.broadcast_to(a, shape).copy())

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Params is immutable: use .replace(...)")

    # ---- pytree ----
    def _tree_flatten(self):
        return tuple(getattr(self, n) for n in PARAM_NAMES), None

    @classmethod
    def _tree_unflatten(cls, aux, leaves):
        obj = object.__new__(cls)  # no validation: leaves may be tracers
        for n, leaf in zip(PARAM_NAMES, leaves):
            object.__setattr__(obj, n, leaf)
        return obj

    # ---- conveniences ----
    @property
    def shape(self) -> tuple:
        return np.shape(self.theta)

    @property
    def batch_size(self) -> int | None:
        """Number of settings, or None for a single unbatched setting."""
        return self.shape[0] if self.shape else None

    def replace(self, **changes: Any) -> "Params":
        return Params(**{**{n: getattr(self, n) for n in PARAM_NAMES}, **changes})

    def to_dict(self) -> dict[str, np.ndarray]:
        return {n: np.asarray(getattr(self, n)) for n in PARAM_NAMES}

    def __getitem__(self, index) -> "Params":
        if not self.shape:
            raise IndexError("an unbatched Params has no settings to index")
        return Params(**{n: np.asarray(getattr(self, n))[index] for n in PARAM_NAMES})

    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("an unbatched Params has no length")
        return self.shape[0]

    @staticmethod
    def stack(settings: "list[Params]") -> "Params":
        """Batch single settings along a new leading axis."""
        if not settings:
            raise ValueError("Params.stack needs at least one setting")
        return Params(**{n: np.stack([np.asarray(getattr(p, n)) for p in settings])
                         for n in PARAM_NAMES})

    def __repr__(self) -> str:
        body = ", ".join(f"{n}={np.asarray(getattr(self, n)).tolist()}" for n in PARAM_NAMES)
        return f"Params({body})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and all(
            np.array_equal(getattr(self, n), getattr(other, n)) for n in PARAM_NAMES)


jax.tree_util.register_pytree_node(Params, Params._tree_flatten, Params._tree_unflatten)
