"""Threshold response, colour choice, adaptation and specialisation."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from .config import Config, Params
from .numerics import argmax_first, chain_any, chain_max, first_true, int_sum, materialise


def response_probability(stimulus: jax.Array, threshold: jax.Array, steepness: jax.Array,
                         zero_threshold_responds: bool = False) -> jax.Array:
    """P = s^n / (theta^n + s^n), computed in log space: P = sigmoid(n (ln s - ln theta)).

    Finite for any n > 0 (n = 30, s = 52, theta = 5 gives ~1, never NaN or inf).
    n = inf is the deterministic step P = [s > theta]. A zero stimulus never responds.
    """
    s = jnp.maximum(stimulus, 1e-30)
    th = jnp.maximum(threshold, 1e-30)
    deterministic = jnp.isinf(steepness)
    n = jnp.where(deterministic, 1.0, steepness)
    p = jax.nn.sigmoid(n * (jnp.log(s) - jnp.log(th)))
    p = jnp.where(deterministic, (stimulus > threshold).astype(p.dtype), p)
    p = jnp.where(stimulus > 0, p, 0.0)
    if zero_threshold_responds:   # the reference controller: threshold <= 0 always responds
        p = jnp.where(threshold <= 0, 1.0, p)
    return p


def choose(config: Config, key: jax.Array, probability: jax.Array,
           stimulus: jax.Array) -> jax.Array:
    """(R,) colour each searching robot picks, -1 for none. probability, stimulus: (R, C).

    "unbiased": each colour passes its own draw; the passing colour with the largest
    stimulus wins, ties broken at random. "ordered" (reference controller): one draw u
    per robot, colours tested red, green, blue in turn with u < P(c).
    """
    n, c = probability.shape
    k_draw, k_tie = jax.random.split(key)
    if config.choice == "ordered":
        u = jax.random.uniform(k_draw, (n, 1))
        passed = u < probability
        first = first_true(passed, axis=1)
        return jnp.where(chain_any(passed, axis=1), first, -1).astype(jnp.int32)
    # Reductions over the C colours as chains (numerics.py: no kernel of their own on GPUs)
    # the draw computed once on CPUs (Plan.materialise), not in each consumer of `passed`
    passed = materialise(jax.random.uniform(k_draw, (n, c))) < probability
    score = jnp.where(passed, stimulus, -jnp.inf)
    best = chain_max(score, axis=1)[:, None]
    tied = passed & (score == best)
    tie_break = jnp.where(tied, jax.random.uniform(k_tie, (n, c)), -1.0)
    pick = argmax_first(tie_break, axis=1)
    return jnp.where(chain_any(passed, axis=1), pick, -1).astype(jnp.int32)


def adapt_search(params: Params, thresholds: jax.Array, searching: jax.Array) -> jax.Array:
    """Colour-blind adaptation: thresholds (R, C) fall by delta_theta for each robot that
    stays in search this step (searching (R,) bool), floored at the lost threshold."""
    lowered = jnp.maximum(thresholds - params.delta_theta, params.lost_threshold)
    return jnp.where(searching[:, None] & (params.delta_theta > 0), lowered, thresholds)


def adapt_task(params: Params, thresholds: jax.Array, performed: jax.Array,
               specialised: jax.Array | None = None, floor: bool = True) -> jax.Array:
    """After tasks: performed (R, C) counts of tasks done per robot and colour move every
    colour by +theta_up when adapting (delta_theta > 0); specialised (R, C) counts move the
    colour done by -a and the others by +b. Floored at the lost threshold.

    Config.adapt_on = "credit" passes the events credited this step as both; "fsm" (the
    reference controller) passes the S3 -> S1 transitions and the S2 -> S3 ones;
    specialised defaults to performed. floor=False (Config.spec_floor) leaves thresholds
    unfloored, as the reference controller's committed specialisation did."""
    specialised = performed if specialised is None else specialised
    total = int_sum(performed, axis=1)[:, None]
    spec_total = int_sum(specialised, axis=1)[:, None]
    up = jnp.where(params.delta_theta > 0, params.theta_up, 0.0) * total
    special = params.spec_up * (spec_total - specialised) - params.spec_down * specialised
    changed = thresholds + up + special
    if floor:
        changed = jnp.maximum(changed, params.lost_threshold)
    # Only where a rule moves thresholds: fixed ones (delta_theta = a = b = 0) stay as set,
    # even below the floor.
    moves = (up != 0) | (((params.spec_down > 0) | (params.spec_up > 0)) & (spec_total > 0))
    return jnp.where(((total > 0) | (spec_total > 0)) & moves, changed, thresholds)
