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
    dx, dy = ux[..., None], uy[..., None]                                      # (..., 1)
    rx = centres[:, 0] - origin[0][..., None]                                  # (..., K)
    ry = centres[:, 1] - origin[1][..., None]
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
