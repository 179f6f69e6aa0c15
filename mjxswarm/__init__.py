"""mjxswarm: the response-threshold task-allocation experiment as a batched JAX simulation."""
from . import presets, sensing
from .config import Config, Params
from .execution import Plan, plan_for
from .sim import evaluate, evaluate_fn, reset, rollout, rollouts, run_key, simulate, step

__all__ = ["Config", "Params", "Plan", "plan_for", "presets", "sensing", "simulate", "rollout",
           "rollouts", "evaluate", "evaluate_fn", "reset", "step", "run_key"]
__version__ = "0.1.0"
