"""Events (tasks): processing, completion, credit and respawn."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from .config import Config


def spawn(config: Config, key, shape=()):
    """Uniform positions (..., 2) inside the arena and uniform colours (...)."""
    # One draw of 3 words per event (x, y, colour): this runs every step for every event.
    bits = jax.random.bits(key, shape + (3,), jnp.uint32)
    half = config.arena_size / 2 - config.event_radius
    # 24 high bits -> uniform in [0, 1), as jax.random.uniform does with the mantissa.
    unit = (bits[..., :2] >> 8).astype(jnp.float32) * (1.0 / (1 << 24))
    xy = (2.0 * unit - 1.0) * half
    # Modulo bias of 2^32 mod C is below 1e-9 for C <= 3.
    colour = (bits[..., 2] % config.n_colours).astype(jnp.int32)
    return xy, colour


def process(config: Config, params, key, positions, events_xy, events_colour, events_work):
    """One control step of event processing.

    An event loses `work_per_step` in each step with at least one robot in contact (more
    robots are not faster). A finished event is credited to the nearest robot in contact
    and respawns at a uniform position with a uniform colour and full work.
    positions (R, 2). Returns (events_xy, events_colour, events_work, processed (R, C)
    counts credited this step, completed () count).
    """
    d2 = jnp.sum((positions[:, None, :] - events_xy[None, :, :]) ** 2, axis=-1)   # (R, M)
    contact = d2 < config.contact_distance**2
    touched = jnp.any(contact, axis=0)                                            # (M,)
    work = events_work - jnp.where(touched, params.work_per_step, 0.0)
    done = touched & (work <= 1e-6)
    worker = jnp.argmin(jnp.where(contact, d2, jnp.inf), axis=0)                  # (M,)
    n_robots = positions.shape[0]
    credit = (worker[None, :] == jnp.arange(n_robots)[:, None]) & done[None, :]   # (R, M)
    colour_1h = events_colour[:, None] == jnp.arange(config.n_colours)            # (M, C)
    # A broadcast sum, not an integer matmul (slow on GPU).
    processed = jnp.sum(credit[:, :, None] & colour_1h[None], axis=1, dtype=jnp.int32)  # (R, C)
    new_xy, new_colour = spawn(config, key, events_colour.shape)
    events_xy = jnp.where(done[:, None], new_xy, events_xy)
    events_colour = jnp.where(done, new_colour, events_colour)
    work = jnp.where(done, 1.0, work)
    return events_xy, events_colour, work, processed, jnp.sum(done).astype(jnp.int32)
