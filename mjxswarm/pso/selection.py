"""The final selection of a tuning run: the swarm's candidates (the best distinct
personal bests, or the Pareto archive), the base setting and the paper's settings of the
strategy, re-evaluated with `final_runs` runs each on the SAME run keys (common random
numbers), so their differences are paired; the best re-evaluated mean is chosen."""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import pandas as pd

from .. import presets, tables
from ..config import PARAM_NAMES, Params
from ..sim import simulate
from . import core
from .archive import non_dominated
from .objective import score
from .tunespec import METRICS, TuneSpec


def start_label(spec: TuneSpec) -> str:
    """Label of the base setting in the final re-evaluation: "preset:<name>" or "base"."""
    return f"preset:{spec.preset}" if spec.preset else "base"


def _candidates(spec: TuneSpec, state) -> list[tuple[str, np.ndarray, dict]]:
    """(label, searched values (D,), PSO estimate) of the swarm's candidates."""
    out, seen = [], set()
    if spec.mode == "pareto":
        valid = np.asarray(state.archive.valid)
        xs = np.asarray(state.archive.x)[valid]
        fs = np.asarray(state.archive.f, np.float64)[valid]
        ns = np.asarray(state.archive.n)[valid]
        order = np.argsort(fs[:, 0], kind="stable")
        for rank, i in enumerate(order):
            est = {f"estimate_{m}": float(-fs[i, k]) for k, m in enumerate(METRICS)}
            est["estimate_evaluations"] = int(ns[i])
            out.append((f"front{rank}", xs[i], est))
    else:
        f = np.asarray(state.pbest_f[:, 0], np.float64)
        order = np.argsort(f, kind="stable")
        for i in order:
            key = np.asarray(state.pbest_x[i]).tobytes()
            if key in seen:
                continue
            seen.add(key)
            out.append((f"pso{len(out)}", np.asarray(state.pbest_x[i]),
                        {"estimate_score": float(-f[i]),
                         "estimate_evaluations": int(state.pbest_n[i])}))
            if len(out) == spec.final_candidates:
                break
    return out


def _params_dict(p: Params) -> dict:
    return {n: float(np.asarray(getattr(p, n))) for n in PARAM_NAMES}


def _stats(summary_row: pd.Series, metric: str) -> dict:
    return {s: float(summary_row[f"{metric}_{s}"]) for s in tables.STATS}


def final_settings(spec: TuneSpec, state: core.PSOState) -> int:
    """How many settings the final re-evaluation runs (candidates, start, paper's)."""
    return len(_candidates(spec, state)) + 1 + len(spec.compare)


def final_selection(spec: TuneSpec, state: core.PSOState, rows_per_iteration: int,
                    progress: Callable[[int], Any] | None = None) -> dict:
    """Re-evaluate candidates, base preset and paper settings on common run keys.
    Returns {"runs": DataFrame, "summary": DataFrame, "best": dict, "front": DataFrame|None}.
    progress: called with the runs finished after each simulator call."""
    cands = _candidates(spec, state)
    labels, settings, kinds, estimates = [], [], [], []
    for label, u, est in cands:
        values = spec.space.decode(u[None])[0]
        labels.append(label)
        settings.append(spec.space.params(values[None])[0])
        kinds.append("pso")
        estimates.append(est)
    labels.append(start_label(spec))
    settings.append(spec.space.base)
    kinds.append("start")
    estimates.append({})
    for name in spec.compare:
        labels.append(name)
        settings.append(presets.get(name).params)
        kinds.append("paper")
        estimates.append({})
    final_id = spec.iterations * rows_per_iteration      # never used by an iteration
    batch = Params.stack(settings)
    # in calls of the iterations' batch size: the simulator's program is reused instead
    # of compiling a second one for the final re-evaluation
    df = simulate(spec.config, batch, spec.final_runs, spec.seed,
                  settings=np.full(len(settings), final_id), labels=labels,
                  batch=rows_per_iteration * spec.runs, progress=progress)
    df["score"] = score(spec, {m: df[m].to_numpy() for m in METRICS})
    summary = tables.summarise(df, "label", [*METRICS, "score"], seed=spec.seed)
    summary["kind"] = kinds
    summary = summary.set_index("label", drop=False)

    own = [l for l, k in zip(labels, kinds) if k in ("pso", "start")]
    chosen = max(own, key=lambda l: (summary.loc[l, "score_mean"], -labels.index(l)))
    paper = [l for l, k in zip(labels, kinds) if k == "paper"]
    paper_best = max(paper, key=lambda l: (summary.loc[l, "score_mean"], -labels.index(l)))

    def entry(label):
        i = labels.index(label)
        p = settings[i]
        row = summary.loc[label]
        out = {"label": label, "source": kinds[i],
               "searched": {n: float(np.asarray(getattr(p, n))) for n in spec.space.names},
               "params": _params_dict(p),
               "metrics": {m: _stats(row, m) for m in METRICS},
               "score": _stats(row, "score"), "runs": int(row["runs"])}
        if kinds[i] == "paper":
            out["caption"] = presets.get(label).caption
        out.update(estimates[i])
        return out

    # paired differences: same run keys, run r of both settings shares its initial state
    a = df[df.label == chosen].sort_values("run")
    b = df[df.label == paper_best].sort_values("run")
    diff = {}
    for m in [*METRICS, "score"]:
        d = a[m].to_numpy(np.float64) - b[m].to_numpy(np.float64)
        lo, hi = tables.mean_ci(d, warn=False)   # the summary above warned already
        sem = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else float("nan")
        diff[m] = {"mean": float(d.mean()), "ci_low": lo, "ci_high": hi, "sem": sem,
                   "runs": int(d.size), "interval": tables.describe_interval()}

    front = None
    if spec.mode == "pareto":
        members = [l for l, k in zip(labels, kinds) if k == "pso"]
        fr = summary.loc[members].reset_index(drop=True)
        for n in spec.space.names:
            fr[n] = [float(np.asarray(getattr(settings[labels.index(l)], n))) for l in members]
        for m in METRICS:
            fr[f"estimate_{m}"] = [estimates[labels.index(l)][f"estimate_{m}"] for l in members]
        if len(fr):
            f = -fr[[f"{m}_mean" for m in METRICS]].to_numpy(np.float32)
            fr["non_dominated"] = np.asarray(non_dominated(f, np.ones(len(fr), bool)))
        else:
            fr["non_dominated"] = []
        fr["chosen"] = fr["label"] == chosen
        front = fr

    best = {
        "name": spec.name, "file": spec.path, "strategy": spec.strategy, "mode": spec.mode,
        "objective": {"score": "sum of weight * metric / scale over the metrics, maximised",
                      "weights": spec.weights, "scales": spec.scales},
        "search": {d.name: d.describe() for d in spec.space.dims},
        "budget": {"particles": spec.options.particles, "iterations": spec.iterations,
                   "runs_per_evaluation": spec.runs, "reevaluate": spec.options.reevaluate,
                   "evaluations": int(state.evaluations),
                   "episodes": int(state.evaluations) * spec.runs,
                   "final_runs": spec.final_runs, "episode_s": spec.config.horizon_s},
        "final_seeds": {"seed": spec.seed, "setting": int(final_id),
                        "runs": [0, spec.final_runs - 1],
                        "note": "every final setting ran on these same run keys"},
        "chosen": entry(chosen),
        "paper_best": entry(paper_best),
        "chosen_minus_paper_best": diff,
        "start": entry(start_label(spec)),
        "paper_settings": [entry(l) for l in paper],
        "candidates": [entry(l) for l in own],
    }
    return {"runs": df, "summary": summary.reset_index(drop=True), "best": best, "front": front}
