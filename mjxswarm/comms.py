"""Public strategy: emissions, reception, and the stimulus update of eq. (1).

Per control step, `sim.step` calls `hear` while sensing (what each robot hears of
the emissions sent at the end of the previous step), `modulate` for eq. (1), and `emit`
last (what each robot sends for the next step).

Convention (docs/model.md): eq. (1) acts on the normalised stimulus s = sigma / W
(W = camera width in px), so that s and the reception R are both in [0, 1]:
    s_new(c) = s(c) * (1 + beta) - alpha * R(c),   sigma_new = W * max(s_new, 0).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .config import Config, Params
from .numerics import ordered_sum, take_or_zero
from .state import S2, SimState


def _pair_strength(params, positions):
    """Squared distances (R, R) between robots and the normalised signal strength of each
    pair: 1/r^2 (Webots radio) capped at `saturation`, divided by it (1 for close pairs)."""
    dx = positions[:, None, 0] - positions[None, :, 0]
    dy = positions[:, None, 1] - positions[None, :, 1]
    r2 = dx * dx + dy * dy                                                     # (R, R)
    strength = jnp.minimum(1.0 / jnp.maximum(r2, 1e-12), params.saturation) / params.saturation
    return r2, strength


def reception(config: Config, params: Params, positions: jax.Array, emission: jax.Array,
              colour: jax.Array) -> jax.Array:
    """(R, C) normalised reception of each colour at each robot.

    positions (R, 2) m; emission (R,) closeness in [0, 1] sent by robots in S2 (0 = silent);
    colour (R,) the emitted colour. A message from j reaches i when 0 < r_ij <= range; its
    strength 1/r^2 (Webots radio) is capped at `saturation` and divided by it, so a close
    neighbour counts 1; R(c) = min(1, sum_j strength_ij * emission_j [colour_j = c]).
    """
    n = positions.shape[0]
    r2, strength = _pair_strength(params, positions)
    heard = (r2 <= params.comm_range**2) & ~jnp.eye(n, dtype=bool) & (emission[None, :] > 0)
    weight = jnp.where(heard, strength * emission[None, :], 0.0)               # (R, R)
    onehot = (colour[:, None] == jnp.arange(config.n_colours)).astype(jnp.float32)  # (R, C)
    # order-fixed sum over senders: results must not depend on the batch (numerics.py)
    return jnp.minimum(ordered_sum(weight[:, :, None] * onehot[None, :, :], axis=1), 1.0)


def reception_packets(config: Config, params: Params, positions: jax.Array, vectors: jax.Array,
                      packets: jax.Array) -> jax.Array:
    """(R, C) reception as the reference controller computes it (Config.emission = "sticky").

    positions (R, 2) m; vectors (R, C) what each robot sends (its last closeness of every
    colour it chose); packets (R,) how many copies it sends this step (2 in S2, else 1).
    A packet from j counts when 0 < r_ij < range; its strength 1/r^2 is capped at
    `saturation` and divided by it; R(c) = sum of strength * vector[c] over the packets,
    divided by their number when there are more than one. (The controller also stops after
    5 packets per step; with 4 neighbours sending at most 2 each, that cap is ignored.)
    """
    n = positions.shape[0]
    r2, strength = _pair_strength(params, positions)
    heard = (r2 < params.comm_range**2) & ~jnp.eye(n, dtype=bool)
    copies = jnp.where(heard, packets[None, :].astype(jnp.float32), 0.0)       # (R, R)
    weight = copies * strength
    total = ordered_sum(weight[:, :, None] * vectors[None, :, :], axis=1)      # (R, C)
    count = ordered_sum(copies, axis=1)[:, None]                               # (R, 1)
    return jnp.where(count > 1, total / jnp.maximum(count, 1.0), total)


def modulate(config: Config, params: Params, stimulus: jax.Array,
             received: jax.Array) -> jax.Array:
    """Eq. (1) on stimuli (R, C) px with reception (R, C); returns px, never negative.
    With alpha = beta = 0 (private strategies) the stimulus is unchanged."""
    w = config.camera_width
    # W * (sigma / W * (1 + beta) - alpha * R), written so that alpha = beta = 0 returns
    # sigma exactly: sigma / W * W rounds 7 px to 7.0000005, which passes a threshold of 7.
    out = jnp.maximum(stimulus * (1.0 + params.beta) - (params.alpha * w) * received, 0.0)
    if config.stimulus_cap == "camera":   # the reference controller clamps to [0, camera]
        out = jnp.minimum(out, stimulus)
    return out


def hear(config: Config, params: Params, state: SimState) -> jax.Array:
    """(R, C) reception of each colour at each robot of the emissions in `state` (sent at
    the end of the previous step), by Config.emission's rule."""
    if config.emission == "sticky":
        return reception_packets(config, params, state.pose[:, :2], state.emission_colours,
                                 1 + (state.fsm == S2).astype(jnp.int32))
    return reception(config, params, state.pose[:, :2], state.emission, state.chosen)


class Emission(NamedTuple):
    emission: jax.Array           # (R,) closeness sent by robots in S2 (stimulus / W), else 0
    emission_colours: jax.Array   # (R, C) "sticky": each colour's last closeness sent; else (R, 0)


def emit(config: Config, fsm: jax.Array, chosen: jax.Array, chosen_onehot: jax.Array,
         stimulus: jax.Array, previous: jax.Array) -> Emission:
    """What each robot broadcasts for the next step: a robot in S2 (fsm, chosen: the state
    for the next step) sends its chosen colour's camera stimulus / W. "sticky" (the
    reference controller): every robot keeps, per colour, the last closeness it sent for
    it, updated on the colour chosen this step (chosen_onehot (R, C)) and never reset;
    previous (R, C) those of the last step."""
    w = config.camera_width
    emission = jnp.where(fsm == S2, take_or_zero(stimulus, chosen) / w, 0.0)
    if config.emission == "sticky":
        colours = jnp.where(chosen_onehot, stimulus / w, previous)
    else:
        colours = previous
    return Emission(emission=emission, emission_colours=colours)
