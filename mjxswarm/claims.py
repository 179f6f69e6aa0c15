"""The paper's results as tested claims: `python -m mjxswarm.claims [RESULTS_DIR]`.

Every testable statement of the paper's section III and conclusion is a `Claim` (data, in
`CLAIMS`): the sentence quoted, the settings and metric compared, what is expected, and so
the test. Settings are named `"<sweep>:<label>"` (`"paper:3a"`: label 3a of the paper sweep,
`sweeps/paper.toml`; `"claims_robots3:7a"`: of `sweeps/claims_robots3.toml`).

Tests (α = 0.05; every claim compares runs of two settings, A and B, 40 each in the paper):

- ``greater`` (A > B): one-sided Mann–Whitney U; holds when p < α. A claim in strong words
  ("really poor", "plummet", "greatly") also needs |mean A − mean B| ≥ 20 % of the larger
  mean. *Reversed* when the opposite one-sided test is significant.
- ``equivalent`` ("comparable", "not significantly influenced"): two-sided Mann–Whitney
  p ≥ α *and* equivalence by two one-sided Welch t-tests (TOST, the 90 % interval of the
  difference inside ±`EQUIVALENCE_MARGIN` × the pooled mean).
- ``not_greater`` ("no real improvement"): holds unless A > B by the one-sided
  Mann–Whitney test (p < α).
- ``lower_sd`` ("lower variance", "better consistency"): SD(A)/SD(B) by a percentile
  bootstrap of the runs (each setting resampled apart); holds when the bootstrap share of
  ratios ≥ 1 (the one-sided p) is below α.
- ``ratio_greater`` (A1/B1 > A2/B2, for "more robots than task types"): the same bootstrap
  on the ratio of the two mean ratios.

For each claim: the means, the difference with its 95 % Welch t interval, the relative
difference, an effect size (probability of superiority P(A > B) = U / (n_A n_B) for rank
tests; the SD ratio or ratio of ratios with a 95 % percentile bootstrap interval
otherwise), p, the verdict, and *robustness*: the share of bootstrap resamples of the runs
in which the verdict is the same.

The original project's own runs (`mjxswarm.original`) get the same tests where they have
the settings and the metric (per-robot columns and the extra experiments they lack).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from . import host
from . import io as mio
from .config import CALIBRATED_PARAMS, PARAM_NAMES
from .tables import MIN_RUNS

__all__ = ["Claim", "CLAIMS", "KINDS", "ALPHA", "EQUIVALENCE_MARGIN", "STRONG_EFFECT",
           "check_claim", "evaluate", "compare_settings", "load_results", "sweeps_needed",
           "format_report", "main"]

ALPHA = 0.05
EQUIVALENCE_MARGIN = 0.10   # of the pooled mean (our choice; the paper gives none)
STRONG_EFFECT = 0.20        # of the larger mean, for "really poor", "plummet", "greatly"
KINDS = ("greater", "equivalent", "not_greater", "lower_sd", "ratio_greater")
METRIC_NAMES = {"tasks_per_min": "N/T (tasks/min)", "distance_per_task": "d/N (m/task)",
                "workload_gini": "workload Gini", "specialisation": "specialisation index"}


@dataclasses.dataclass(frozen=True)
class Claim:
    """One testable statement. a, b: settings "<sweep>:<label>"; for ratio_greater, `a`
    and `b` are (numerator, denominator) of the first ratio and `c`, `d` of the second."""

    id: str
    section: str          # "III.B (figs. 3/4)", "conclusion", ...
    quote: str            # the paper's words
    kind: str             # one of KINDS
    metric: str           # run-table column
    a: str
    b: str
    c: str | None = None
    d: str | None = None
    strong: bool = False  # strong words: needs an effect >= STRONG_EFFECT
    note: str = ""        # how we read it, contradictions, baselines we chose

    @property
    def settings(self) -> tuple[str, ...]:
        return tuple(s for s in (self.a, self.b, self.c, self.d) if s is not None)

    @property
    def statement(self) -> str:
        """The claim in symbols, e.g. "N/T(3a) > N/T(3b)"."""
        m = {"tasks_per_min": "N/T", "distance_per_task": "d/N", "workload_gini": "Gini",
             "specialisation": "spec"}.get(self.metric, self.metric)
        short = lambda s: s.replace("paper:", "").replace("claims_", "")
        a, b = short(self.a), short(self.b)
        if self.kind == "greater":
            return f"{m}({a}) {'>>' if self.strong else '>'} {m}({b})"
        if self.kind == "equivalent":
            return f"{m}({a}) ≈ {m}({b})"
        if self.kind == "not_greater":
            return f"{m}({a}) not > {m}({b})"
        if self.kind == "lower_sd":
            return f"SD {m}({a}) < SD {m}({b})"
        return f"{m}({a})/{m}({b}) > {m}({short(self.c)})/{m}({short(self.d)})"


def _c(*args, **kw) -> Claim:
    return Claim(*args, **kw)


_F3 = "III.B (figs. 3/4)"
_F5 = "III.C (figs. 5/6)"
_F7 = "III.C (figs. 7/8)"
_F9 = "III.D (figs. 9/10)"
_CON = "IV (conclusion)"
NT, DN = "tasks_per_min", "distance_per_task"

CLAIMS: tuple[Claim, ...] = (
    # ---- figs. 3/4, private fixed thresholds
    _c("3-high-theta-fewer", _F3, "higher values of thresholds usually mean that less task will be performed",
       "greater", NT, "paper:3a", "paper:3b"),
    _c("3-high-theta-really-poor", _F3, "[higher thresholds] yield really poor performances",
       "greater", NT, "paper:3a", "paper:3b", strong=True),
    _c("3-few-robots-work", _F3, "only a few robots are processing the tasks (see (a) and (b))",
       "greater", "workload_gini", "paper:3b", "paper:3a",
       note="read as: the tasks are spread less evenly over the robots (higher Gini of tasks per robot)"),
    _c("3-high-theta-travel-more", _F3, "and thus travel larger distances for a given number of task (see (a) and (b))",
       "greater", DN, "paper:3b", "paper:3a"),
    _c("3-prob-tasks-further", _F3, "In the probabilistic case, the robots are more or less inclined to choose tasks that are further away",
       "greater", DN, "paper:3c", "paper:3a",
       note="read as: the sigmoid (n = 10) travels farther per task than the deterministic rule at theta = 5"),
    _c("3-low-n-compensates", _F3, "A sufficiently low steepness allows for the larger threshold to be compensated (see (c) and (d))",
       "greater", NT, "paper:3d", "paper:3b",
       note="contradicted by the conclusion's 'probabilistic thresholds showed no real improvements over the "
            "deterministic case': the pair is counted once, as this claim (it is the one a figure shows)"),
    _c("3-low-n-same-as-low-theta", _F3, "A sufficiently low steepness allows for the larger threshold to be compensated (see (c) and (d))",
       "equivalent", NT, "paper:3d", "paper:3c", note="compensated: theta = 8 does as well as theta = 5 at n = 10"),
    _c("3-high-n-plummets", _F3, "if the steepness of our sigmoid function gets too high, the performances plummet",
       "greater", NT, "paper:3d", "paper:3f", strong=True, note="n = 10 -> 30 at theta = 8"),
    _c("3-high-n-like-deterministic-5", _F3, "[at high steepness the performances] are comparable to the deterministic case (see (e) and (f))",
       "equivalent", NT, "paper:3e", "paper:3a"),
    _c("3-high-n-like-deterministic-8", _F3, "[at high steepness the performances] are comparable to the deterministic case (see (e) and (f))",
       "equivalent", NT, "paper:3f", "paper:3b"),
    # ---- figs. 5/6, private adaptive thresholds
    _c("5-speed-no-effect-theta5", _F5, "the number of task processed per time unit is not significantly influenced by the speed of the adaptation process",
       "equivalent", NT, "paper:5a", "paper:5b"),
    _c("5-speed-no-effect-theta8", _F5, "the number of task processed per time unit is not significantly influenced by the speed of the adaptation process",
       "equivalent", NT, "paper:5c", "paper:5d", note="theta = 10 (the original project's runs; the caption implies 8)"),
    _c("5-fast-adaptation-travels-theta5", _F5, "the second performance metric suffers from the unreasonably low threshold and show that a larger distance was traveled",
       "greater", DN, "paper:5a", "paper:5b", note="delta_theta = 0.1 (a) against 0.01 (b)"),
    _c("5-fast-adaptation-travels-theta8", _F5, "the second performance metric suffers from the unreasonably low threshold and show that a larger distance was traveled",
       "greater", DN, "paper:5c", "paper:5d"),
    # ---- figs. 7/8, specialisation
    _c("7-robots-specialise", "II.B / III.C (figs. 7/8)", "a specialization of the robots as they perform a given type of task repeatedly",
       "greater", "specialisation", "paper:7a", "paper:3e",
       note="the mechanism does what it says: a higher division-of-labour index than fixed thresholds (3e: same theta, n)"),
    _c("7-spec-travels-more-a", _F7, "the specialization implies that a higher distance is traveled by the robots on average",
       "greater", DN, "paper:7a", "paper:3e", note="baseline: fixed thresholds with the same theta = 5, n = 30 (3e)"),
    _c("7-spec-travels-more-b", _F7, "the specialization implies that a higher distance is traveled by the robots on average",
       "greater", DN, "paper:7b", "paper:3e"),
    _c("7-spec-greatly-fewer-a", _F7, "the number of tasks handled per time unit greatly decreases",
       "greater", NT, "paper:3e", "paper:7a", strong=True),
    _c("7-spec-greatly-fewer-b", _F7, "the number of tasks handled per time unit greatly decreases",
       "greater", NT, "paper:3e", "paper:7b", strong=True),
    _c("7-adaptation-rescues-c", _F7, "mix the first adaptive approach with the specialization mechanism ... the number of task handled is then significantly higher",
       "greater", NT, "paper:7c", "paper:7a", note="7c (-0.5/+0.5 with adaptation) against 7a (-1/+1 without)"),
    _c("7-adaptation-rescues-d", _F7, "mix the first adaptive approach with the specialization mechanism ... the number of task handled is then significantly higher",
       "greater", NT, "paper:7d", "paper:7a", note="same rate -1/+1; theta = 10 as the original project's 7d"),
    _c("7-adapted-still-travels-c", _F7, "but the second performance metric results still show that a large distance was traveled",
       "greater", DN, "paper:7c", "paper:3e"),
    _c("7-adapted-still-travels-d", _F7, "but the second performance metric results still show that a large distance was traveled",
       "greater", DN, "paper:7d", "paper:3e"),
    # ---- figs. 9/10, public thresholds
    _c("9-adaptation-lower-variance-b01", _F9, "the adaptation mechanism allows for less inconsistencies in the results (lower variance)",
       "lower_sd", NT, "paper:9a", "paper:9c"),
    _c("9-adaptation-lower-variance-b02", _F9, "the adaptation mechanism allows for less inconsistencies in the results (lower variance)",
       "lower_sd", NT, "paper:9b", "paper:9d"),
    _c("9-adaptation-more-tasks-b01", _F9, "and a higher number of task to be processed per time unit",
       "greater", NT, "paper:9a", "paper:9c"),
    _c("9-adaptation-more-tasks-b02", _F9, "and a higher number of task to be processed per time unit",
       "greater", NT, "paper:9b", "paper:9d"),
    _c("9-adaptation-travels-b01", _F9, "(though it slightly increases the total traveled distance)",
       "greater", DN, "paper:9a", "paper:9c"),
    _c("9-adaptation-travels-b02", _F9, "(though it slightly increases the total traveled distance)",
       "greater", DN, "paper:9b", "paper:9d"),
    _c("9-public-beats-private-adaptive", _F9, "the communication between robots yields to better task allocation compared to the private case with adaptive thresholds",
       "greater", NT, "paper:9a", "paper:5b", note="9a against 5b (theta = 5, delta_theta = 0.01, private)"),
    _c("9-public-more-consistent-than-fixed", _F9, "the public variable-threshold based approach shows better consistency than the private fixed threshold approach",
       "lower_sd", NT, "paper:9a", "paper:3a", note="against 3a (theta = 5, n = inf, fixed, private)"),
    _c("9-public-more-tasks-than-fixed", _F9, "and overall better performance (lower variance, higher number of processed task",
       "greater", NT, "paper:9a", "paper:3a"),
    _c("9-public-travels-more-than-fixed", _F9, "slightly higher distance traveled",
       "greater", DN, "paper:9a", "paper:3a"),
    # ---- conclusion
    _c("C-prob-no-improvement-n10", _CON, "Robots controlled using probabilistic threshold based algorithms showed no real improvements over the deterministic case scenario",
       "not_greater", NT, "paper:3c", "paper:3a",
       note="at theta = 5; at theta = 8 it contradicts III.B's 'compensated' (counted once, as 3-low-n-compensates)"),
    _c("C-prob-no-improvement-n30", _CON, "... even for high steepness",
       "not_greater", NT, "paper:3e", "paper:3a"),
    _c("C-adaptation-consistency", _CON, "adaptation mechanism lowering the thresholds as the time in search for a task increases proved its efficiency in improving the robustness (and thus consistency)",
       "lower_sd", NT, "paper:5b", "paper:3e", note="private: 5b against 3e (theta = 5, n = 30); the public pair is 9-adaptation-lower-variance"),
    # ---- experiments the paper describes but does not show (sweeps/claims_*.toml)
    _c("S-one-side-hurts-fixed", "III.C (not shown)", "the task-allocation showed poor performances when the tasks were massively spawned on one side of the arena",
       "greater", NT, "paper:3e", "claims_spawn_one_side:3e",
       note="90 % of new events in the left half (our reading of 'massively'); fixed theta = 5, n = 30"),
    _c("S-one-side-adaptation-helps", "III.C (not shown)", "Hence, we tried to endow the robots with the capability of adapting their threshold",
       "greater", NT, "claims_spawn_one_side:5b", "claims_spawn_one_side:3e",
       note="implied: adaptation (5b) does better than fixed (3e) when events are on one side"),
    _c("P-public-prob-no-improvement-n10", "III.D (not shown)", "the probabilistic case did not yield significant improvements over the deterministic in the public case",
       "not_greater", NT, "claims_public_probabilistic:9a_n10", "claims_public_probabilistic:9a"),
    _c("P-public-prob-no-improvement-n30", "III.D (not shown)", "the probabilistic case did not yield significant improvements over the deterministic in the public case",
       "not_greater", NT, "claims_public_probabilistic:9a_n30", "claims_public_probabilistic:9a"),
    _c("R-spec-better-with-3-robots", "III.C / IV (not shown)", "This phenomenon is emphasized due to the number of robots being greater than the number of types of tasks",
       "ratio_greater", NT, "claims_robots3:7a", "claims_robots3:3e", c="paper:7a", d="paper:3e",
       note="specialisation's N/T relative to fixed thresholds is higher with 3 robots (= task types) than with 5"),
    _c("R-spec-worse-with-6-robots", "III.C / IV (not shown)", "This phenomenon is emphasized due to the number of robots being greater than the number of types of tasks",
       "ratio_greater", NT, "claims_robots3:7a", "claims_robots3:3e", c="claims_robots6:7a", d="claims_robots6:3e",
       note="3 robots against 6 (twice the task types)"),
)


# ---- statistics -------------------------------------------------------------------

def _mwu_p(x, y, alternative: str):
    """Mann-Whitney U p-values along the last axis (x, y (..., n))."""
    from scipy import stats
    return stats.mannwhitneyu(x, y, alternative=alternative, axis=-1).pvalue


def _welch(x, y, level: float):
    """Mean difference x - y, its two-sided `level` Welch t interval, along the last axis."""
    from scipy import stats
    nx, ny = x.shape[-1], y.shape[-1]
    vx, vy = x.var(axis=-1, ddof=1) / nx, y.var(axis=-1, ddof=1) / ny
    diff = x.mean(axis=-1) - y.mean(axis=-1)
    se = np.sqrt(vx + vy)
    with np.errstate(divide="ignore", invalid="ignore"):
        dof = (vx + vy) ** 2 / (vx**2 / (nx - 1) + vy**2 / (ny - 1))
    dof = np.where(np.isfinite(dof), dof, nx + ny - 2)
    half = stats.t.ppf(0.5 + level / 2, dof) * se
    return diff, diff - half, diff + half


def _verdicts(claim: Claim, groups: Sequence[np.ndarray], rng, n_inner: int) -> dict:
    """Statistics and verdict of `claim` on groups (each (..., n_i)), vectorised over the
    leading axes (the bootstrap resamples)."""
    xa, xb = groups[0], groups[1]
    ma, mb = xa.mean(axis=-1), xb.mean(axis=-1)
    out = {"mean_a": ma, "mean_b": mb}
    diff, lo, hi = _welch(xa, xb, 0.95)
    out.update(diff=diff, diff_ci_low=lo, diff_ci_high=hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        out["rel"] = diff / np.abs(mb)
    k = claim.kind
    if k in ("greater", "equivalent", "not_greater"):
        from scipy import stats
        u = stats.mannwhitneyu(xa, xb, alternative="greater", axis=-1).statistic
        out["effect"] = u / (xa.shape[-1] * xb.shape[-1])     # P(A > B) + P(A = B) / 2
    if k == "greater":
        p = _mwu_p(xa, xb, "greater")
        holds = p < ALPHA
        if claim.strong:
            with np.errstate(divide="ignore", invalid="ignore"):
                big = np.abs(diff) >= STRONG_EFFECT * np.maximum(np.abs(ma), np.abs(mb))
            holds = holds & big
        reversed_ = _mwu_p(xb, xa, "greater") < ALPHA
        out.update(p=p, holds=holds, reversed=reversed_)
    elif k == "equivalent":
        p = _mwu_p(xa, xb, "two-sided")
        _, lo90, hi90 = _welch(xa, xb, 0.90)
        margin = EQUIVALENCE_MARGIN * np.abs((ma + mb) / 2)
        equivalent = (lo90 > -margin) & (hi90 < margin)
        out.update(p=p, holds=(p >= ALPHA) & equivalent, reversed=p < ALPHA)
    elif k == "not_greater":
        p = _mwu_p(xa, xb, "greater")
        out.update(p=p, holds=p >= ALPHA, reversed=p < ALPHA)
    elif k in ("lower_sd", "ratio_greater"):
        def stat(gs):
            if k == "lower_sd":
                return gs[0].std(axis=-1, ddof=1) / gs[1].std(axis=-1, ddof=1)
            return (gs[0].mean(axis=-1) / gs[1].mean(axis=-1)) / (gs[2].mean(axis=-1) / gs[3].mean(axis=-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            point = stat(groups)
            boot = stat([_resample(g, n_inner, rng) for g in groups])    # (n_inner, ...)
        if k == "lower_sd":      # claimed: ratio < 1
            p = np.mean(boot >= 1.0, axis=0)
            reversed_ = np.mean(boot <= 1.0, axis=0) < ALPHA
        else:                    # claimed: ratio of ratios > 1
            p = np.mean(boot <= 1.0, axis=0)
            reversed_ = np.mean(boot >= 1.0, axis=0) < ALPHA
        out.update(effect=point, effect_ci_low=np.nanpercentile(boot, 2.5, axis=0),
                   effect_ci_high=np.nanpercentile(boot, 97.5, axis=0), p=p,
                   holds=p < ALPHA, reversed=reversed_)
    else:
        raise ValueError(f"claim {claim.id}: kind={k!r} is not one of {KINDS}")
    return out


def _resample(x: np.ndarray, n: int, rng) -> np.ndarray:
    """n bootstrap resamples of the runs (last axis) of x (..., m) -> (n, ..., m)."""
    m = x.shape[-1]
    idx = rng.integers(0, m, size=(n,) + x.shape)
    return np.take_along_axis(np.broadcast_to(x, (n,) + x.shape), idx, axis=-1)


def check_claim(claim: Claim, groups: Sequence, *, n_boot: int = 200, seed: int = 0) -> dict:
    """Test `claim` on the runs of its settings (`groups`: one 1-D array per entry of
    `claim.settings`, NaNs dropped). Returns a dict: n, means, difference with its 95 %
    interval, rel, effect (with interval for bootstrap kinds), p, verdict ("holds",
    "fails" or "reversed"), robustness (share of `n_boot` resamples of the runs with the
    same verdict). Groups of fewer than 3 runs give verdict "n/a"."""
    if claim.kind not in KINDS:
        raise ValueError(f"claim {claim.id}: kind={claim.kind!r} is not one of {KINDS}")
    groups = [np.asarray(g, np.float64) for g in groups]
    groups = [g[~np.isnan(g)] for g in groups]
    need = len(claim.settings)
    if len(groups) != need:
        raise ValueError(f"claim {claim.id} compares {need} settings; got {len(groups)} groups")
    base = {"n_a": len(groups[0]), "n_b": len(groups[1])}
    if min(len(g) for g in groups) < MIN_RUNS:
        return {**base, "verdict": "n/a", "robustness": np.nan, "p": np.nan}
    rng = np.random.default_rng(seed)
    point = _verdicts(claim, groups, rng, 1000)
    verdict = _label(point["holds"], point["reversed"])
    # robustness: the same test on resamples of the runs (a smaller inner bootstrap)
    resampled = [_resample(g, n_boot, rng) for g in groups]
    boot = _verdicts(claim, resampled, rng, 200)
    labels = np.where(boot["holds"], "holds", np.where(boot["reversed"], "reversed", "fails"))
    out = {**base, **{k: float(v) for k, v in point.items() if k not in ("holds", "reversed")}}
    out["verdict"] = verdict
    out["robustness"] = float(np.mean(labels == verdict))
    return out


def _label(holds, reversed_) -> str:
    return "holds" if bool(holds) else ("reversed" if bool(reversed_) else "fails")


# ---- running on tables ---------------------------------------------------------------

def sweeps_needed(claims: Sequence[Claim] = CLAIMS) -> tuple[str, ...]:
    """The sweep names the claims' settings come from, in first-use order."""
    seen: dict[str, None] = {}
    for c in claims:
        for s in c.settings:
            seen.setdefault(s.split(":", 1)[0], None)
    return tuple(seen)


def _group(tables: Mapping[str, pd.DataFrame], ref: str, metric: str):
    sweep_name, label = ref.split(":", 1)
    t = tables.get(sweep_name)
    if t is None or metric not in t.columns:
        return None
    g = t.loc[t["label"].astype(str) == label, metric].to_numpy(np.float64)
    return g if g.size else None


def evaluate(tables: Mapping[str, pd.DataFrame], claims: Sequence[Claim] = CLAIMS, *,
             n_boot: int = 200, seed: int = 0) -> pd.DataFrame:
    """One row per claim: id, section, statement, quote, kind, metric, settings, the
    statistics of `check_claim` and the verdict. tables: sweep name -> run table (columns
    label and the metrics); a claim whose settings or metric are missing gets "n/a"."""
    rows = []
    for i, c in enumerate(claims):
        groups = [_group(tables, s, c.metric) for s in c.settings]
        row = {"id": c.id, "section": c.section, "statement": c.statement, "kind": c.kind,
               "metric": c.metric, "settings": " ".join(c.settings), "strong": c.strong,
               "quote": c.quote, "note": c.note}
        if any(g is None for g in groups):
            row.update(verdict="n/a", robustness=np.nan)
        else:
            row.update(check_claim(c, groups, n_boot=n_boot, seed=seed + i))
        rows.append(row)
    cols = ["id", "section", "statement", "kind", "metric", "settings", "strong", "n_a", "n_b",
            "mean_a", "mean_b", "diff", "diff_ci_low", "diff_ci_high", "rel", "effect",
            "effect_ci_low", "effect_ci_high", "p", "verdict", "robustness", "quote", "note"]
    df = pd.DataFrame(rows)
    for col in cols:
        if col not in df.columns:
            df[col] = np.nan
    return df[cols]


def compare_settings(ours: pd.DataFrame, theirs: pd.DataFrame,
                     metrics: Sequence[str] = (NT, DN)) -> pd.DataFrame:
    """Per label present in both run tables: runs, mean and SD of each metric for both,
    z = (mean ours - mean theirs) / sqrt(sem ours^2 + sem theirs^2) and agree = |z| < 2
    per metric, and `agree` on all metrics."""
    rows = []
    for label in pd.unique(theirs["label"].astype(str)):
        a = ours[ours["label"].astype(str) == label]
        b = theirs[theirs["label"].astype(str) == label]
        if a.empty:
            continue
        row = {"label": label, "runs_ours": len(a), "runs_original": len(b)}
        agree = True
        for m in metrics:
            x, y = a[m].to_numpy(np.float64), b[m].to_numpy(np.float64)
            se = math.sqrt(x.var(ddof=1) / len(x) + y.var(ddof=1) / len(y))
            z = (x.mean() - y.mean()) / se if se > 0 else (0.0 if x.mean() == y.mean() else math.inf)
            row.update({f"{m}_ours": x.mean(), f"{m}_ours_sd": x.std(ddof=1),
                        f"{m}_original": y.mean(), f"{m}_original_sd": y.std(ddof=1),
                        f"{m}_z": z, f"{m}_agree": abs(z) < 2})
            agree &= abs(z) < 2
        row["agree"] = agree
        rows.append(row)
    return pd.DataFrame(rows)


MODELS = ("default", "reference", "calibrated")


def model_config(config, model: str, changes: Mapping | None = None):
    """`config` with the model choices of `model`, then `changes` (Config fields):
    "default" leaves it as the sweep file says; "reference" applies `Config.reference()`'s
    choices (the original code's), keeping what the file sets apart from those (n_robots,
    horizon, ...)."""
    from .config import Config
    if model not in MODELS:
        raise ValueError(f"model={model!r} is not one of {MODELS}")
    if model != "default":
        model_cfg = Config.reference() if model == "reference" else Config.calibrated()
        ref, base = dataclasses.asdict(model_cfg), dataclasses.asdict(Config())
        moved = {k: v for k, v in ref.items() if v != base[k]}
        if config.n_robots != 5 or config.arena_size < 1.4:
            # the world file places five robots; other swarms start on the spawn grid
            moved.pop("start_poses", None)
        config = config.replace(**moved)
    return config.replace(**dict(changes or {}))


def model_params(model: str, changes: Mapping | None = None) -> dict:
    """Params values set on every setting of a sweep for `model`, then `changes`: the
    calibrated model's values (`calibrate.CALIBRATED_PARAMS`); none for the others."""
    if model not in MODELS:
        raise ValueError(f"model={model!r} is not one of {MODELS}")
    out = dict(CALIBRATED_PARAMS) if model == "calibrated" else {}
    out.update(changes or {})
    for k in out:
        if k not in PARAM_NAMES:
            raise ValueError(f"params: {k!r} is not a Params field; allowed {PARAM_NAMES}")
    return out


def _run_or_resume(msweep, sw, folder: Path, model: str, quiet: bool) -> None:
    """Run sweep `sw` into `folder`, continuing the finished chunks of an unfinished run
    there (an interrupted report: rerunning the command goes on where it stopped). An
    unfinished run of the sweep made otherwise (another seed, model, runs, ...) is refused
    rather than discarded or mixed in; one whose plan is damaged is started over."""
    resume = (folder / "chunks" / "plan.json").is_file()
    if not quiet:
        n = len(list((folder / "chunks").glob("chunk_*.parquet")))
        what = (f"resuming sweep {sw.name} ({n} finished chunk file(s) there)" if resume
                else f"running sweep {sw.name}")
        print(f"claims: {what} ({sw.n_settings} settings x {sw.runs} runs, {model} model, seed "
              f"{sw.seed}) into {folder}", flush=True)
    try:
        try:
            msweep.run(sw, folder.parent, quiet=True, resume=resume)
        except msweep.SweepError as e:
            if not e.damaged:
                raise
            if not quiet:   # its chunks cannot be trusted to belong
                print(f"claims: {folder / 'chunks' / 'plan.json'} is damaged; starting sweep "
                      f"{sw.name} over", flush=True)
            msweep.run(sw, folder.parent, quiet=True)
    except msweep.SweepError as e:
        if e.changed is None:                # another writer holds the folder, ...
            raise ValueError(str(e)) from None
        raise ValueError(
            f"{folder} holds an unfinished run of sweep {sw.name} made otherwise than asked "
            f"({e.changed}); pass another RESULTS folder, or --model/--seed/--runs as that run "
            "had them, or delete the folder to start it over") from None


def load_results(results: Path, names: Sequence[str], *, run_missing: bool = True,
                 runs: int | None = None, seed: int | None = None, model: str = "default",
                 config_changes: Mapping | None = None, param_changes: Mapping | None = None,
                 quiet: bool = False) -> dict[str, pd.DataFrame]:
    """Run tables by sweep name from RESULTS/<name>/runs.parquet; a missing one is run
    first (`sweeps/<name>.toml` with `model`'s choices, written there) when run_missing,
    else left out. If RESULTS itself holds runs.parquet it is taken as the paper sweep's
    folder and the others are looked for beside it. A folder made with another seed or
    Config than asked is refused (ValueError) rather than mixed in."""
    import json

    from . import sweep as msweep
    results = Path(results)
    if (results / "runs.parquet").is_file():
        folders = {n: results.parent / n for n in names}
        folders["paper"] = results
    else:
        folders = {n: results / n for n in names}
    out = {}
    for name in names:
        path = folders[name] / "runs.parquet"
        sw = msweep.load(msweep.resolve_file(name), runs=runs, seed=seed)
        sw = dataclasses.replace(sw, config=model_config(sw.config, model, config_changes))
        set_params = model_params(model, param_changes)
        if set_params:
            sw = dataclasses.replace(sw, params=sw.params.replace(
                **{k: np.full(sw.n_settings, v, np.float32) for k, v in set_params.items()}))
        if not path.is_file():
            if not run_missing:
                continue
            _run_or_resume(msweep, sw, folders[name], model, quiet)
        else:
            manifest = folders[name] / "manifest.json"
            if manifest.is_file():
                made = json.loads(manifest.read_text()).get("sweep", {})
                want = dataclasses.asdict(sw.config)
                diff = sorted(k for k, v in made.get("config", {}).items() if want.get(k) != v)
                what = [f"config fields {diff}"] if diff else []
                if seed is not None and made.get("seed") != sw.seed:
                    what.append(f"seed {made.get('seed')} there, {sw.seed} asked")
                if runs is not None and made.get("runs") != sw.runs:
                    what.append(f"runs {made.get('runs')} there, {sw.runs} asked")
                if what:
                    raise ValueError(
                        f"{folders[name]} was made with other settings than asked "
                        f"({'; '.join(what)}); pass another RESULTS folder or "
                        "--model/--seed/--runs to match it")
        df = pd.read_parquet(path)
        for k, v in set_params.items():
            if k not in df or not np.all(df[k].to_numpy(np.float32) == np.float32(v)):
                raise ValueError(f"{folders[name]} was made with other Params than asked "
                                 f"({k} = {v!r} wanted); pass another RESULTS folder")
        out[name] = df
    return out


# ---- report -------------------------------------------------------------------------

def _fmt(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{digits}f}"


def count(df: pd.DataFrame) -> tuple[int, int]:
    """(claims that hold, claims tested) of an `evaluate` table."""
    tested = df["verdict"] != "n/a"
    return int((df.loc[tested, "verdict"] == "holds").sum()), int(tested.sum())


def format_report(ours: pd.DataFrame, original: pd.DataFrame | None = None,
                  settings: pd.DataFrame | None = None, markdown: bool = False) -> str:
    """The claims table (ours beside the original's), counts, and the per-setting
    agreement table."""
    lines = []
    header = ["id", "claim", "effect (ours) [95 % CI]", "p", "ours", "robust"]
    if original is not None:
        header += ["original", "robust"]
    rows = []
    orig = original.set_index("id") if original is not None else None
    for _, r in ours.iterrows():
        if r["kind"] in ("lower_sd", "ratio_greater"):
            eff = f"ratio {_fmt(r['effect'])} [{_fmt(r['effect_ci_low'])}, {_fmt(r['effect_ci_high'])}]"
        elif r["verdict"] == "n/a":
            eff = "–"
        else:
            eff = (f"Δ {_fmt(r['diff'])} [{_fmt(r['diff_ci_low'])}, {_fmt(r['diff_ci_high'])}] "
                   f"({_fmt(100 * r['rel'], 2)} %)")
        row = [r["id"], r["statement"], eff, _fmt(r["p"]), r["verdict"], _fmt(r["robustness"], 2)]
        if orig is not None:
            o = orig.loc[r["id"]]
            row += [o["verdict"], _fmt(o["robustness"], 2)]
        rows.append(row)
    lines.append(_table(header, rows, markdown))
    k, m = count(ours)
    lines.append("")
    lines.append(f"{k} of {m} claims hold on our runs")
    if original is not None:
        k2, m2 = count(original)
        lines.append(f"{k2} of {m2} claims hold on the original project's runs")
        both = (ours["verdict"] != "n/a").to_numpy() & (original["verdict"] != "n/a").to_numpy()
        same = int((ours["verdict"].to_numpy()[both] == original["verdict"].to_numpy()[both]).sum())
        lines.append(f"same verdict as the original on {same} of {int(both.sum())} claims "
                     f"tested on both ({100 * same / max(int(both.sum()), 1):.0f} %)")
    if settings is not None and len(settings):
        lines.append("")
        h = ["setting", "N/T ours", "N/T original", "z", "d/N ours", "d/N original", "z", "agree"]
        rows = []
        for _, s in settings.iterrows():
            rows.append([s["label"],
                         f"{s[f'{NT}_ours']:.2f} ± {s[f'{NT}_ours_sd']:.2f}",
                         f"{s[f'{NT}_original']:.2f} ± {s[f'{NT}_original_sd']:.2f}",
                         f"{s[f'{NT}_z']:+.1f}",
                         f"{s[f'{DN}_ours']:.3f} ± {s[f'{DN}_ours_sd']:.3f}",
                         f"{s[f'{DN}_original']:.3f} ± {s[f'{DN}_original_sd']:.3f}",
                         f"{s[f'{DN}_z']:+.1f}", "yes" if s["agree"] else "no"])
        lines.append(_table(h, rows, markdown))
        lines.append("")
        lines.append(f"{int(settings['agree'].sum())} of {len(settings)} settings agree with the "
                     "original on both N/T and d/N (|z| < 2)")
    return "\n".join(lines)


def _table(header, rows, markdown: bool) -> str:
    if markdown:
        esc = lambda c: str(c).replace("|", "\\|")
        out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        out += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
        return "\n".join(out)
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()
    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])


def run(results="results", *, out=None, run_missing: bool = True, runs: int | None = None,
        seed: int | None = None, model: str = "default", config_changes: Mapping | None = None,
        param_changes: Mapping | None = None, sweeps: Sequence[str] | None = None,
        n_boot: int = 200, quiet: bool = False) -> dict:
    """The whole report: loads (or runs) the sweeps the claims need under `results`,
    tests every claim on them and on the original's runs, compares the 18 settings with
    the original's, writes claims.csv, claims.md and settings.csv to `out` (default
    RESULTS/claims) and returns {"ours", "original", "settings", "text"}."""
    from . import original as moriginal
    results = Path(results)
    names = sweeps_needed() if sweeps is None else tuple(sweeps)
    tables = load_results(results, names, run_missing=run_missing, runs=runs, seed=seed,
                          model=model, config_changes=config_changes,
                          param_changes=param_changes, quiet=quiet)
    if "paper" not in tables:
        raise FileNotFoundError(f"{results}: no paper sweep (runs.parquet) found; run "
                                "`python -m mjxswarm.sweep` or drop --no-run")
    theirs = moriginal.load()
    ours = evaluate(tables, n_boot=n_boot)
    orig = evaluate({"paper": theirs}, n_boot=n_boot)
    settings = compare_settings(tables["paper"], theirs)
    text = format_report(ours, orig, settings)
    md = format_report(ours, orig, settings, markdown=True)
    out = Path(out) if out is not None else (results if not (results / "runs.parquet").is_file()
                                             else results.parent) / "claims"
    out.mkdir(parents=True, exist_ok=True)
    both = ours.merge(orig[["id", "verdict", "robustness", "mean_a", "mean_b", "p"]],
                      on="id", suffixes=("", "_original"))
    mio.atomic_write_text(out / "claims.csv", both.to_csv(index=False))
    mio.atomic_write_text(out / "settings.csv", settings.to_csv(index=False))
    mio.atomic_write_text(out / "claims.md", "# The paper's claims on our runs and on the "
                          "original's\n\n" + md + "\n\n" + _legend() + "\n")
    return {"ours": ours, "original": orig, "settings": settings, "text": text, "out": out}


def _legend() -> str:
    return (f"Tests at alpha = {ALPHA}: orderings by one-sided Mann-Whitney U (strong words need "
            f"an effect >= {STRONG_EFFECT:.0%} of the larger mean); 'comparable' by two-sided "
            f"Mann-Whitney p >= alpha and TOST equivalence within ±{EQUIVALENCE_MARGIN:.0%} of the "
            "pooled mean; variance claims by a bootstrap of the SD ratio. Δ: mean difference "
            "A - B with its 95 % Welch t interval (relative to B's mean); robust: share of "
            "bootstrap resamples of the runs giving the same verdict. 'n/a': the original "
            "project has no runs of that setting or metric.")


def check_flags(parser, runs: int | None, boot: int) -> None:
    """A report command line's (claims, fidelity) --runs and --boot: a claim's test needs
    MIN_RUNS runs of each setting, so fewer would give a report of "n/a" only; robustness
    needs at least 10 bootstrap resamples."""
    if boot < 10:
        parser.error(f"--boot {boot}: allowed an integer >= 10")
    if runs is not None and runs < MIN_RUNS:
        parser.error(f"--runs {runs}: allowed an integer >= {MIN_RUNS} (a claim's test needs "
                     f"{MIN_RUNS} runs per setting)")


@mio.one_line_on_signals("the finished sweeps and their finished chunks are saved",
                         "rerun the same command to continue")
def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m mjxswarm.claims",
        description="Test the paper's claims on a sweep's runs and on the original project's runs.")
    p.add_argument("results", nargs="?", default="results",
                   help="folder holding <sweep>/runs.parquet (default: results; missing sweeps are run), "
                        "or a paper sweep's own folder")
    p.add_argument("--out", help="where to write claims.csv, claims.md, settings.csv (default RESULTS/claims)")
    p.add_argument("--no-run", action="store_true", help="do not run missing sweeps (their claims are n/a)")
    p.add_argument("--runs", type=int, help="runs per setting for sweeps that have to be run (default: the file's)")
    p.add_argument("--seed", type=mio.int_flag("--seed", 0, mio.MAX_SEED),
                   help="seed for sweeps that have to be run (default: the file's)")
    p.add_argument("--model", default="default", choices=MODELS,
                   help="model choices for sweeps that have to be run: the sweep files' (default), "
                        "the original code's (reference: Config.reference()) or the original code's "
                        "plus the calibrated open choices (calibrated: Config.calibrated() with "
                        "calibrate.CALIBRATED_PARAMS)")
    p.add_argument("--boot", type=int, default=200, help="bootstrap resamples for robustness (default 200)")
    p.add_argument("--quiet", action="store_true")
    mio.one_line_parser_error(p)
    a = p.parse_args(argv)
    host.use_cores_for(p)
    check_flags(p, a.runs, a.boot)
    try:
        res = run(a.results, out=a.out, run_missing=not a.no_run, runs=a.runs, seed=a.seed,
                  model=a.model, n_boot=a.boot, quiet=a.quiet)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(res["text"])
    print(f"\nwrote {res['out'] / 'claims.csv'}, {res['out'] / 'claims.md'}, {res['out'] / 'settings.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
