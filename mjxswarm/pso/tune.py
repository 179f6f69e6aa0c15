"""The tuning run behind `python -m mjxswarm.pso`: the swarm over the simulator.

Built on the same ask/tell driver as `minimize` (`driver.Swarm`). Per iteration, ONE
batched `simulate` call evaluates every asked row (the P new positions and the
re-evaluated personal bests) `runs` times. Row j of iteration t uses setting id t * E + j
(E rows per iteration) for its run keys, so every evaluation draws fresh episodes, and
the whole run is a pure function of the file and the seed: a resumed run repeats
exactly what the uninterrupted one would have done.

The pieces, one module each: the objective (`objective`: evaluate_rows, score,
fitness), the checkpoint (`checkpoint`: save, load, TuneError) and the final selection
(`selection`: the candidates, the base preset and the paper's settings re-evaluated on
the SAME run keys, common random numbers); this module holds the loop, the history and
the outputs. Their names stay importable from here.

Outputs under DIR/<name>/ (each written atomically, see mjxswarm.io):
    checkpoint.npz     swarm state + history after every iteration (for --resume)
    history.parquet    one row per evaluation (rewritten every iteration)
    final.parquet      one row per run of the final re-evaluation
    best.json          chosen setting, paper's best beside it, intervals, differences
    front.parquet      Pareto mode: the re-evaluated archive
    convergence.png, front.png (Pareto mode), manifest.json
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
import time
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from .. import io as mio
from .. import tables
from . import checkpoint
from .checkpoint import TuneError
from .checkpoint import arrays_checksum as _arrays_checksum  # noqa: F401 - tests, old name
from .driver import Swarm
from .objective import FlatObjectiveWarning, cannot_rank, evaluate_rows, fitness, score
from .selection import final_selection, final_settings, start_label
from .tunespec import METRICS, TuneSpec

__all__ = ["TuneError", "TuneResult", "evaluate_rows", "final_selection", "final_settings",
           "fitness", "run", "score", "start_label"]

ROLES = ("position", "pbest")
CHECKPOINT = "checkpoint.npz"
# every file a run writes in DIR/<name>/; a fresh run removes those of the run it replaces
OUTPUTS = (CHECKPOINT, "history.parquet", "final.parquet", "best.json", "front.parquet",
           "convergence.png", "front.png", "manifest.json")
PARETO_ONLY = ("front.parquet", "front.png")


@dataclasses.dataclass
class TuneResult:
    """What a tuning run produced: the output folder, best.json's content, the history
    and (Pareto mode) the re-evaluated front; timings in seconds."""
    out_dir: Path
    best: dict
    history: pd.DataFrame
    front: pd.DataFrame | None
    timings: dict


# ---- history ------------------------------------------------------------------------

def _history_frame(spec: TuneSpec, history: dict) -> pd.DataFrame:
    df = pd.DataFrame({k: np.asarray(v) for k, v in history.items()})
    if "role" in df:
        df["role"] = pd.Categorical.from_codes(df["role"].astype(int), ROLES)
    return df


def _append_history(spec, history, t, rows, values, means, before, state, setting_ids,
                    best_score):
    """One row per evaluated row of iteration t. evaluations: how many evaluations the
    evaluated point has had, this one included; replaced: the new position became its
    particle's personal best; pbest_*: the particle's personal best after this iteration."""
    p = spec.options.particles
    e = rows.shape[0]
    reeval = np.asarray(before.reeval_idx)[: e - p]
    particle = np.concatenate([np.arange(p), reeval]).astype(int)
    is_pbest = np.arange(e) >= p
    n0 = np.asarray(before.pbest_n)[particle]
    # iteration 0: the new position is the personal best: its draws are both rows
    first_draws = 1 + np.isin(particle, reeval)
    evaluations = np.where(n0 == 0, first_draws, np.where(is_pbest, n0 + 1, 1))
    moved_in = np.all(np.asarray(state.pbest_x) == np.asarray(before.position), axis=1) \
        & (np.asarray(before.pbest_n) > 0)
    cols = {
        "iteration": np.full(e, t), "particle": particle, "role": is_pbest.astype(np.int8),
        "setting": setting_ids, "evaluations": evaluations,
        "replaced": np.where(is_pbest, False, moved_in[particle]),
    }
    for i, n in enumerate(spec.space.names):
        cols[n] = values[:, i]
    for m in METRICS:
        cols[m] = means[m]
    cols["score"] = score(spec, means)
    pf = np.asarray(state.pbest_f, np.float64)[particle]
    if spec.mode == "pareto":
        cols["pbest_tasks_per_min"] = -pf[:, 0]
        cols["pbest_one_minus_d_per_n"] = -pf[:, 1]
        cols["archive_size"] = np.full(e, int(np.sum(state.archive.valid)))
    else:
        cols["fitness"] = -cols["score"]
        cols["pbest_fitness"] = pf[:, 0]
    cols["pbest_evaluations"] = np.asarray(state.pbest_n)[particle]
    cols["best_score"] = np.full(e, best_score)
    for k, v in cols.items():
        history.setdefault(k, []).extend(np.asarray(v).tolist())


def _best_score(spec, state) -> float:
    """Current best estimate of the weighted score: the best personal best (weighted), or
    the best archive member by the weighted score (Pareto)."""
    if spec.mode == "pareto":
        valid = np.asarray(state.archive.valid)
        if not valid.any():
            return float("nan")
        f = -np.asarray(state.archive.f, np.float64)[valid]
        return float(np.max(score(spec, {m: f[:, i] for i, m in enumerate(METRICS)})))
    return float(-state.best_f[0])


def _describe_values(spec, values) -> str:
    short = {"theta": "θ", "steepness": "n", "delta_theta": "δθ", "alpha": "α", "beta": "β",
             "spec_down": "a", "spec_up": "b"}
    return " ".join(f"{short.get(n, n)}={v:.3g}" for n, v in zip(spec.space.names, values))


# ---- final selection ----------------------------------------------------------------

# ---- the run ------------------------------------------------------------------------

def run(spec: TuneSpec, out: str | Path = "results", *, resume: bool = False, quiet: bool = False,
        overwrite: bool = False, formats: Sequence[str] = ("png",)) -> TuneResult:
    """Tune, checkpointing every iteration; with resume, continue from DIR/<name>/'s
    checkpoint (refused if it came from another spec). Holds DIR/<name>/.lock (one writer
    per folder: a second one gets TuneError naming the holder); a folder with a finished
    run (best.json) is replaced only with overwrite=True. formats: the figures' formats
    ("png", "pdf", "svg"). Returns a TuneResult."""
    out_dir = Path(out) / spec.name
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(mio.output_lock(out_dir, command=f"pso {spec.name}"))
        except mio.OutputLocked as e:
            raise TuneError(str(e)) from None
        return _run(spec, out_dir, resume=resume, quiet=quiet, overwrite=overwrite,
                    formats=formats)


def _run(spec: TuneSpec, out_dir: Path, *, resume: bool, quiet: bool, overwrite: bool,
         formats: Sequence[str] = ("png",)) -> TuneResult:
    from . import plots   # matplotlib only when a run actually writes figures

    ckpt = out_dir / CHECKPOINT
    opts = spec.options
    e = opts.rows
    lower, upper = spec.space.bounds
    wall0 = time.perf_counter()
    mio.remove_temp_files(out_dir)   # writes a kill interrupted: never part of a result
    if not resume and not overwrite and (out_dir / "best.json").is_file():
        raise TuneError(f"{out_dir} already holds a finished tuning run (best.json); pass "
                        "--overwrite to replace it, --resume to continue it, or another --out")
    if resume and ckpt.exists():
        state, done, history, convergence = checkpoint.load(ckpt, spec)
        swarm = Swarm.resume(state, opts, spec.seed)
    else:
        if resume and not overwrite and (out_dir / "best.json").is_file():
            raise TuneError(f"cannot --resume {out_dir}: it holds a finished run (best.json) "
                            "but no checkpoint; pass --overwrite to run it again")
        if resume and not quiet:
            print(f"no checkpoint in {out_dir}: starting from the beginning", file=sys.stderr)
        if ckpt.exists() and not quiet and not (out_dir / "best.json").is_file():
            print(f"note: discarding the checkpoint of an unfinished run in {out_dir} (use "
                  "--resume to continue one)", file=sys.stderr)
        for name in OUTPUTS:   # a fresh run: nothing of the one it replaces stays
            (out_dir / name).unlink(missing_ok=True)
        x0 = None
        if spec.seed_preset:
            base = spec.space.base_values()
            inside = all(d.lower <= v <= d.upper for d, v in zip(spec.space.dims, base))
            if inside:
                x0 = spec.space.encode(base[None])
        swarm = Swarm((lower, upper), opts, seed=spec.seed, x0=x0)
        done, history, convergence = 0, {}, {}

    from .. import sim
    from .._progress import bar as progress_bar
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    say(f"pso {spec.name} ({spec.mode}): {opts.particles} particles, {e} evaluations x "
        f"{spec.runs} runs x {spec.config.horizon_s:g} s = {e * spec.runs} episodes per "
        f"iteration, {spec.iterations} iterations" + (f" ({done} done)" if done else "")
        + f"; then a final re-evaluation of {spec.final_runs} runs each of the candidates, "
          f"the start and {len(spec.compare)} paper settings")
    t_compile = time.perf_counter()
    say(f"compiling the simulator for calls of {e * spec.runs} episodes ...")
    sim.compile_evaluate(spec.config, e * spec.runs)
    compile_s = time.perf_counter() - t_compile
    say(f"compiled in {compile_s:.1f} s")
    bar = progress_bar(total=spec.iterations, initial=done, desc=spec.name, unit="it",
                       disable=quiet)
    iteration_s = []
    warned = []   # checked on this invocation's first iteration; kept in the manifest
    try:
        for t in range(done, spec.iterations):
            mio.check_terminated()
            t0 = time.perf_counter()
            rows = swarm.ask()
            before = swarm.before
            values = spec.space.decode(rows)
            ids = t * e + np.arange(e)
            runs, means = evaluate_rows(spec, values, ids, spec.runs)
            if t == done and (why := cannot_rank(spec, runs, means)):
                warnings.warn(why, FlatObjectiveWarning, stacklevel=2)
                warned.append(why)
            state = swarm.tell(fitness(spec, means))
            best = _best_score(spec, state)
            _append_history(spec, history, t, rows, values, means, before, state, ids, best)
            for k, v in (("iteration", t), ("best_score", best),
                         ("archive_size", int(np.sum(state.archive.valid))),
                         ("swarm_median_score", float(np.median(score(spec, means)[: opts.particles])))):
                convergence.setdefault(k, []).append(v)
            checkpoint.save(ckpt, spec, state, t + 1, history, convergence)
            mio.atomic_write_parquet(_history_frame(spec, history), out_dir / "history.parquet")
            iteration_s.append(time.perf_counter() - t0)
            rate = e * spec.runs * spec.config.n_steps / iteration_s[-1]
            if spec.mode == "pareto":
                bar.set_postfix_str(f"front {convergence['archive_size'][-1]}, best score "
                                    f"{best:.4f}, {rate:,.0f} arena-steps/s")
            else:
                bar.set_postfix_str(f"best score {best:.4f} at "
                                    f"{_describe_values(spec, spec.space.decode(np.asarray(state.best_x)[None])[0])}"
                                    f", {rate:,.0f} arena-steps/s")
            bar.update(1)
    finally:
        bar.close()

    state = swarm.state
    final_started = time.perf_counter()
    fbar = progress_bar(total=final_settings(spec, state) * spec.final_runs,
                        desc="final re-evaluation", unit="run", disable=quiet)
    try:
        final = final_selection(spec, state, e, progress=fbar.update)
    finally:
        fbar.close()
    final_s = time.perf_counter() - final_started
    say(f"final re-evaluation: {len(final['runs'])} runs in {final_s:.1f} s; writing outputs")
    history_df = _history_frame(spec, history)
    from ..results import table_metadata
    meta = table_metadata("pso", spec.config, name=spec.name, seed=spec.seed,
                          varying_params=list(spec.space.names))
    mio.atomic_write_parquet(history_df, out_dir / "history.parquet",
                             metadata={**meta, "runs": spec.runs})
    mio.atomic_write_parquet(final["runs"], out_dir / "final.parquet",
                             metadata={**meta, "runs": spec.final_runs})
    mio.atomic_write_json(out_dir / "best.json", final["best"])
    conv = pd.DataFrame(convergence)
    plots.convergence(conv, final["best"], out_dir / "convergence.png", formats)
    if final["front"] is None:
        for name in PARETO_ONLY:   # never a stale front beside a weighted run's results
            (out_dir / name).unlink(missing_ok=True)
    else:
        mio.atomic_write_parquet(final["front"], out_dir / "front.parquet")
        plots.front(history_df, final["front"], final["summary"], final["best"],
                    out_dir / "front.png", formats)
    timings = {"iteration_s": iteration_s, "final_s": final_s, "final_started": final_started,
               "wall_s": time.perf_counter() - wall0, "resumed_at": done if resume else None,
               "compile_s": compile_s}
    files = {k: str(out_dir / f) for k, f in (
        ("history", "history.parquet"), ("final", "final.parquet"), ("best", "best.json"),
        ("convergence", "convergence.png"), ("checkpoint", CHECKPOINT),
        ("manifest", "manifest.json"))}
    if final["front"] is not None:
        files.update(front=str(out_dir / "front.parquet"), front_figure=str(out_dir / "front.png"))
    from ..results import config_changes
    mio.atomic_write_json(out_dir / "manifest.json", mio.manifest(
        "pso",
        input={"name": spec.name, "file": spec.path, "text": spec.text, "runs": spec.runs,
               "seed": spec.seed, "final_runs": spec.final_runs, "particles": opts.particles,
               "iterations": spec.iterations, "mode": spec.mode, "strategy": spec.strategy,
               "config": dataclasses.asdict(spec.config),
               "config_changed": config_changes(spec.config),
               "fingerprint": spec.fingerprint()},
        statistics={"interval": tables.describe_interval(),
                    "paired": "chosen minus paper's best, run by run on the same run keys"},
        execution={"rows_per_iteration": e, "episodes_per_iteration": e * spec.runs,
                   "final_episodes": len(final["runs"]), "resumed_at": timings["resumed_at"]},
        timing={"wall_s": timings["wall_s"], "final_s": final_s,
                "iteration_s": iteration_s, "compile_s": timings.get("compile_s")},
        warnings=warned, files=files))
    if not quiet:
        _report(spec, final, out_dir)
    return TuneResult(out_dir=out_dir, best=final["best"], history=history_df,
                      front=final["front"], timings=timings)


def _report(spec: TuneSpec, final: dict, out_dir: Path) -> None:
    best = final["best"]
    s = final["summary"]
    print(tables.format_table(s[["label", "runs", *[c for c in s.columns if c.startswith(
        tuple(f"{m}_" for m in [*METRICS, "score"]))]]], [*METRICS, "score"], index=["label"]))
    c, p = best["chosen"], best["paper_best"]
    d = best["chosen_minus_paper_best"]["score"]
    n = best["final_seeds"]["runs"][1] + 1
    if math.isfinite(d["ci_low"]) and math.isfinite(d["ci_high"]):
        interval = f"95% t-interval [{d['ci_low']:+.4f}, {d['ci_high']:+.4f}], {n} paired runs"
    else:
        interval = (f"no interval: {n} paired run{'s' * (n != 1)}, fewer than the "
                    f"{tables.MIN_RUNS} an interval needs (raise final_runs)")
    print(f"\nchosen {c['label']}: {_describe_values(spec, list(c['searched'].values()))}; "
          f"score {c['score']['mean']:.4f} vs paper's best {p['label']} {p['score']['mean']:.4f} "
          f"(difference {d['mean']:+.4f}, {interval})")
    print(f"outputs in {out_dir}/")
