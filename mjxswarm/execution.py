"""Execution plan: how the simulator's traced code computes, chosen once per call outside
the trace, from the devices and the per-device batch, and overridable by the user.

The choices change speed only, not results: the exact reductions (integers, min, max,
arg-min, logic) give the same bits in both forms, and float sums are order-fixed chains
in both (tests/test_numerics.py runs the step under each plan on the CPU and compares;
tests/test_gpu.py the camera kernel on a GPU). One caveat measured on the CPU: XLA's
compiler fuses the two forms' programs differently and may contract different
multiply-adds, so a float32 path length can differ in its last bit between plans; each
platform's default plan is fixed, so a platform's results do not change.

    reductions  "native": reductions over small axes as XLA reduce ops (fast on CPUs);
                "chains": as static chains of elementwise ops (numerics.py: on GPUs a
                reduction is a kernel of its own, and a slow one over a few elements).
    chain_limit under "chains", exact reductions over axes longer than this are XLA
                reduce ops all the same (0: no limit, the default), rather than chains
                (up to numerics.CHAIN_TERMS terms) or pairwise trees (more: the neighbour
                grid's 22-123 candidate slots at 500 robots); the same bits either way.
    materialise compute values with several consumers once, through a scatter
                (`numerics.materialise`; CPUs: XLA's CPU compiler would otherwise redo
                their arithmetic in each consumer): the camera's per-object keys and span
                ends, the contact passes' positions, the poses after physics, the
                respawn's random bits, the choice's draw, the modulated stimulus and the
                run centres; with it the camera's words are reduced over a last axis.
    camera      "xla": the occluding camera as XLA ops; "kernel": one Pallas kernel for
                the camera of every arena of the batch (camera_kernel.py; GPUs, one
                device: the kernel has no sharding rule).
    rng         "jax": the step's random draws through jax.random's threefry2x32 as it
                lowers on the platform; "unrolled": the same draws (the same bits) with
                the hash written out (prng.py; CPUs, where JAX lowers it as a rolled
                loop).
    layout      "batch_major": the vmapped step as JAX batches it, the arena axis
                outermost (every fusion's innermost loop runs over a few robots or
                objects); "batch_minor": the occluding camera with its stimuli and the
                respawn's random bits computed under vmap with the arena axis innermost,
                through `jax.custom_batching.custom_vmap` rules (sensing.py, prng.py;
                CPUs, where the vector units then run over arenas). The same operations
                on the same values: the same bits (integer outputs; the IR readings, whose
                batch-minor form rounded differently in the last bit at XLA's default
                optimisation level, stay batch-major).
    unroll      control steps per iteration of the episode's loop (4 for large batches on
                GPUs: the loop's fixed cost spread over more steps; more compile time).
    mjx         the MJX backend's solver settings (a `Tuning`, also reachable as
                `physics.mjx.Tuning`; None: its defaults, `physics.mjx.TUNING`).
    neighbours  "all_pairs": every robot looks at every robot and event (small swarms);
                "grid": uniform grids of cell lists (neighbours.py), O(n) per arena, the
                same bits unless a fixed-capacity table overflows, which is counted in
                the metric `neighbour_overflow`. plan_for picks "grid" from
                GRID_MIN_ROBOTS robots per arena.
    cell_capacity  objects per grid cell; a window row of k cells holds k times that (0: from
                the density, neighbours._capacity).
    camera_candidates  objects in view kept per robot by the grid camera (0: 16; plan_for
                sets 24 on CPUs).
    camera_grid  "separate": the grid camera's events and robots in two cell lists (two
                sorts, each window row sized for its own kind); "merged": both in one
                cell list (one sort, window rows pooling both kinds' slack: fewer slots).
                The same camera readings unless a table overflows (the masks do not depend
                on the candidates' order). plan_for sets "merged" on CPUs, where it ran
                the 500-robot step about 5 % faster (docs/performance.md "Session of
                2026-12-18 (fourth)"); GPUs keep "separate" until "merged" is timed on one.
    radio_candidates  robots within comm_reach kept per robot for reception (0: 16).
    near_candidates  robots within IR reach kept per robot for IR and the contact passes
                (0: not compacted, every robot of the 2 x 2 cells, twice their window
                row's capacity, 22 at the paper's density); plan_for sets 8 on CPUs,
                where the IR rays and contact passes over the padded window cost more
                than picking the few robots within reach first; more are counted as
                overflow.
    respawn_slots  events finishing in one step that the grid path respawns (draws and
                places; 0: max(16, n_events / 32)); more stay in place and count as
                overflow.
    comm_reach  the largest Params.comm_range (m) the robot grid serves (cells at least
                this wide); a larger range is counted as overflow.
    xla_options  options for XLA's compiler, as (name, value) pairs: every compiled
                program of the call is compiled with them (`sim.planned_jit`); they change
                how XLA builds the program, not the traced program. plan_for sets
                CPU_XLA_OPTIONS on CPUs where this jaxlib knows them (`cpu_xla_options`):
                no YNNPACK fusions, with which XLA's CPU backend ran the default 5-robot
                programs 16-18 % slower on the 2-core CPU, the same bits
                (docs/performance.md "Session of 2026-12-17 (ninth)"). A user's outer
                `jit` around `evaluate_fn` compiles with its own options instead.

`plan_for(config, batch, devices)` gives the plan the simulator uses by default; pass
your own `Plan` (e.g. `plan_for(...).replace(unroll=1)`) to `simulate`, `evaluate`,
`evaluate_fn` or `rollouts` to override it. Traced code reads the plan of the call it
belongs to through `current()`; outside any call (a stage function called directly)
that is `Plan()`, the portable form: XLA reductions and camera, no unrolling.
"""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import math
from typing import TYPE_CHECKING, Any, Iterator

if TYPE_CHECKING:
    from .config import Config

REDUCTIONS = ("native", "chains")
CAMERAS = ("xla", "kernel")
NEIGHBOURS = ("all_pairs", "grid")
CAMERA_GRIDS = ("separate", "merged")
RNGS = ("jax", "unrolled")
LAYOUTS = ("batch_major", "batch_minor")
# Smallest robot count per arena for which plan_for picks the neighbour grid (measured on
# the 2-core CPU, benchmarks/bench_scaling.py, docs/performance.md "Swarm size").
GRID_MIN_ROBOTS = 50


def default_neighbours(config: Config) -> str:
    """The neighbour path `plan_for` picks for `config`: "grid" from `GRID_MIN_ROBOTS`
    robots per arena, else "all_pairs" (also the memory and rate estimates' default)."""
    return "grid" if config.n_robots >= GRID_MIN_ROBOTS else "all_pairs"


# Smallest per-device batch of arenas for the Pallas camera kernel and the unrolled loop
# on GPUs. Measured on an H100 (whole simulator, docs/performance.md): kernel 1.58e7,
# 5.09e7, 1.36e8, 2.17e8 arena-steps/s at 1024, 4096, 16384, 65536 arenas; XLA form
# 2.11e7, 6.89e7, -, 1.47e8 (small batches fill too few of the GPU's 132 multiprocessors
# with blocks of 128 arenas). Unrolling 4 steps: 1.47e8 vs 1.39e8 at 65536; at 1024 about
# 2.1e7 either way, for 2-3x the compile time; on CPUs it gains nothing.
KERNEL_MIN_BATCH = 16384

# Robots within IR reach kept per robot by the grid path on CPUs (Plan.near_candidates):
# at most 5 were within it in 8 runs of 180 s at 500 robots (docs/scaling.md); GPUs keep
# every robot of the window until the compaction is timed on one.
NEAR_CANDIDATES_CPU = 8
# Objects in view kept per robot by the grid camera on CPUs (Plan.camera_candidates): with
# 16 (the default elsewhere) 4 of 8 runs of 180 s at 500 robots overflowed, at most 18
# objects passing the cheap in-view test (docs/scaling.md); GPUs keep 16 until 24 is timed
# on one.
CAMERA_CANDIDATES_CPU = 24
# XLA compiler options of the CPU plans (Plan.xla_options): an empty list of YNNPACK fusion
# types turns XLA's YNNPACK fusions off (docs/performance.md "Session of 2026-12-17
# (ninth)": the same outputs, the 5-robot program faster).
CPU_XLA_OPTIONS = (("xla_cpu_experimental_ynn_fusion_type", ""),)


@dataclasses.dataclass(frozen=True)
class Tuning:
    """Solver and model choices of the MJX backend (defaults measured in docs/mjx.md).

    iterations, ls_iterations: Newton solver and line-search iteration caps.
    warmstart: start each substep's solver from the previous substep's accelerations.
    collision: "sphere" (sphere proxies at mid-height, exact for upright bodies) or
        "cylinder" (cylinder geoms, MJX's SDF cylinder-cylinder; slower, for comparison).
    solref, solimp: contact softness (MuJoCo units: time constant s, damping ratio;
        impedance dmin, dmax, width m).
    unroll: unroll factor of the substep scan (compile time vs run time).
    events: include the event mocap bodies in the physics model (they never collide;
        False drops them from physics, the renderer always has them).
    integrator: "Euler" (semi-implicit; the servo gain is dead-beat for it) or
        "implicitfast" (for comparison: its implicit servo only halves the velocity
        error per substep at this gain).
    eulerdamp: Euler's implicit joint damping (there is no joint damping: off).
    """

    iterations: int = 1
    ls_iterations: int = 1
    warmstart: bool = True
    collision: str = "sphere"
    solref: tuple = (0.016, 1.0)
    solimp: tuple = (0.95, 0.99, 0.001)
    unroll: int = 1
    events: bool = False
    integrator: str = "Euler"
    eulerdamp: bool = False

    def __post_init__(self) -> None:
        for name in ("iterations", "ls_iterations", "unroll"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r} is out of range: allowed an integer >= 1")
        if self.integrator not in ("Euler", "implicitfast"):
            raise ValueError(f"integrator={self.integrator!r} is out of range: allowed "
                             "'Euler' or 'implicitfast'")
        if self.collision not in ("sphere", "cylinder"):
            raise ValueError(f"collision={self.collision!r} is out of range: allowed "
                             "'sphere' or 'cylinder'")


@dataclasses.dataclass(frozen=True)
class Plan:
    """How the traced step computes (see the module docstring); hashable, static."""

    reductions: str = "native"
    chain_limit: int = 0
    materialise: bool = False
    camera: str = "xla"
    unroll: int = 1
    mjx: Any = None
    neighbours: str = "all_pairs"
    cell_capacity: int = 0
    camera_candidates: int = 0
    camera_grid: str = "separate"
    radio_candidates: int = 0
    near_candidates: int = 0
    respawn_slots: int = 0
    comm_reach: float = 0.4
    rng: str = "jax"
    layout: str = "batch_major"
    xla_options: tuple = ()

    def __post_init__(self) -> None:
        if not isinstance(self.xla_options, tuple) or not all(
                isinstance(o, tuple) and len(o) == 2 and isinstance(o[0], str)
                and isinstance(o[1], (str, bool, int, float)) for o in self.xla_options):
            raise ValueError(f"Plan.xla_options={self.xla_options!r} is not allowed: a tuple "
                             "of (name, value) pairs, name a str, value a str, bool, int or "
                             "float (XLA compiler options)")
        if self.layout not in LAYOUTS:
            raise ValueError(f"Plan.layout={self.layout!r} is not allowed: one of {LAYOUTS}")
        if self.rng not in RNGS:
            raise ValueError(f"Plan.rng={self.rng!r} is not allowed: one of {RNGS}")
        if self.camera_grid not in CAMERA_GRIDS:
            raise ValueError(f"Plan.camera_grid={self.camera_grid!r} is not allowed: one of "
                             f"{CAMERA_GRIDS}")
        if self.neighbours not in NEIGHBOURS:
            raise ValueError(f"Plan.neighbours={self.neighbours!r} is not allowed: one of "
                             f"{NEIGHBOURS}")
        for name in ("cell_capacity", "camera_candidates", "radio_candidates",
                     "near_candidates", "respawn_slots", "chain_limit"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                zero = "not compacted" if name == "near_candidates" else "automatic"
                raise ValueError(f"Plan.{name}={v!r} is out of range: an integer >= 0 "
                                 f"(0: {zero})")
        if isinstance(self.comm_reach, bool) or not isinstance(self.comm_reach, (int, float)) \
                or not (math.isfinite(self.comm_reach) and self.comm_reach > 0):
            raise ValueError(f"Plan.comm_reach={self.comm_reach!r} is out of range: a finite "
                             "length > 0 (m)")
        if self.reductions not in REDUCTIONS:
            raise ValueError(f"Plan.reductions={self.reductions!r} is not allowed: one of "
                             f"{REDUCTIONS}")
        if self.camera not in CAMERAS:
            raise ValueError(f"Plan.camera={self.camera!r} is not allowed: one of {CAMERAS}")
        if not isinstance(self.materialise, bool):
            raise ValueError(f"Plan.materialise={self.materialise!r} is not allowed: True or "
                             "False")
        if not isinstance(self.unroll, int) or isinstance(self.unroll, bool) or self.unroll < 1:
            raise ValueError(f"Plan.unroll={self.unroll!r} is out of range: an integer >= 1")
        if self.mjx is not None and not isinstance(self.mjx, Tuning):
            raise ValueError(f"Plan.mjx={self.mjx!r} is not allowed: None or a "
                             "mjxswarm.execution.Tuning (physics.mjx.Tuning)")

    def replace(self, **changes: Any) -> "Plan":
        return dataclasses.replace(self, **changes)


def plan_for(config: Config, batch: int, devices: int = 1, platform: str | None = None) -> Plan:
    """The default plan for `batch` arenas of `config` split over `devices` devices of
    `platform` ("cpu", "gpu", ...; default: this process's first local device's)."""
    if platform is None:
        import jax
        platform = jax.local_devices()[0].platform
    for name, v in (("batch", batch), ("devices", devices)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name}={v!r} is out of range: an integer >= 1")
    per_device = math.ceil(batch / devices)
    gpu, large = platform == "gpu", per_device >= KERNEL_MIN_BATCH
    grid = default_neighbours(config) == "grid"
    return Plan(
        reductions="native" if platform == "cpu" else "chains",
        materialise=platform == "cpu",
        camera="kernel" if gpu and devices == 1 and large and config.camera == "occlusion"
        and math.isinf(config.camera_range) else "xla",
        unroll=4 if gpu and large else 1,
        neighbours="grid" if grid else "all_pairs",
        camera_candidates=CAMERA_CANDIDATES_CPU if platform == "cpu" else 0,
        camera_grid="merged" if platform == "cpu" else "separate",
        near_candidates=NEAR_CANDIDATES_CPU if platform == "cpu" else 0,
        rng="unrolled" if platform == "cpu" else "jax",
        # the all-pairs step only (the grid path's camera and IR have their own forms)
        layout="batch_minor" if platform == "cpu" and not grid else "batch_major",
        xla_options=cpu_xla_options() if platform == "cpu" else (),
    )


@functools.cache
def cpu_xla_options() -> tuple:
    """CPU_XLA_OPTIONS where this process's XLA knows them, else () (an XLA without
    them refuses the compile, "No such compile option"): probed once, by compiling a
    one-operation program for the CPU with them."""
    import jax
    import numpy as np
    x = jax.device_put(np.float32(0), jax.devices("cpu")[0])
    try:
        jax.jit(lambda v: v + 1).lower(x).compile(compiler_options=dict(CPU_XLA_OPTIONS))
    except jax.errors.JaxRuntimeError:   # XLA names an unknown option
        return ()
    return CPU_XLA_OPTIONS


_PORTABLE = Plan()
# a context variable, so that threads tracing at once each see their own call's plan
_ACTIVE: contextvars.ContextVar[Plan] = contextvars.ContextVar("mjxswarm_plan", default=_PORTABLE)


@contextlib.contextmanager
def active(plan: Plan) -> Iterator[Plan]:
    """Trace the code inside with `plan` (the simulator's jitted entry points do this,
    with the plan a static argument, so each plan has its own compiled program)."""
    if not isinstance(plan, Plan):
        raise TypeError(f"plan must be mjxswarm.Plan, got {type(plan).__name__}")
    token = _ACTIVE.set(plan)
    try:
        yield plan
    finally:
        _ACTIVE.reset(token)


def current() -> Plan:
    """The plan of the call being traced; `Plan()` outside any."""
    return _ACTIVE.get()


# Rough arena-steps per second per device of the planar backend's paper-size arena (5
# robots; docs/performance.md), only to judge whether one call runs long enough to report
# progress inside it; on the low side, so that a call reports too often rather than sits
# silent.
_RATE_ESTIMATE = {"cpu": 1e5}
_RATE_ESTIMATE_ACCEL = 1e8
# The grid's robot-steps per second as a share of the estimate above, on the low side: the
# measured share of the measured 5-robot figure (docs/performance.md, "Swarm size"), times
# how far that figure is above the estimate (docs/sweeps.md, "Progress inside a chunk").
_GRID_SHARE = {"cpu": 0.4}
_GRID_SHARE_ACCEL = 0.4


def _arena_rate(config: Config, platform: str, devices: int) -> float:
    """Rough arena-steps per second of one call (the estimate above), scaled to the
    config's robots per arena: per robot, the all-pairs step costs about n / 5 times the
    5-robot one (the camera and IR look at every robot), the grid a constant share."""
    rate = _RATE_ESTIMATE.get(platform, _RATE_ESTIMATE_ACCEL) * max(1, devices)
    n = config.n_robots
    if n > 5:
        per_robot = (_GRID_SHARE.get(platform, _GRID_SHARE_ACCEL)
                     if default_neighbours(config) == "grid" else 5.0 / n)
        rate *= per_robot * 5.0 / n
    if config.backend == "mjx":
        rate /= 50.0   # contacts and a constraint solver per substep
    return rate


def segments_for(config: Config, batch: int, devices: int = 1, platform: str | None = None,
                 *, every_s: float = 2.0, min_s: float = 5.0, most: int = 32) -> int:
    """How many segments to cut one call's episode loop into, so that a caller can report
    progress inside a long call (one segment per about `every_s` seconds of expected
    work, 1 when the call should take under `min_s` seconds, at most `most`), the
    expected work from a rough rate for the config's robots per arena and backend. A host
    decision made before tracing; the results do not depend on it."""
    if platform is None:
        import jax
        platform = jax.local_devices()[0].platform
    rate = _arena_rate(config, platform, devices)
    expected_s = batch * config.n_steps / rate
    if expected_s < min_s:
        return 1
    return int(min(most, config.n_steps, math.ceil(expected_s / every_s)))


def segment_lengths(n_steps: int, segments: int) -> tuple[int, ...]:
    """Steps of each of about `segments` consecutive parts of an n_steps episode loop.
    Prefers one length that divides n_steps (one compiled program) with between half and
    four times the segments asked for; else equal parts and one shorter remainder."""
    if not isinstance(segments, int) or isinstance(segments, bool) or segments < 1:
        raise ValueError(f"segments={segments!r} is out of range: an integer >= 1")
    if segments == 1 or n_steps <= 1:
        return (n_steps,)
    segments = min(segments, n_steps)
    divisors = [d for d in range(1, n_steps + 1) if n_steps % d == 0
                and segments / 2 <= n_steps // d <= 4 * segments and n_steps // d > 1]
    if divisors:
        d = min(divisors, key=lambda d: (abs(n_steps // d - segments), -d))
        return (d,) * (n_steps // d)
    length = math.ceil(n_steps / segments)
    full, rest = divmod(n_steps, length)
    return (length,) * full + ((rest,) if rest else ())
