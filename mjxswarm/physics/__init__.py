"""Physics backends. Each module offers the same two functions:

    init(config, pose (R, 3)) -> physics state (a pytree)
    step(config, physics, wheels (R, 2) steps/s) -> (physics, pose (R, 3))

advancing one control step of `config.dt`. Physics knows neither policy nor metrics.
"""
from __future__ import annotations

import importlib
from types import ModuleType

from ..config import Config


def backend(config: Config) -> ModuleType:
    """The physics module for `config.backend`."""
    return importlib.import_module(f"{__name__}.{config.backend}")
