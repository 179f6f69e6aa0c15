"""mjxswarm: the response-threshold task-allocation experiment as a batched JAX simulation."""
from . import presets, sensing
from .config import Config, Params
from .sim import evaluate, reset, rollout, run_key, simulate, step

__all__ = ["Config", "Params", "presets", "sensing", "simulate", "rollout", "evaluate",
           "reset", "step", "run_key"]
__version__ = "0.1.0"
