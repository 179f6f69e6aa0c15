"""The ask/tell driver shared by `minimize` and the simulator tuning (`tune.run`).

    swarm = Swarm(bounds, options, seed=seed)        # or Swarm.resume(state, options, seed)
    while swarm.iteration < iterations:
        x = swarm.ask()                              # (E, D) float32 positions, NumPy
        swarm.tell(fitness_of(x))                    # (E,) or (E, M)

The swarm's randomness is a pure function of (seed, iteration) (`iteration_key`), so a
driver rebuilt from a checkpointed state draws exactly what the uninterrupted one did.
`race` is the final selection of `minimize`: successive halving over candidates on fresh
evaluations only, so the returned point is the best *re-evaluated* mean rather than the
luckiest single draw.
"""
from __future__ import annotations

import functools
import math
from typing import Any, Callable

import jax
import numpy as np

from . import core
from .core import PSOOptions, PSOState


def iteration_key(seed: int, iteration: int) -> jax.Array:
    """The PRNG key of `ask` at `iteration`: a pure function of (seed, iteration), so a
    resumed run draws exactly what the uninterrupted one did."""
    # fold_in(fold_in(PRNGKey(seed), 1), iteration), the same bits, with the seed's stream
    # kept and the last fold compiled once: op by op it took most of an iteration's time
    return _fold_in(_ask_stream(int(seed)), iteration)


@functools.lru_cache(maxsize=64)
def _ask_stream(seed: int) -> jax.Array:
    return jax.random.fold_in(jax.random.PRNGKey(seed), 1)


_fold_in = jax.jit(jax.random.fold_in)


def init_key(seed: int) -> jax.Array:
    """The PRNG key of `init` (stream 0 of the seed, never used by `iteration_key`)."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), 0)


def check_fitness(out, rows: int, m: int, shape_of_x) -> np.ndarray:
    """The objective's output as (rows, m) float64, or a ValueError naming the shapes."""
    out = np.asarray(out, dtype=np.float64)
    want = (rows,) if m == 1 else (rows, m)
    if out.shape != want and not (m == 1 and out.shape == (rows, 1)):
        raise ValueError(f"objective returned shape {out.shape}: expected {want}, one fitness "
                         f"per row of positions {tuple(shape_of_x)}")
    return out.reshape(rows, m)


class Swarm:
    """Host-side ask/tell over `core`: one iteration = `ask()` then `tell(fitness)`.

    Attributes: options, seed, state (the PSOState after the last tell, or after the last
    ask while an iteration is open), before (the state as `ask` left it: positions moved,
    personal bests not yet updated; what a history row describes), nfev (rows told)."""

    def __init__(self, bounds: tuple[Any, Any], options: PSOOptions, *, seed: int = 0,
                 x0: Any = None, state: PSOState | None = None) -> None:
        self.options = options
        self.seed = int(seed)
        if state is None:
            lo, hi = bounds
            state = core.init(init_key(self.seed), lo, hi, options, x0=x0)
        self.state = state
        self.before: PSOState | None = None
        self.nfev = int(state.evaluations)
        self._open = False

    @classmethod
    def resume(cls, state: PSOState, options: PSOOptions, seed: int) -> "Swarm":
        """A driver continuing from a (checkpointed) state."""
        return cls((None, None), options, seed=seed, state=state)

    @property
    def iteration(self) -> int:
        """Completed ask/tell rounds."""
        return int(self.state.iteration)

    def ask(self) -> np.ndarray:
        """(E, D) positions to evaluate: P new positions, then the re-evaluated personal
        bests (`PSOOptions.rows`)."""
        if self._open:
            raise RuntimeError("ask() called twice: tell() the fitness of the last rows first")
        x, self.state = core.ask(iteration_key(self.seed, self.iteration), self.state,
                                 self.options)
        self.before = self.state
        self._open = True
        return np.asarray(x)

    def tell(self, fitness) -> PSOState:
        """Fold the fitness of the rows of the last `ask` in; returns the new state."""
        if not self._open:
            raise RuntimeError("tell() without ask(): ask for positions first")
        rows, m = self.options.rows, self.options.objectives
        f = check_fitness(fitness, rows, m, (rows, self.state.position.shape[1]))
        self.state = core.tell(self.state, f, self.options)
        self.nfev += rows
        self._open = False
        return self.state

    def best(self) -> tuple[np.ndarray, float]:
        """(x, running-mean fitness) of the best personal best (first objective)."""
        return np.asarray(self.state.best_x), float(self.state.best_f[0])

    def contenders(self, k: int) -> np.ndarray:
        """(K', D) distinct personal bests of lowest running mean, best first (K' <= k)."""
        f = np.asarray(self.state.pbest_f[:, 0], np.float64)
        x = np.asarray(self.state.pbest_x)
        out, seen = [], set()
        for i in np.argsort(f, kind="stable"):
            key = x[i].tobytes()
            if key not in seen and np.isfinite(f[i]):
                seen.add(key)
                out.append(x[i])
            if len(out) == k:
                break
        return np.array(out, np.float32).reshape(-1, x.shape[1])


def race(f: Callable, candidates: np.ndarray, evaluations: int) -> tuple[int, np.ndarray, np.ndarray]:
    """Successive halving over candidates (K, D) with `evaluations` fresh rows in all:
    ceil(log2 K) rounds of equal budget; in each, the survivors are evaluated equally
    often and the better half (by the mean of all their fresh draws) goes on.

    Candidates come best first (by the swarm's estimate): when a round has fewer rows
    than survivors, only the first ones run in it. Rows the rounding leaves over go to
    the winner, so exactly `evaluations` rows are used (none when it is 0). Returns (index of the winner, mean of
    each candidate's fresh draws (K,), +inf where none; draws per candidate (K,)). Only draws made here count: the swarm's own estimates carry the
    selection bias of having been picked as the lowest (the winner's curse)."""
    k = len(candidates)
    total = np.zeros(k)
    count = np.zeros(k, np.int64)
    alive = np.arange(k)
    rounds = max(1, min(math.ceil(math.log2(k)), int(evaluations))) if k > 1 else 1
    left = int(evaluations)
    for r in range(rounds):
        per_round = left // (rounds - r)
        if per_round < len(alive):
            # fewer rows than survivors: the first ones (candidates come best first) get one
            alive = alive[: max(1, per_round)]
        each = per_round // len(alive)
        if each < 1:
            break
        x = np.repeat(candidates[alive], each, axis=0)
        fx = check_fitness(f(x), len(x), 1, x.shape)[:, 0].reshape(len(alive), each)
        total[alive] += fx.sum(axis=1)
        count[alive] += each
        left -= len(x)
        means = total[alive] / count[alive]
        order = np.argsort(means, kind="stable")
        alive = alive[order[: max(1, math.ceil(len(alive) / 2))]]
    means = np.where(count > 0, total / np.maximum(count, 1), np.inf)
    # the winner: the lowest mean among the last round's survivors (the most draws)
    winner = int(alive[np.argmin(means[alive])])
    if left > 0 and count.sum() > 0:
        # rows the rounding left over sharpen the winner's estimate: the budget is exact
        x = np.repeat(candidates[winner][None], left, axis=0)
        total[winner] += check_fitness(f(x), left, 1, x.shape)[:, 0].sum()
        count[winner] += left
        means[winner] = total[winner] / count[winner]
    return winner, means, count
