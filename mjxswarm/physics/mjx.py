"""MuJoCo MJX physics: rigid bodies with soft contacts on the MJCF in `models/`.

Same interface as `planar`:

    init(config, pose (R, 3)) -> MjxPhysics
    step(config, physics, wheels (R, 2) steps/s) -> (MjxPhysics, pose (R, 3))

Each robot is a body on three planar joints (slide x, slide y, hinge yaw), driven by
three velocity actuators. Every substep (`config.mjx_substeps` per control step of
`config.dt`) turns the controller's twist (v, omega) into the world-frame target
velocity (v cos(yaw), v sin(yaw), omega) at the current yaw, so a free robot follows the
same arc as the planar backend; contacts (robot-robot, robot-wall) are MuJoCo's soft
constraints, solved by MJX's Newton solver. Events are mocap bodies with non-colliding
geoms: physics never moves them (the simulator keeps them in SimState; `render` does).

Physics state fields (R robots):
    qpos (3R,) float32  per robot x (m), y (m), yaw (rad, wrapped to [-pi, pi))
    qvel (3R,) float32  per robot vx, vy (m/s), yaw rate (rad/s)

Only qpos and qvel are carried between control steps (not the whole mjx.Data, whose
contact and constraint buffers are recomputed by every mjx.step anyway): a small scan
carry at 65k arenas. The solver's warm start is kept across the substeps of one
control step and restarts from zero at the next.
"""
from __future__ import annotations

import functools
import math
import string
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .. import _gl
from ..config import Config
from ..execution import Tuning
from .kinematics import twist

ROBOT_MASS = 0.15       # kg, e-puck (issue 4: "about 0.15 kg")
WALL_HEIGHT = 0.08      # m: taller than the highest point row 18 reaches (~0.067 m)
PARK = 10.0             # m: where unused event bodies wait, far outside the arena


# the solver settings live with the other execution choices (execution.py)
TUNING = Tuning()


class MjxPhysics(NamedTuple):
    qpos: jax.Array  # (3R,) x, y (m), yaw (rad) per robot
    qvel: jax.Array  # (3R,) vx, vy (m/s), yaw rate (rad/s) per robot


def _template(name: str) -> string.Template:
    """A template from the installed package mjxswarm.models (wheel or editable), or from
    the models/ folder of a source checkout run without installing (PYTHONPATH=.)."""
    try:
        folder = resources.files("mjxswarm.models")
    except ModuleNotFoundError:
        folder = Path(__file__).resolve().parents[2] / "models"
    return string.Template(folder.joinpath(name).read_text())


def _fmt(x: float) -> str:
    return repr(float(x))


def max_geom_pairs(n_robots: int) -> int | None:
    """MJX's broad-phase cap on the robot-robot collision pairs (the MJCF's custom numeric
    `max_geom_pairs`), None where all pairs are fewer.

    MJX tests every pair of colliding geoms: n (n - 1) / 2 robot spheres, each a row of
    the dense constraint Jacobian whatever its distance. With the cap, MJX keeps the
    3 n pairs of nearest spheres (their bounding-sphere distance, exact for spheres) and
    drops the rest before the narrow phase. Equal discs that do not overlap touch at most
    3 n - 6 others in all (a planar "penny graph"), so every pair in contact is kept
    while robots overlap only by the soft contacts' fraction of a millimetre; the pairs
    dropped are apart and carry no force. Walls (planes) are never culled. The 5-robot
    model (10 pairs) has no cap."""
    cap = 3 * n_robots
    return cap if n_robots * (n_robots - 1) // 2 > cap else None


def mjcf(config: Config, tuning: Tuning = TUNING, *, events: bool = True) -> str:
    """The MJCF text of one arena with `config.n_robots` robots and (when `events`)
    `config.n_events` event mocap bodies, from the templates in `models/`; with the
    broad-phase cap `max_geom_pairs` from 8 robots (`max_geom_pairs(n)`)."""
    timestep = config.dt / config.mjx_substeps
    r, half_h = config.robot_radius, config.robot_height / 2
    izz = 0.5 * ROBOT_MASS * r**2                                   # solid cylinder
    ixx = ROBOT_MASS * (3 * r**2 + config.robot_height**2) / 12
    f = (config.camera_width / 2) / math.tan(config.camera_fov / 2)   # focal length (px)
    fovy = math.degrees(2 * math.atan((config.camera_height / 2) / f))
    robot, event, arena = _template("epuck.xml"), _template("event.xml"), _template("arena.xml")
    robots = "".join(robot.substitute(
        i=i, body_half=_fmt(half_h), mass=_fmt(ROBOT_MASS), ixx=_fmt(ixx), izz=_fmt(izz),
        radius=_fmt(r), height=_fmt(config.robot_height),
        marker_z=_fmt(config.robot_height - 0.0004), cam_x=_fmt(config.camera_offset),
        cam_z=_fmt(config.camera_z), fovy=_fmt(fovy), width=config.camera_width,
        height_px=config.camera_height) for i in range(config.n_robots))
    if tuning.collision == "cylinder":
        robots = robots.replace('type="sphere" size="' + _fmt(r) + '"',
                                'type="cylinder" size="' + _fmt(r) + " " + _fmt(half_h) + '"')
    evs = "".join(event.substitute(
        j=j, park_x=_fmt(PARK + 0.1 * j), park_y=_fmt(PARK), radius=_fmt(config.event_radius),
        half_height=_fmt(config.event_height / 2)) for j in range(config.n_events)) if events else ""
    # Velocity servos, dead-beat for one Euler step: kv = inertia / timestep takes a free
    # body to the target velocity in one substep (explicit gain kv*dt/m = 1, mid-way in
    # the stable range (0, 2)).
    actuators = "".join(
        f'    <velocity joint="x{i}" kv="{_fmt(ROBOT_MASS / timestep)}"/>\n'
        f'    <velocity joint="y{i}" kv="{_fmt(ROBOT_MASS / timestep)}"/>\n'
        f'    <velocity joint="yaw{i}" kv="{_fmt(izz / timestep)}"/>\n'
        for i in range(config.n_robots))
    half = config.arena_size / 2
    text = arena.substitute(
        timestep=_fmt(timestep), integrator=tuning.integrator,
        eulerdamp="enable" if tuning.eulerdamp else "disable", iterations=tuning.iterations, ls_iterations=tuning.ls_iterations,
        warmstart="enable" if tuning.warmstart else "disable",
        solref=" ".join(map(_fmt, tuning.solref)), solimp=" ".join(map(_fmt, tuning.solimp)),
        arena=_fmt(config.arena_size), half=_fmt(half), wall_half=_fmt(WALL_HEIGHT / 2),
        top_fovy=_fmt(config.arena_size + 0.04),
        robots=robots, events=evs, actuators=actuators)
    cap = max_geom_pairs(config.n_robots)
    if cap is not None:
        custom = f'  <custom>\n    <numeric name="max_geom_pairs" data="{cap}"/>\n  </custom>\n'
        text = text.replace("</mujoco>", custom + "</mujoco>")
    return text


@functools.lru_cache(maxsize=32)
def mj_model(config: Config, tuning: Tuning = TUNING, events: bool = True):
    """The compiled `mujoco.MjModel` (cached per Config and Tuning)."""
    mujoco = _gl.import_mujoco()
    return mujoco.MjModel.from_xml_string(mjcf(config, tuning, events=events))


@functools.lru_cache(maxsize=32)
def mjx_model(config: Config, tuning: Tuning = TUNING):
    """The physics `mjx.Model` (pure-JAX implementation; cached per Config and Tuning)."""
    _gl.default_gl()
    from mujoco import mjx
    # Concrete arrays even when first asked for inside a jit trace: a cached tracer
    # would leak into the next trace.
    with jax.ensure_compile_time_eval():
        return mjx.put_model(mj_model(config, tuning, tuning.events), impl="jax")


@functools.lru_cache(maxsize=32)
def _data0(config: Config, tuning: Tuning = TUNING):
    _gl.default_gl()
    from mujoco import mjx
    with jax.ensure_compile_time_eval():
        return mjx.make_data(mjx_model(config, tuning))


def init(config: Config, pose: jax.Array, tuning: Tuning = TUNING) -> MjxPhysics:
    """Physics state at rest for robot poses (R, 3): x, y (m), heading (rad)."""
    pose = jnp.asarray(pose, jnp.float32)
    if pose.shape != (config.n_robots, 3):
        raise ValueError(f"pose has shape {pose.shape}: allowed ({config.n_robots}, 3) "
                         "(n_robots, x y heading)")
    return MjxPhysics(qpos=pose.reshape(-1), qvel=jnp.zeros(3 * config.n_robots, jnp.float32))


def _wrap(qpos):
    yaw = qpos[2::3]
    return qpos.at[2::3].set((yaw + jnp.pi) % (2 * jnp.pi) - jnp.pi)


def step(config: Config, physics: MjxPhysics, wheels: jax.Array,
         tuning: Tuning = TUNING) -> tuple[Any, jax.Array]:
    """One control step of `config.dt` in `config.mjx_substeps` mjx.step calls.

    wheels (R, 2) left, right in e-puck steps/s. Returns (MjxPhysics, pose (R, 3)).
    """
    _gl.default_gl()
    from mujoco import mjx
    m = mjx_model(config, tuning)
    v, omega = twist(config, wheels)                                            # (R,), (R,)
    d = _data0(config, tuning).replace(qpos=physics.qpos, qvel=physics.qvel)

    def substep(d, _):
        # Re-aim the translational target at the current yaw so a free robot drives an
        # arc (as the wheels would), not a straight line along the start heading.
        yaw = d.qpos[2::3]
        ctrl = jnp.stack([v * jnp.cos(yaw), v * jnp.sin(yaw), omega], axis=-1).reshape(-1)
        return mjx.step(m, d.replace(ctrl=ctrl.astype(d.ctrl.dtype))), None

    d, _ = jax.lax.scan(substep, d, None, length=config.mjx_substeps, unroll=tuning.unroll)
    qpos = _wrap(d.qpos)
    return MjxPhysics(qpos=qpos, qvel=d.qvel), qpos.reshape(config.n_robots, 3)
