"""Camera row and IR proximity readings, computed analytically (no rendering).

Camera: the analysed row of the pinhole camera is a fan of `camera_width` rays in the
horizontal plane; a pixel's label is the colour of the nearest event cylinder its ray
hits, or -1 when it hits nothing or a (grey) robot first. The row sits above the optical
axis, so its rays climb slowly: an object is hit only where the ray is still below the
object's top (robots are 0.045 m tall: they occlude only within about 1 m).
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .config import IR_HEADINGS, IR_LUT_DISTANCE, IR_LUT_VALUE, Config
from .geometry import ray_circle_distance, ray_wall_distance, wrap_angle


def focal_px(config: Config) -> float:
    """Pinhole focal length in pixels (square pixels)."""
    return (config.camera_width / 2) / math.tan(config.camera_fov / 2)


def pixel_angles(config: Config) -> np.ndarray:
    """(W,) ray angle of each pixel column's centre relative to the heading (rad, CCW);
    pixel 0 is the left edge of the image, so its angle is positive."""
    u = config.camera_width / 2 - (np.arange(config.camera_width) + 0.5)
    return np.arctan(u / focal_px(config)).astype(np.float32)


def _row_climb(config: Config) -> np.ndarray:
    """(W,) height gained by each pixel's ray per metre of horizontal travel."""
    f = focal_px(config)
    v = config.camera_height / 2 - (config.camera_row + 0.5)  # rows above the optical axis
    u = config.camera_width / 2 - (np.arange(config.camera_width) + 0.5)
    return (v / f / np.sqrt(1 + (u / f) ** 2)).astype(np.float32)


def camera_origin(config: Config, pose):
    """(..., 2) camera position for poses (..., 3)."""
    return pose[..., :2] + config.camera_offset * jnp.stack(
        [jnp.cos(pose[..., 2]), jnp.sin(pose[..., 2])], axis=-1)


def camera_row(config: Config, pose, robots_xy, events_xy, events_colour):
    """Labels of the analysed camera row for one observing robot.

    pose: (3,) x, y (m), heading (rad, CCW from +x); robots_xy: (R, 2) all robots'
    centres (entries within one body radius of the observer are the observer itself and
    are ignored); events_xy: (M, 2); events_colour: (M,) 0 red, 1 green, 2 blue.
    Returns (W,) int32: colour per pixel, -1 where none; pixel 0 at the image's left.
    """
    pose = jnp.asarray(pose, jnp.float32)
    robots_xy = jnp.asarray(robots_xy, jnp.float32)
    events_xy = jnp.asarray(events_xy, jnp.float32)
    origin = camera_origin(config, pose)
    angles = pose[2] + jnp.asarray(pixel_angles(config))                      # (W,)
    climb = jnp.asarray(_row_climb(config))[:, None]                            # (W, 1)

    def depth(centres, radius, height):
        t = ray_circle_distance(origin, angles, centres, radius)                # (W, K)
        z = config.camera_z + t * climb
        return jnp.where((z <= height) & (z >= 0.0), t, jnp.inf)

    event_t = depth(events_xy, config.event_radius, config.event_height)       # (W, M)
    robot_t = depth(robots_xy, config.robot_radius, config.robot_height)       # (W, R)
    is_self = jnp.sum((robots_xy - pose[:2]) ** 2, axis=-1) < config.robot_radius ** 2
    robot_t = jnp.where(is_self[None, :], jnp.inf, robot_t)
    nearest_event = jnp.argmin(event_t, axis=1)                                 # (W,)
    event_depth = jnp.min(event_t, axis=1)
    robot_depth = jnp.min(robot_t, axis=1, initial=jnp.inf)
    seen = jnp.isfinite(event_depth) & (event_depth <= robot_depth)
    colour = jnp.asarray(events_colour, jnp.int32)[nearest_event]
    return jnp.where(seen, colour, -1).astype(jnp.int32)


def stimuli(row, n_colours: int = 3):
    """Per colour, the largest run of consecutive pixels and its centre pixel.

    row: (W,) labels (-1 none). Returns (size (C,) float32 px, centre (C,) float32 pixel
    index; the image centre (W-1)/2 where the colour is absent). Ties: leftmost run.
    Uses a prefix max (no sequential loop over pixels): run length at pixel j is j minus
    the index of the last pixel before it that is not of the colour.
    """
    row = jnp.asarray(row)
    w = row.shape[-1]
    idx = jnp.arange(w)
    mask = row[..., None, :] == jnp.arange(n_colours)[:, None]                 # (..., C, W)
    last_gap = jax.lax.cummax(jnp.where(mask, -1, idx), axis=mask.ndim - 1)
    run = jnp.where(mask, idx - last_gap, 0)
    size = jnp.max(run, axis=-1)
    end = jnp.argmax(run, axis=-1)
    centre = jnp.where(size > 0, end - (size - 1) / 2.0, (w - 1) / 2.0)
    return size.astype(jnp.float32), centre.astype(jnp.float32)


def interval_stimuli(config: Config, pose, events_xy, events_colour):
    """Cheaper camera: per colour, the angular width (in pixels, clipped to the field of
    view) of the nearest event of that colour that overlaps the view; no occlusion.
    Same outputs as `stimuli(camera_row(...))`."""
    f = focal_px(config)
    w = config.camera_width
    half = config.camera_fov / 2
    origin = camera_origin(config, pose)
    rel = events_xy - origin                                                    # (M, 2)
    dist = jnp.sqrt(jnp.sum(rel**2, axis=-1))
    bearing = wrap_angle(jnp.arctan2(rel[:, 1], rel[:, 0]) - pose[2])
    halfwidth = jnp.arcsin(jnp.clip(config.event_radius / jnp.maximum(dist, 1e-9), 0.0, 1.0))
    # Clip to just outside the view so tan() stays finite, then map to image coordinates.
    a_left = jnp.clip(bearing + halfwidth, -half - 0.01, half + 0.01)
    a_right = jnp.clip(bearing - halfwidth, -half - 0.01, half + 0.01)
    p_left = jnp.clip(w / 2 - f * jnp.tan(a_left), 0.0, w)       # continuous, 0 = left edge
    p_right = jnp.clip(w / 2 - f * jnp.tan(a_right), 0.0, w)
    first = jnp.ceil(p_left - 0.5)                               # first pixel centre inside
    last = jnp.ceil(p_right - 0.5) - 1                           # last pixel centre inside
    count = jnp.maximum(last - first + 1, 0.0)
    count = jnp.where(dist < config.event_radius, w, count)       # camera inside the event
    first = jnp.where(dist < config.event_radius, 0.0, first)
    colours = jnp.arange(config.n_colours)[:, None]
    candidate = (jnp.asarray(events_colour)[None, :] == colours) & (count[None, :] > 0)
    key = jnp.where(candidate, dist[None, :], jnp.inf)                         # (C, M)
    pick = jnp.argmin(key, axis=1)
    found = jnp.isfinite(jnp.min(key, axis=1))
    size = jnp.where(found, count[pick], 0.0)
    centre = jnp.where(found, first[pick] + (size - 1) / 2.0, (w - 1) / 2.0)
    return size.astype(jnp.float32), centre.astype(jnp.float32)


def all_stimuli(config: Config, poses, events_xy, events_colour):
    """Camera stimuli of every robot: (size (R, C), centre (R, C))."""
    if config.camera == "interval":
        return jax.vmap(lambda p: interval_stimuli(config, p, events_xy, events_colour))(poses)
    rows = jax.vmap(lambda p: camera_row(config, p, poses[:, :2], events_xy, events_colour))(poses)
    return stimuli(rows, config.n_colours)


def ir_readings(config: Config, poses):
    """(R, 8) IR values of every robot through the Webots look-up table (linear
    interpolation, clamped at its ends). Sensors sit on the body's rim, one ray each, and
    see other robots and the walls, not events."""
    n = poses.shape[0]
    heads = jnp.asarray(IR_HEADINGS, jnp.float32)
    angle = poses[:, 2:3] + heads                                               # (R, 8)
    origin = poses[:, None, :2] + config.robot_radius * jnp.stack(
        [jnp.cos(angle), jnp.sin(angle)], axis=-1)                              # (R, 8, 2)
    to_robots = ray_circle_distance(origin, angle, poses[:, :2], config.robot_radius)  # (R,8,R)
    own = jnp.eye(n, dtype=bool)[:, None, :]
    to_robots = jnp.where(own, jnp.inf, to_robots)
    to_wall = ray_wall_distance(origin, angle, config.arena_size / 2)
    dist = jnp.minimum(jnp.min(to_robots, axis=-1), to_wall)
    return jnp.interp(dist, jnp.asarray(IR_LUT_DISTANCE, jnp.float32),
                      jnp.asarray(IR_LUT_VALUE, jnp.float32))
