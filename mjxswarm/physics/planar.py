"""Planar differential-drive physics in pure JAX.

Each control step integrates the twist exactly along a circular arc, then resolves
contacts by projection: Jacobi passes that push each overlapping pair of robots apart
along the line of centres (half the overlap each), then clamp bodies inside the walls.
Events are not solid.
"""
from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..config import Config
from .kinematics import twist
from ..numerics import exact_sum, materialise


def init(config: Config, pose: jax.Array) -> Any:
    return pose


def resolve_contacts(config: Config, xy: jax.Array, candidates: jax.Array | None = None
                     ) -> jax.Array:
    """Separate overlapping robots and keep them inside the arena. xy (R, 2) m.
    candidates: (R, K) each robot's neighbour candidates (Plan.neighbours = "grid",
    neighbours.py: the same pushes over those pairs only); None: all pairs."""
    if candidates is not None:
        from ..neighbours import contact_pairs
        return contact_passes(config, xy, *contact_pairs(candidates))
    n = xy.shape[0]
    # Coincident centres get a fixed, antisymmetric direction so the pair separates.
    order = np.sign(np.arange(n)[:, None] - np.arange(n)[None, :]).astype(np.float32)
    return contact_passes(config, xy, lambda v: v[None, :], ~np.eye(n, dtype=bool), order)


def contact_passes(config: Config, xy: jax.Array, partner: Callable[[jax.Array], jax.Array],
                   pair: Any, order: Any) -> jax.Array:
    """The contact projection's Jacobi passes over each robot's K pairs: xy (R, 2) m;
    partner(v (R,)) -> (R, K) (or broadcastable) the value of v at each pair's other robot;
    pair (R, K) bool, which pairs are real; order (R, K), the push direction of coincident
    centres. Returns xy (R, 2) separated and clamped inside the walls."""
    r = config.robot_radius
    limit = config.arena_size / 2 - r
    x, y = xy[:, 0], xy[:, 1]
    for _ in range(config.contact_iterations):  # static count of passes, not a loop over robots
        dx, dy = x[:, None] - partner(x), y[:, None] - partner(y)              # (R, K)
        d2 = dx * dx + dy * dy
        coincident = d2 < 1e-18
        dx = jnp.where(coincident, order * 1e-9, dx)
        d2 = jnp.where(coincident, 1e-18, d2)
        # Each robot of an overlapping pair moves half the overlap along the centre line.
        push = jnp.where(pair, 0.5 * jnp.maximum(2 * r * jax.lax.rsqrt(d2) - 1.0, 0.0), 0.0)
        # Fixed-point sums (60 nm steps): the same bits for any batch and any pair order
        # (numerics.py); measured 1.1e5 vs 9.5e4 arena-steps/s for the ordered float sum on the CPU.
        x = jnp.clip(x + exact_sum(push * dx, axis=1), -limit, limit)
        y = jnp.clip(y + exact_sum(push * dy, axis=1), -limit, limit)
        # computed once per pass on CPUs (Plan.materialise): else each pass redoes the
        # earlier ones for each of its pairs
        x, y = materialise(x, y)
    return jnp.stack([x, y], axis=-1)


def arc(config: Config, pose: jax.Array, wheels: jax.Array,
        dt: float) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Positions (R, 2) m after `dt` s from pose (R, 3) at the wheel speeds (R, 2)
    steps/s, along the exact arc, without contacts; the heading before (R,) and the
    turn (R,) rad."""
    v, omega = twist(config, wheels)
    h = pose[:, 2]
    turn = omega * dt
    # Exact arc: chord length v*dt*sinc(turn/2) along the mid-step heading.
    chord = v * dt * jnp.sinc(turn / (2 * jnp.pi))
    mid = h + 0.5 * turn
    xy = pose[:, :2] + chord[:, None] * jnp.stack([jnp.cos(mid), jnp.sin(mid)], axis=-1)
    return xy, h, turn


def step(config: Config, pose: jax.Array, wheels: jax.Array,
         candidates: jax.Array | None = None) -> tuple[Any, jax.Array]:
    """One control step: wheels (R, 2) steps/s for the whole step, or (S, R, 2) for S
    equal kinematic updates (Config.physics_substeps); contacts resolved once after
    (candidates: the neighbour grid's, as `resolve_contacts`)."""
    if wheels.ndim == 2:
        xy, h, turn = arc(config, pose, wheels, config.dt)
    else:
        xy, h = pose[:, :2], pose[:, 2]
        for k in range(wheels.shape[0] - 1):   # a static count of updates, not a loop over steps
            xy, h, turn = arc(config, jnp.concatenate([xy, h[:, None]], axis=-1), wheels[k],
                              config.dt / wheels.shape[0])
            h = h + turn
        xy, h, turn = arc(config, jnp.concatenate([xy, h[:, None]], axis=-1), wheels[-1],
                          config.dt / wheels.shape[0])
    xy = resolve_contacts(config, xy, candidates)
    heading = (h + turn + jnp.pi) % (2 * jnp.pi) - jnp.pi
    new = jnp.concatenate([xy, heading[:, None]], axis=-1)
    return new, new
