"""IR proximity readings, computed analytically: one ray per sensor through the Webots
look-up table."""
from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .config import IR_HEADINGS, IR_LUT_DISTANCE, IR_LUT_VALUE, IR_WORLD_DISTANCE, IR_WORLD_VALUE, Config
from .geometry import ray_circle_distance, ray_wall_distance
from .numerics import chain_min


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
