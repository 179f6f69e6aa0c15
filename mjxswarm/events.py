"""Events (tasks): processing, completion, credit and respawn."""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .config import Config, Params
from . import neighbours, prng
from .numerics import argmin_first, chain_all, chain_any, first_true, int_sum, materialise, select


# Candidate positions drawn per new event; the first one clear of every robot is used.
SPAWN_CANDIDATES = 4


def _side_coordinate(q, share, half):
    """x of a piecewise-uniform density: a `share` of the mass on [-half, 0), the rest on
    [0, half); q in (0, 1) uniform. share = 0.5 is the uniform density."""
    left = (q / share - 1.0) * half
    right = (q - share) / (1.0 - share) * half
    return jnp.where(q < share, left, right)


def spawn(config: Config, key: jax.Array, robots_xy: jax.Array, shape: tuple = (),
          side_share: float | jax.Array = 0.5,
          near: neighbours.Neighbours | None = None,
          only: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """Positions (..., 2) inside the arena, clear of robots, and uniform colours (...).

    Positions are uniform when side_share = 0.5 (the default, as the paper and the
    reference supervisor); otherwise a share `side_share` of the events lands in the left
    half (x < 0), uniform within each half, for the paper's "tasks massively spawned on
    one side of the arena" (section III.C; Params.spawn_side_share).

    A new event never appears within contact distance of a robot (our choice: it would be
    processed by a robot that never chose it). Rejection sampling without a loop:
    SPAWN_CANDIDATES independent candidates, the first clear one is taken, which is
    exactly uniform on the free area; all are blocked with probability about 0.02^4 for
    the default arena (then the first is taken). Each candidate costs one 32-bit word
    (16 bits per coordinate: 24 um steps), the colour one more. robots_xy (R, 2).
    only (S,) int32 (with `near`, shape (M,)): draw for these events of the M only
    (index M: none; `neighbours.finishing`), the same bits as their rows of the whole
    draw; then the positions (S, 2) and colours (S,).
    """
    # computed once on CPUs (Plan.materialise): else each consumer (the clear test for
    # every robot, the picks of x and y, the colour) redoes the hash
    if only is None:
        bits = prng.bits(key, shape + (SPAWN_CANDIDATES + 1,))   # (prng.bits materialises)
    else:
        bits = materialise(rows_of_bits(key, shape[0], SPAWN_CANDIDATES + 1, only))
    half = config.arena_size / 2 - config.spawn_margin
    cand = bits[..., :SPAWN_CANDIDATES]

    def coordinate(u):                                                         # (..., K) m
        return ((u.astype(jnp.float32) + 0.5) * (2.0 / 65536.0) - 1.0) * half

    x, y = coordinate(cand >> 16), coordinate(cand & 0xFFFF)
    # the uniform draw is kept bit for bit at share 0.5; the skewed one reuses its bits
    share = jnp.clip(jnp.asarray(side_share, jnp.float32), 1e-6, 1.0 - 1e-6)
    q = ((cand >> 16).astype(jnp.float32) + 0.5) * (1.0 / 65536.0)
    x = jnp.where(share == 0.5, x, _side_coordinate(q, share, half))
    # The candidates go in as slices taken in place (lists), not as (..., K) arrays: moving
    # K to the front is a transpose that XLA carries into the random bits' layout, which
    # halved the GPU step (numerics._terms).
    def each(a):
        return [a[..., k] for k in range(SPAWN_CANDIDATES)]

    if config.spawn_clear:   # the first clear candidate, else the first
        if near is None:
            d2 = (x[..., None] - robots_xy[:, 0]) ** 2 + (y[..., None] - robots_xy[:, 1]) ** 2  # (..., K, R)
            clear = chain_all(d2 >= config.contact_distance**2, axis=-1)       # (..., K)
        else:   # over the robots in the grid cells around each candidate (neighbours.py)
            clear = neighbours.clear_of_robots(config, near.layout, near.table, robots_xy, x, y)
        pick = first_true(each(clear))
        xy = jnp.stack([select(each(x), pick), select(each(y), pick)], axis=-1)
    else:   # the reference supervisor: anywhere, robots or not
        xy = jnp.stack([x[..., 0], y[..., 0]], axis=-1)
    # Modulo bias of 2^32 mod C is below 1e-9 for C <= 3.
    colour = (bits[..., SPAWN_CANDIDATES] % config.n_colours).astype(jnp.int32)
    return xy, colour


def rows_of_bits(key: jax.Array, m: int, width: int, rows: jax.Array) -> jax.Array:
    """(S, width) uint32: rows `rows` (S,) of jax.random.bits(key, (m, width)) (rows
    beyond m: anything), hashing only those counters. Partitionable Threefry (JAX's
    default): element (i, j) is the hash of counter (0, i * width + j), its two words
    XORed (`prng`); otherwise the whole draw, then its rows."""
    if not jax.config.jax_threefry_partitionable or m * width >= 2**32:
        return jax.random.bits(key, (m, width), jnp.uint32)[jnp.minimum(rows, m - 1)]
    k = prng.raw(key)
    counter = rows.astype(jnp.uint32)[:, None] * width + jnp.arange(width, dtype=jnp.uint32)
    hi, lo = prng.threefry2x32(k[0], k[1], jnp.zeros_like(counter), counter)
    return hi ^ lo


class EventUpdate(NamedTuple):
    events_xy: jax.Array       # (M, 2) m, after respawns
    events_colour: jax.Array   # (M,)
    events_work: jax.Array     # (M,) work left, 1 for a new event
    processed: jax.Array       # (R, C) events credited to each robot this step, per colour
    completed: jax.Array       # () events finished this step


def process(config: Config, params: Params, key: jax.Array, positions: jax.Array,
            events_xy: jax.Array, events_colour: jax.Array,
            events_work: jax.Array, near: neighbours.Neighbours | None = None) -> EventUpdate:
    """One control step of event processing.

    An event loses `work_per_step` in each step with at least one robot in contact (more
    robots are not faster, as the paper says), or per robot in contact with
    `config.work_per_robot` (as the reference supervisor does). A finished event is credited to the nearest robot in contact
    and respawns at a uniform position clear of the robots, with a uniform colour and
    full work.
    positions (R, 2). Returns an EventUpdate (a tuple: events_xy, events_colour,
    events_work, processed (R, C) counts credited this step, completed () count).
    near: the step's neighbour tables (Plan.neighbours = "grid"; the same results over
    each event's candidate robots), None for all pairs.
    """
    n_robots = positions.shape[0]
    if near is None:   # all pairs: contact (R, M)
        dx = positions[:, None, 0] - events_xy[None, :, 0]
        dy = positions[:, None, 1] - events_xy[None, :, 1]
        d2 = dx * dx + dy * dy
        contact, robots_axis = d2 < config.contact_distance**2, 0
    else:              # each event's candidate robots: contact (M, K)
        contact, d2 = neighbours.contacts(config, positions, events_xy, near.events)
        robots_axis = 1
    touched = chain_any(contact, axis=robots_axis)                                # (M,)
    if config.work_per_robot:   # the reference supervisor: each robot in contact works
        work = events_work - params.work_per_step * int_sum(contact, axis=robots_axis).astype(jnp.float32)
    else:
        work = events_work - jnp.where(touched, params.work_per_step, 0.0)
    done = touched & (work <= 1e-6)
    # credit: the nearest robot in contact, the lowest index among equals; then the respawn
    if near is None:
        _, worker = argmin_first(jnp.where(contact, d2, jnp.inf), axis=0)         # (M,)
        credit = (worker[None, :] == jnp.arange(n_robots)[:, None]) & done[None, :]  # (R, M)
        colour_1h = events_colour[:, None] == jnp.arange(config.n_colours)        # (M, C)
        # Integer counts over the events (exact in any order), not an integer matmul (slow
        # on GPUs).
        processed = int_sum(credit[:, :, None] & colour_1h[None], axis=1)         # (R, C)
        new_xy, new_colour = spawn(config, key, positions, events_colour.shape,
                                   params.spawn_side_share)
    else:
        who = neighbours.worker(contact, d2, near.events)
        processed = neighbours.credit(n_robots, config.n_colours, who, events_colour, done)
        # drawn and placed for the few events finishing now only (the same bits); those
        # beyond the slots stay in place (sim.step counts them: neighbours.respawn_overflow)
        only = neighbours.finishing(near.layout, done)
        xy, colour = spawn(config, key, positions, events_colour.shape,
                           params.spawn_side_share, near=near, only=only)
        new_xy = events_xy.at[only].set(xy, mode="drop")
        new_colour = events_colour.at[only].set(colour, mode="drop")
    events_xy = jnp.where(done[:, None], new_xy, events_xy)
    events_colour = jnp.where(done, new_colour, events_colour)
    work = jnp.where(done, 1.0, work)
    return EventUpdate(events_xy, events_colour, work, processed, int_sum(done))
