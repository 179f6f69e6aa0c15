"""Differential-drive kinematics shared by the physics backends."""
from __future__ import annotations

import math

import jax

from ..config import Config


def twist(config: Config, wheels: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Forward speed v (m/s) and turn rate omega (rad/s, CCW) from wheels (R, 2) in steps/s."""
    rim = wheels * (2 * math.pi / 1000.0) * config.wheel_radius                # (R, 2) m/s
    v = 0.5 * (rim[:, 0] + rim[:, 1])
    omega = (rim[:, 1] - rim[:, 0]) / config.axle
    return v, omega
