"""Noise-resistant particle swarm optimisation over the experiment's parameters.

Core (pure JAX, evosax shape): `init`, `ask`, `tell`, `PSOState`, `PSOOptions`;
`minimize` / `minimize_pareto` for any vectorised objective; the Pareto archive in
`archive`. The tuning driver behind `python -m mjxswarm.pso FILE` is `tune.run`.
See docs/pso.md.
"""
from . import archive
from .archive import Archive
from .core import PSOOptions, PSOState, ask, init, state_from_arrays, state_to_arrays, tell
from .minimize import MinimizeResult, ParetoResult, init_key, iteration_key, minimize, minimize_pareto

__all__ = ["Archive", "MinimizeResult", "PSOOptions", "PSOState", "ParetoResult", "archive",
           "ask", "init", "init_key", "iteration_key", "minimize", "minimize_pareto",
           "state_from_arrays", "state_to_arrays", "tell"]
