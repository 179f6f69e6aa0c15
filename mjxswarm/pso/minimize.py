"""`minimize` and `minimize_pareto`: the ask/tell swarm driven over any vectorised objective.

The objective runs in Python between jitted ask and tell, so it may be anything that maps
positions (E, D) to fitness (E,) (or (E, M)): a jitted JAX function, NumPy code, a noisy
simulator. Evaluations per iteration: `PSOOptions.rows` (P new positions + the K
re-evaluated contenders). `minimize`'s defaults are the winners of
benchmarks/bench_tuners.py on noisy test functions at equal budget (docs/pso.md).
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import numpy as np

from .core import PSOOptions, PSOState
from . import surrogate
from .driver import Swarm, check_fitness, race

# minimize's swarm defaults (PSOOptions fields); any keyword overrides them
DEFAULTS = dict(topology="fips", inertia=0.7298, reevaluate=True, contenders=5,
                initial="uniform")
FINAL_FRACTION = 0.1      # share of the budget spent on the final race
FINAL_CANDIDATES = 8      # personal bests raced at the end (+ their centroid)
MODEL = (1.0, 0.3, 0.1)   # quadratic fits raced too: to the nearest 100 %, 30 %, 10 % of
                          # all evaluations around the swarm's best (surrogate.py)


class MinimizeResult(NamedTuple):
    """x (D,): chosen position; fun: its estimated fitness (running mean over its
    evaluations, or the final re-evaluation mean); nfev: objective rows evaluated;
    nit: iterations; state: final PSOState; history: (nit,) best estimated fitness
    after each iteration."""
    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    state: PSOState
    history: np.ndarray


class ParetoResult(NamedTuple):
    """x (K, D) and fun (K, M): the archive's non-dominated members; nfev, nit, state."""
    x: np.ndarray
    fun: np.ndarray
    nfev: int
    nit: int
    state: PSOState


def _evaluate(f, x, rows, m):
    return check_fitness(f(x), rows, m, np.shape(x))


def _options(particles, kwargs) -> PSOOptions:
    unknown = sorted(set(kwargs) - {f.name for f in PSOOptions.__dataclass_fields__.values()})
    if unknown:
        raise ValueError(f"unknown option(s) {unknown}: allowed "
                         f"{sorted(PSOOptions.__dataclass_fields__)}")
    return PSOOptions(particles=particles, **kwargs)


def _plan(budget, iterations, final_evaluations, final_fraction, rows):
    """(iterations, final race rows) of a run; exact: iterations * rows + final = budget."""
    def whole(name, v, lo):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < lo:
            raise ValueError(f"{name}={v!r} is out of range: allowed an integer >= {lo}")
        return int(v)
    if not (isinstance(final_fraction, (int, float)) and 0 <= final_fraction < 1):
        raise ValueError(f"final_fraction={final_fraction!r} is out of range: allowed [0, 1)")
    if final_evaluations is not None:
        final_evaluations = whole("final_evaluations", final_evaluations, 0)
    if budget is not None:
        if iterations is not None:
            raise ValueError("give budget or iterations, not both")
        budget = whole("budget", budget, rows + 1)
        final = (round(final_fraction * budget) if final_evaluations is None
                 else final_evaluations)
        iterations = (budget - final) // rows
        if iterations < 1:
            raise ValueError(f"budget={budget} leaves no iteration of {rows} rows after the "
                             f"final race of {final}: allowed a budget >= {rows + final}")
        return iterations, budget - iterations * rows
    iterations = whole("iterations", 100 if iterations is None else iterations, 1)
    if final_evaluations is None:
        final_evaluations = round(final_fraction / (1 - final_fraction) * iterations * rows)
    return iterations, final_evaluations


def minimize(f: Callable, bounds: tuple[Any, Any], *, particles: int = 20,
             budget: int | None = None, iterations: int | None = None, seed: int = 0,
             x0: Any = None, final_evaluations: int | None = None,
             final_fraction: float = FINAL_FRACTION, final_candidates: int = FINAL_CANDIDATES,
             centroid: bool = True, model: tuple = MODEL, callback: Callable[[int, PSOState], Any] | None = None,
             **options: Any) -> MinimizeResult:
    """Minimise a (noisy) vectorised objective f(positions (E, D)) -> fitness (E,) over
    the box bounds = (lower (D,), upper (D,)).

    Budget: `budget` objective evaluations in all (exactly), or `iterations` swarm
    iterations (default 100) plus the final race. The final race spends
    `final_evaluations` rows (default: `final_fraction` = 10 % of the budget) on fresh
    evaluations of the `final_candidates` best distinct personal bests and, with
    `centroid`, of their rank-weighted mean position, by successive halving (`race`);
    and, for each fraction q in `model`, of the minimiser of a least-squares quadratic
    through the q share of all evaluations nearest to the swarm's best (`surrogate`;
    `model=()` for none); the returned `x` is the candidate of best fresh mean and `fun`
    that mean. With final_evaluations=0, `x` is the swarm's best personal best and `fun`
    its running mean.

    options: any `PSOOptions` field (topology, neighbours, informants, inertia,
    cognitive, social, velocity_clamp, boundary, reevaluate, contenders, initial); unset
    ones take `DEFAULTS` (fully informed by the 3/4 of personal bests of lowest mean,
    inertia 0.7298, the 5 contenders of lowest mean re-evaluated each iteration, uniform
    start), then PSOOptions' own. callback(iteration, state) runs after
    every tell.
    """
    model = tuple(model or ())
    if not all(isinstance(q, (int, float)) and not isinstance(q, bool) and 0 < q <= 1
               for q in model):
        raise ValueError(f"model={model!r} is out of range: allowed a sequence of fractions "
                         "in (0, 1] (or () for no model candidate)")
    defaults = {**DEFAULTS, "contenders": min(DEFAULTS["contenders"], particles)}
    opts = _options(particles, {**defaults, **options})
    if opts.objectives != 1:
        raise ValueError(f"objectives={opts.objectives} is out of range: allowed 1 "
                         "(use minimize_pareto for several objectives)")
    iterations, final = _plan(budget, iterations, final_evaluations, final_fraction, opts.rows)
    swarm = Swarm(bounds, opts, seed=seed, x0=x0)
    history = np.empty(iterations)
    seen_x, seen_f = [], []
    for t in range(iterations):
        x = swarm.ask()
        fx = _evaluate(f, x, opts.rows, 1)
        swarm.tell(fx)
        if model:
            seen_x.append(x)
            seen_f.append(fx[:, 0])
        history[t] = float(np.asarray(swarm.state.best_f)[0])
        if callback is not None:
            callback(t, swarm.state)
    x_best, fun = swarm.best()
    nfev = swarm.nfev
    if final > 0 and final_candidates > 0:
        cand = swarm.contenders(int(final_candidates))
        if centroid and len(cand) > 1:
            w = np.log(len(cand) + 1.0) - np.log(np.arange(1, len(cand) + 1))
            mid = np.clip((w / w.sum()) @ cand, np.asarray(swarm.state.lower),
                          np.asarray(swarm.state.upper)).astype(np.float32)
            cand = np.concatenate([cand, mid[None]])
        if model:
            extra = surrogate.model_candidates(
                np.concatenate(seen_x), np.concatenate(seen_f), x_best,
                np.asarray(swarm.state.lower), np.asarray(swarm.state.upper), model)
            if extra:
                cand = np.concatenate([cand, np.array(extra, np.float32)])
        i, means, count = race(lambda x: _evaluate(f, x, len(x), 1), cand, final)
        if count.sum():
            x_best, fun = cand[i], float(means[i])
        nfev += int(count.sum())
    return MinimizeResult(x=np.asarray(x_best), fun=fun, nfev=nfev, nit=iterations,
                          state=swarm.state, history=history)


def minimize_pareto(f: Callable, bounds: tuple[Any, Any], *, objectives: int = 2, particles: int = 20,
                    iterations: int = 100, seed: int = 0, x0: Any = None,
                    **options: Any) -> ParetoResult:
    """MOPSO-CD: approximate the Pareto front of f(positions (E, D)) -> fitness (E, M),
    every objective minimised. Returns the archive's members (at most archive_size)."""
    opts = _options(particles, {**options, "objectives": objectives})
    if opts.objectives < 2:
        raise ValueError(f"objectives={objectives} is out of range: allowed >= 2")
    swarm = Swarm(bounds, opts, seed=seed, x0=x0)
    for _ in range(iterations):
        x = swarm.ask()
        swarm.tell(_evaluate(f, x, opts.rows, opts.objectives))
    state = swarm.state
    valid = np.asarray(state.archive.valid)
    return ParetoResult(x=np.asarray(state.archive.x)[valid], fun=np.asarray(state.archive.f)[valid],
                        nfev=iterations * opts.rows, nit=iterations, state=state)
