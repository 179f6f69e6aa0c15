"""Differential-drive kinematics shared by the physics backends."""
from __future__ import annotations

import math

import jax

from ..config import Config, Params


def twist(config: Config, wheels: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Forward speed v (m/s) and turn rate omega (rad/s, CCW) from wheels (R, 2) in steps/s."""
    rim = wheels * (2 * math.pi / 1000.0) * config.wheel_radius                # (R, 2) m/s
    v = 0.5 * (rim[:, 0] + rim[:, 1])
    omega = (rim[:, 1] - rim[:, 0]) / config.axle
    return v, omega


def slip(config: Config, params: Params, wheels: jax.Array, key: jax.Array) -> jax.Array:
    """The wheel speeds the ground takes, (R, 2) steps/s: with Config.wheel_noise = "slip"
    each wheel's commanded speed times U(1 - s, 1 + s), s = params.wheel_slip, drawn anew
    every step (Webots' kinematic mode, DifferentialWheels.slipNoise); else unchanged."""
    if config.wheel_noise != "slip":
        return wheels
    return wheels * (1.0 + params.wheel_slip * jax.random.uniform(
        key, wheels.shape, minval=-1.0, maxval=1.0))
