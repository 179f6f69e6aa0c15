"""Ray, circle and wall maths shared by the camera and the IR sensors (planar, metres, rad)."""
from __future__ import annotations

import jax
import jax.numpy as jnp


def wrap_angle(a: jax.Array) -> jax.Array:
    """Angle(s) wrapped to [-pi, pi)."""
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def ray_circle_distance(origin: tuple, direction: tuple, centres: jax.Array,
                        radius: jax.Array) -> jax.Array:
    """Distance along rays to the first crossing of circles; inf where a ray misses.

    origin: a pair (ox, oy) of ray origins' coordinates, each (...); direction: a pair
    (ux, uy) of unit-vector components, each (...) (rotate constant directions rather
    than take cos/sin of many angles); centres: (K, 2); radius: scalar or (K,). Returns
    (..., K) in metres. A ray that starts inside a circle hits it at distance 0.
    """
    # Components as separate arrays: XLA's CPU backend runs sums over size-2 axes as slow
    # calls, and on GPUs stacking and slicing them costs a kernel of its own.
    ux, uy = direction
    return ray_circle_crossing(origin[0][..., None], origin[1][..., None], ux[..., None],
                               uy[..., None], centres[:, 0], centres[:, 1], radius)


def ray_circle_crossing(ox: jax.Array, oy: jax.Array, dx: jax.Array, dy: jax.Array,
                        cx: jax.Array, cy: jax.Array, radius: jax.Array) -> jax.Array:
    """`ray_circle_distance` with every argument broadcast together, in any layout: rays
    from (ox, oy) along unit vectors (dx, dy) to circles centred at (cx, cy) with
    `radius` (m); distance (m), inf where a ray misses, 0 from inside."""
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


def ray_wall_distance(origin: tuple, direction: tuple, half_size: float) -> jax.Array:
    """Distance along rays from inside the square [-h, h]^2 to its walls. origin and
    direction as for `ray_circle_distance`."""
    c, s = direction
    # A zero component never reaches that pair of walls: divide by a tiny number instead.
    c = jnp.where(jnp.abs(c) < 1e-9, 1e-9, c)
    s = jnp.where(jnp.abs(s) < 1e-9, 1e-9, s)
    tx = (jnp.sign(c) * half_size - origin[0]) / c
    ty = (jnp.sign(s) * half_size - origin[1]) / s
    return jnp.maximum(jnp.minimum(tx, ty), 0.0)
