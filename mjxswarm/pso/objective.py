"""The tuning objective: the simulator's metrics of a batch of settings, scalarised.

`evaluate_rows` runs every row (E settings) in one batched `simulate` call; `score` is
the weighted sum of normalised metrics (maximised); `fitness` is what the swarm
minimises (-score, or the negated metric pair in Pareto mode); `cannot_rank` says when
an iteration's evaluations are too coarse to rank the rows (episodes too short).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..sim import simulate
from .tunespec import METRICS, TuneSpec


def score(spec: TuneSpec, metrics: dict) -> np.ndarray:
    """Weighted sum of normalised metrics, sum_m weight_m * metric_m / scale_m (maximised)."""
    return sum(spec.weights[m] * np.asarray(metrics[m], np.float64) / spec.scales[m]
               for m in METRICS)


def fitness(spec: TuneSpec, means: dict) -> np.ndarray:
    """What the swarm minimises, from per-row metric means: -score (E,) in weighted mode,
    (-N/T, -(1 - d/N)) (E, 2) in Pareto mode."""
    if spec.mode == "pareto":
        return -np.stack([np.asarray(means[m], np.float64) for m in METRICS], axis=1)
    return -score(spec, means)


def evaluate_rows(spec: TuneSpec, values: np.ndarray, setting_ids: np.ndarray, runs: int,
                  batch: int | None = None) -> tuple[pd.DataFrame, dict]:
    """All rows (E, D) of searched values in one simulate call, runs each (batch: episodes
    per compiled call, see `simulate`). Returns the run table and per-row means
    {metric: (E,)} in row order."""
    df = simulate(spec.config, spec.space.params(values), runs=runs, seed=spec.seed,
                  settings=setting_ids, batch=batch)
    means = df.groupby("setting", sort=False)[list(METRICS)].mean().reindex(setting_ids)
    return df, {m: means[m].to_numpy(np.float64) for m in METRICS}


# Below this median of tasks per episode, N/T takes only a few values (0, 1, 2 tasks in
# horizon_s) and two settings' means differ by the noise of a count that small.
MIN_TASKS_PER_RUN = 3


class FlatObjectiveWarning(UserWarning):
    """The tuning objective cannot rank the settings it evaluated (episodes too short)."""


def cannot_rank(spec: TuneSpec, runs: pd.DataFrame, means: dict) -> str | None:
    """Why one iteration's evaluations cannot rank its rows, or None: every row's
    fitness equal, or a median below MIN_TASKS_PER_RUN tasks per episode (runs: the
    run table of `evaluate_rows`, one row per episode with its `tasks`)."""
    fit = fitness(spec, means)
    median = float(np.median(runs["tasks"].to_numpy(np.float64)))
    reasons = []
    if fit.size > 1 and np.all(fit == fit.flat[0]):
        reasons.append(f"all {fit.shape[0]} evaluated settings scored the same")
    if median < MIN_TASKS_PER_RUN:
        reasons.append(f"the median episode completed {median:g} task(s) in "
                       f"horizon_s = {spec.config.horizon_s:g} s (fewer than "
                       f"{MIN_TASKS_PER_RUN})")
    if not reasons:
        return None
    return (f"pso {spec.name}: the objective cannot rank the settings: "
            + " and ".join(reasons) + "; the swarm is steered by noise. Lengthen "
            "[config] horizon_s (the paper's episodes are 180 s) or raise runs.")


class SimulatorObjective:
    """The tuning file's objective as a plain batched function, for any optimiser:
    f(u (E, D) coordinates of `spec.space`) -> (E,) -score (minimised; in Pareto mode
    the file's weights scalarise the two metrics). Every call simulates `runs` fresh
    runs per row (setting ids count on from `first_setting`, so no two evaluations share
    run keys). Attributes: evaluations (rows so far), episodes (runs so far), bounds
    (lower (D,), upper (D,)) of the coordinates. Coordinates outside the box are clipped.
    `spec.space.decode(u)` turns a result into parameter values. docs/pso.md has recipes
    for optuna, evosax and pyswarms."""

    def __init__(self, spec: TuneSpec, runs: int | None = None, *, first_setting: int = 0,
                 batch: int | None = None) -> None:
        self.spec = spec
        self.runs = int(spec.runs if runs is None else runs)
        if self.runs < 1:
            raise ValueError(f"runs={runs!r} is out of range: allowed an integer >= 1")
        self.batch = batch
        self.next_setting = int(first_setting)
        self.evaluations = 0
        self.episodes = 0
        lo, hi = spec.space.bounds
        self.bounds = (np.asarray(lo, np.float64), np.asarray(hi, np.float64))

    def __call__(self, u) -> np.ndarray:
        u = np.atleast_2d(np.asarray(u, np.float64))
        if u.ndim != 2 or u.shape[1] != len(self.spec.space.dims):
            raise ValueError(f"positions of shape {u.shape}: allowed (E, "
                             f"{len(self.spec.space.dims)}), one column per searched field "
                             f"({', '.join(self.spec.space.names)})")
        u = np.clip(u, *self.bounds)
        ids = self.next_setting + np.arange(len(u))
        self.next_setting += len(u)
        _, means = evaluate_rows(self.spec, self.spec.space.decode(u), ids, self.runs,
                                 batch=self.batch)
        self.evaluations += len(u)
        self.episodes += len(u) * self.runs
        return -score(self.spec, means)
