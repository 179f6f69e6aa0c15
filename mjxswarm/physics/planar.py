"""Planar differential-drive physics in pure JAX.

Each control step integrates the twist exactly along a circular arc, then resolves
contacts by projection: Jacobi passes that push each overlapping pair of robots apart
along the line of centres (half the overlap each), then clamp bodies inside the walls.
Events are not solid.
"""
from __future__ import annotations

import jax.numpy as jnp

from ..config import Config
from ..controller import twist


def init(config: Config, pose):
    return pose


def resolve_contacts(config: Config, xy):
    """Separate overlapping robots and keep them inside the arena. xy (R, 2) m."""
    r = config.robot_radius
    n = xy.shape[0]
    limit = config.arena_size / 2 - r
    # Fixed direction for coincident centres, antisymmetric so the pair separates.
    idx = jnp.arange(n)
    fallback = jnp.sign(idx[:, None] - idx[None, :]).astype(xy.dtype)[..., None] * jnp.array([1.0, 0.0])
    for _ in range(config.contact_iterations):  # static count of passes, not a loop over robots
        diff = xy[:, None, :] - xy[None, :, :]                                  # (R, R, 2)
        dist = jnp.sqrt(jnp.sum(diff**2, axis=-1))
        normal = jnp.where(dist[..., None] > 1e-9, diff / jnp.maximum(dist, 1e-9)[..., None], fallback)
        overlap = jnp.where(jnp.eye(n, dtype=bool), 0.0, jnp.maximum(2 * r - dist, 0.0))
        xy = xy + jnp.sum(0.5 * overlap[..., None] * normal, axis=1)
        xy = jnp.clip(xy, -limit, limit)
    return xy


def step(config: Config, pose, wheels):
    v, omega = twist(config, wheels)
    dt = config.dt
    h = pose[:, 2]
    turn = omega * dt
    # Exact arc: chord length v*dt*sinc(turn/2) along the mid-step heading.
    chord = v * dt * jnp.sinc(turn / (2 * jnp.pi))
    mid = h + 0.5 * turn
    xy = pose[:, :2] + chord[:, None] * jnp.stack([jnp.cos(mid), jnp.sin(mid)], axis=-1)
    xy = resolve_contacts(config, xy)
    heading = (h + turn + jnp.pi) % (2 * jnp.pi) - jnp.pi
    new = jnp.concatenate([xy, heading[:, None]], axis=-1)
    return new, new
