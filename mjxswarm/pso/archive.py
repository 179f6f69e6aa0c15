"""Pareto archive for multi-objective PSO (MOPSO-CD, Raquel & Naval 2005).

Everything is minimised. An archive is a fixed-capacity set of A slots (so it jits with
static shapes): positions (A, D), fitness (A, M), evaluation counts (A,) and a validity
mask (A,). Only mutually non-dominated points are valid; when more than A qualify, the
most crowded one (smallest crowding distance) is dropped, one at a time, recomputing
the distances after each removal so the kept set stays evenly spread.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Archive(NamedTuple):
    """A fixed-capacity Pareto archive (A slots, D dimensions, M objectives)."""
    x: jax.Array       # (A, D) positions
    f: jax.Array       # (A, M) fitness (minimised); +inf in empty slots
    n: jax.Array       # (A,) int32 evaluations averaged into f
    valid: jax.Array   # (A,) bool  slot holds a member


def empty(capacity: int, dims: int, objectives: int) -> Archive:
    """An archive with `capacity` empty slots."""
    return Archive(x=jnp.zeros((capacity, dims), jnp.float32),
                   f=jnp.full((capacity, objectives), jnp.inf, jnp.float32),
                   n=jnp.zeros((capacity,), jnp.int32),
                   valid=jnp.zeros((capacity,), bool))


def dominates(fa, fb):
    """fa dominates fb (minimisation): no worse in every objective, better in one.
    fa, fb: (..., M) broadcastable; returns (...) bool."""
    return jnp.all(fa <= fb, axis=-1) & jnp.any(fa < fb, axis=-1)


def non_dominated(f, valid):
    """(N,) bool: valid rows of f (N, M) that no other valid row dominates."""
    dom = dominates(f[None, :, :], f[:, None, :])       # (N, N): [i, j] = j dominates i
    dominated = jnp.any(dom & valid[None, :], axis=1)
    return valid & ~dominated


def crowding_distance(f, valid):
    """(N,) NSGA-II crowding distance of the valid rows of f (N, M); +inf at the
    extremes of every objective, 0 for invalid rows. Each objective's gaps are divided
    by its range over the valid rows, so objectives on different scales count equally."""
    n_rows, n_obj = f.shape
    count = jnp.sum(valid)
    pos = jnp.arange(n_rows)
    dist = jnp.zeros((n_rows,), jnp.float32)
    for m in range(n_obj):  # M is static and small (2)
        v = jnp.where(valid, f[:, m], jnp.inf)
        order = jnp.argsort(v)                           # valid rows first, ascending
        sv = v[order]
        lo = sv[0]
        hi = sv[jnp.maximum(count - 1, 0)]
        span = jnp.maximum(hi - lo, 1e-12)
        prev = jnp.concatenate([sv[:1], sv[:-1]])
        nxt = jnp.concatenate([sv[1:], sv[-1:]])
        gap = (nxt - prev) / span
        edge = (pos == 0) | (pos == count - 1)
        gap = jnp.where(edge, jnp.inf, gap)
        gap = jnp.where(pos < count, gap, 0.0)           # also hides inf - inf of empty rows
        dist = dist.at[order].add(gap)
    return jnp.where(valid, dist, 0.0)


def update(archive: Archive, x, f, n, valid) -> Archive:
    """Merge candidates (x (K, D), f (K, M), n (K,), valid (K,)) into the archive.

    Archive members whose position equals a candidate's are replaced by that candidate
    (a personal best re-evaluated since it entered keeps one, fresher, entry). The merged
    set is filtered to its non-dominated rows and pruned by crowding distance to the
    archive's capacity. Pure; jit-able.
    """
    cap = archive.x.shape[0]
    same = jnp.all(archive.x[:, None, :] == x[None, :, :], axis=-1) & valid[None, :]
    stale = jnp.any(same, axis=1)                                    # (A,)
    cx = jnp.concatenate([archive.x, x])
    cf = jnp.concatenate([archive.f, f])
    cn = jnp.concatenate([archive.n, n.astype(jnp.int32)])
    cv = jnp.concatenate([archive.valid & ~stale, valid])
    # identical candidates (same x, e.g. two particles sharing a personal best): keep one
    k = cx.shape[0]
    dup = jnp.all(cx[:, None, :] == cx[None, :, :], axis=-1)
    earlier = jnp.arange(k)[None, :] < jnp.arange(k)[:, None]
    cv = cv & ~jnp.any(dup & earlier & cv[None, :], axis=1)
    keep = non_dominated(cf, cv)

    def drop_most_crowded(_, keep):
        over = jnp.sum(keep) > cap
        cd = crowding_distance(cf, keep)
        worst = jnp.argmin(jnp.where(keep, cd, jnp.inf))
        return jnp.where(over, keep.at[worst].set(False), keep)

    keep = jax.lax.fori_loop(0, k - cap, drop_most_crowded, keep)
    idx = jnp.argsort(~keep, stable=True)[:cap]      # kept rows first, in their order
    kv = keep[idx]
    return Archive(x=jnp.where(kv[:, None], cx[idx], 0.0),
                   f=jnp.where(kv[:, None], cf[idx], jnp.inf),
                   n=jnp.where(kv, cn[idx], 0),
                   valid=kv)


def tournament_leaders(key, archive: Archive, count: int):
    """(count,) archive slot per particle, by binary crowding tournament: two members
    drawn uniformly, the less crowded (larger crowding distance) leads. This keeps the
    swarm spread along the front instead of collapsing onto one region of it."""
    k_a, k_b = jax.random.split(key)
    members = jnp.sum(archive.valid)
    order = jnp.argsort(~archive.valid, stable=True)  # valid slots first
    cd = crowding_distance(archive.f, archive.valid)
    size = jnp.maximum(members, 1)
    a = order[jax.random.randint(k_a, (count,), 0, size)]
    b = order[jax.random.randint(k_b, (count,), 0, size)]
    return jnp.where(cd[a] >= cd[b], a, b)
