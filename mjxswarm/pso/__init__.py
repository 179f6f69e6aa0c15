"""Noise-resistant particle swarm optimisation over the experiment's parameters.

Core (pure JAX, evosax shape): `init`, `ask`, `tell`, `PSOState`, `PSOOptions`; the
host-side ask/tell driver `Swarm` and the final `race` (driver.py), shared by
`minimize` / `minimize_pareto` (any vectorised objective) and by `tune.run`, the
simulator tuning behind `python -m mjxswarm.pso FILE`; the Pareto archive in `archive`.
See docs/pso.md.
"""
from . import archive
from .archive import Archive
from .core import PSOOptions, PSOState, ask, init, state_from_arrays, state_to_arrays, tell
from .driver import Swarm, init_key, iteration_key, race
from .minimize import MinimizeResult, ParetoResult, minimize, minimize_pareto
from .objective import SimulatorObjective

__all__ = ["Archive", "MinimizeResult", "PSOOptions", "PSOState", "ParetoResult", "SimulatorObjective", "Swarm",
           "archive", "ask", "init", "init_key", "iteration_key", "minimize", "minimize_pareto",
           "race", "state_from_arrays", "state_to_arrays", "tell"]
