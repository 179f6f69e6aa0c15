"""IR proximity readings, computed analytically: one ray per sensor through the Webots
look-up table."""
from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .config import IR_HEADINGS, IR_LUT_DISTANCE, IR_LUT_VALUE, IR_WORLD_DISTANCE, IR_WORLD_VALUE, Config
from .geometry import ray_circle_distance, ray_wall_distance
from .numerics import chain_min, fold, materialise


def ir_readings(config: Config, poses: jax.Array) -> jax.Array:
    """(R, 8) IR values of every robot through the Webots look-up table (linear
    interpolation, clamped at its ends). Sensors sit on the body's rim, one ray each, and
    see other robots and the walls, not events."""
    n = poses.shape[0]
    # Sensor directions: the constant headings rotated by each robot's heading (two
    # trigonometric calls per robot rather than per sensor).
    c, s = jnp.cos(poses[:, 2:3]), jnp.sin(poses[:, 2:3])                      # (R, 1)
    hc, hs = np.cos(IR_HEADINGS).astype(np.float32), np.sin(IR_HEADINGS).astype(np.float32)
    ux, uy = c * hc - s * hs, s * hc + c * hs                                   # (R, 8)
    origin = (poses[:, 0:1] + config.robot_radius * ux, poses[:, 1:2] + config.robot_radius * uy)  # (R, 8) x 2
    to_robots = ray_circle_distance(origin, (ux, uy), poses[:, :2], config.robot_radius)  # (R,8,R)
    own = jnp.eye(n, dtype=bool)[:, None, :]
    to_robots = jnp.where(own, jnp.inf, to_robots)
    to_wall = ray_wall_distance(origin, (ux, uy), config.arena_size / 2)
    dist = jnp.minimum(chain_min(to_robots, axis=-1), to_wall)
    if config.ir_table == "world":
        return lut_reading(dist, IR_WORLD_DISTANCE, IR_WORLD_VALUE)
    return lut_reading(dist)


def _ray_circle_crossing(ox, oy, dx, dy, cx, cy, radius):
    """`geometry.ray_circle_distance` with every argument broadcast together (any layout):
    rays from (ox, oy) along unit vectors (dx, dy) to circles centred at (cx, cy) with
    `radius` (m); distance (m), inf where a ray misses, 0 from inside. Its operations in
    its order, for the same bits (tests/test_numerics.py compares them)."""
    rx = cx - ox
    ry = cy - oy
    along = rx * dx + ry * dy
    dist2 = rx * rx + ry * ry
    r2 = jnp.asarray(radius) ** 2
    disc = r2 - (dist2 - along**2)
    t = along - jnp.sqrt(jnp.maximum(disc, 0.0))
    inside = dist2 < r2
    hit = (disc >= 0.0) & (t >= 0.0)
    return jnp.where(inside, 0.0, jnp.where(hit, t, jnp.inf))


def batch_minor_readings(config: Config, poses: jax.Array) -> jax.Array:
    """`ir_readings` of B arenas at once with the arena axis last: poses (R, 3, B) ->
    (R, 8, B), the same values (the same operations, laid out as (robot, sensor, other
    robot, arena) so that XLA's CPU loops run over the arenas; execution plan
    "batch_minor", `sensing.ir_readings` under vmap). The minimum over the other robots
    is a static chain (exact in any order)."""
    n = poses.shape[0]
    # once per robot (each consumer would redo them per sensor and robot)
    c, s = materialise(jnp.cos(poses[:, 2:3]), jnp.sin(poses[:, 2:3]))         # (R, 1, B)
    hc = np.cos(IR_HEADINGS).astype(np.float32)[:, None]
    hs = np.sin(IR_HEADINGS).astype(np.float32)[:, None]
    ux, uy = c * hc - s * hs, s * hc + c * hs                                   # (R, 8, B)
    origin = (poses[:, 0:1] + config.robot_radius * ux, poses[:, 1:2] + config.robot_radius * uy)
    to_robots = _ray_circle_crossing(origin[0][:, :, None], origin[1][:, :, None],
                                     ux[:, :, None], uy[:, :, None], poses[None, None, :, 0],
                                     poses[None, None, :, 1], config.robot_radius)  # (R,8,R,B)
    own = np.eye(n, dtype=bool)[:, None, :, None]
    to_robots = jnp.where(own, jnp.inf, to_robots)
    to_wall = ray_wall_distance(origin, (ux, uy), config.arena_size / 2)
    dist = jnp.minimum(fold(jnp.minimum, [to_robots[:, :, j] for j in range(n)]), to_wall)
    if config.ir_table == "world":
        return lut_reading(dist, IR_WORLD_DISTANCE, IR_WORLD_VALUE)
    return lut_reading(dist)


def _table(distance, value):
    d = np.asarray(distance, np.float32)
    v = np.asarray(value, np.float32)
    slope = (np.diff(np.asarray(value, np.float64)) / np.diff(np.asarray(distance, np.float64))
             ).astype(np.float32)
    return d, v, slope


def lut_reading(dist: jax.Array, distance: Sequence[float] = IR_LUT_DISTANCE,
                value: Sequence[float] = IR_LUT_VALUE) -> jax.Array:
    """Webots look-up table by linear interpolation, clamped at both ends. dist in m;
    the table's knots `distance` (m) and readings `value` (default DESIGN.md's e-puck table).
    One multiply-add on the segment the distance falls in, chosen by a chain of selects
    over the knots passed: no float reduction (the same bits for any batch), no search
    and no gather (each a kernel of its own on a GPU)."""
    lut_d, lut_v, lut_slope = _table(distance, value)
    d = jnp.clip(dist, 0.0, lut_d[-1])
    out = lut_v[0] + lut_slope[0] * (d - lut_d[0])
    for k in range(1, len(lut_slope)):
        out = jnp.where(d >= lut_d[k], lut_v[k] + lut_slope[k] * (d - lut_d[k]), out)
    return out
