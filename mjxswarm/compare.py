"""Paired comparisons of runs on the same keys.

`python -m mjxswarm.compare A B` compares two output folders (sweeps or tuning runs, e.g.
the same sweep file on two backends, at two revisions or with a changed Config): runs are
paired by (label, run, seed), which share their run key and so their initial state and
event stream; per setting and metric it prints the mean of A, of B and of the paired
difference B − A with its 95 % t-interval (`mjxswarm.tables`; n/a below 3 pairs), says what
differs between the two Configs, and writes a figure of the differences.
`agreement(config)` runs the planar and MJX backends on the same settings, runs and seeds.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np
import pandas as pd

from . import presets
from . import io as mio
from .config import Config, Params
from .metrics import PAPER_METRICS
from .sim import simulate

if TYPE_CHECKING:
    from matplotlib.figure import Figure

METRICS = PAPER_METRICS


def agreement(config: Config, names: Sequence[str] = ("fig3a", "fig5b", "fig9a"), runs: int = 40,
              seed: int = 0) -> pd.DataFrame:
    """Run every preset in `names` `runs` times on both backends (one compiled call per
    backend, same keys) and compare their means.

    Returns one row per (setting, metric) of METRICS: the planar and MJX means, diff =
    mjx - planar, combined_se = sqrt(se_planar^2 + se_mjx^2) (se = sample std /
    sqrt(runs)) and z = diff / combined_se.
    """
    if not isinstance(runs, (int, np.integer)) or runs < 2:
        raise ValueError(f"runs={runs!r} is out of range: allowed an integer >= 2 (for a std)")
    params = Params.stack([presets.get(n).params for n in names])
    tables = {b: simulate(config.replace(backend=b), params, runs=runs, seed=seed)
              for b in ("planar", "mjx")}
    rows = []
    for s, name in enumerate(names):
        for metric in METRICS:
            a = tables["planar"].loc[tables["planar"].setting == s, metric].to_numpy(float)
            b = tables["mjx"].loc[tables["mjx"].setting == s, metric].to_numpy(float)
            se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
            diff = b.mean() - a.mean()
            rows.append(dict(setting=name, metric=metric, planar=a.mean(), mjx=b.mean(),
                             diff=diff, combined_se=se, z=diff / se if se > 0 else 0.0))
    return pd.DataFrame(rows)


# ---- two output folders -----------------------------------------------------------------

def paired(a: pd.DataFrame, b: pd.DataFrame, metrics: Sequence[str], level: float = 0.95
           ) -> pd.DataFrame:
    """Paired differences B − A of two run tables (columns label, run, seed, metrics).

    Rows are matched on (label, run, seed). Returns one row per (label, metric): pairs,
    mean_a, mean_b, diff (mean of the per-run differences), sd of the differences,
    ci_low, ci_high (t-interval of the mean difference; NaN below tables.MIN_RUNS pairs)."""
    from . import tables
    keys = ["label", "run", "seed"]
    missing = [m for m in metrics if m not in a.columns or m not in b.columns]
    if missing:
        raise ValueError(f"metrics {missing} are not in both run tables")
    both = a[keys + list(metrics)].merge(b[keys + list(metrics)], on=keys, suffixes=("_a", "_b"))
    rows = []
    for label, g in both.groupby("label", sort=False):
        for m in metrics:
            d = (g[f"{m}_b"] - g[f"{m}_a"]).to_numpy(np.float64)
            lo, hi = tables.mean_ci(d, level, warn=False)
            rows.append({"label": label, "metric": m, "pairs": int(d.size),
                         "mean_a": float(g[f"{m}_a"].mean()), "mean_b": float(g[f"{m}_b"].mean()),
                         "diff": float(d.mean()),
                         "sd": float(d.std(ddof=1)) if d.size > 1 else float("nan"),
                         "ci_low": lo, "ci_high": hi})
    return pd.DataFrame(rows, columns=["label", "metric", "pairs", "mean_a", "mean_b", "diff",
                                       "sd", "ci_low", "ci_high"])


def identical_runs(table: pd.DataFrame) -> bool:
    """Whether every paired difference of `paired`'s table is exactly zero (each row's mean
    and sd of the differences 0: the two folders hold the same values)."""
    if table.empty:
        return False
    sd = table["sd"].fillna(0.0)
    return bool(((table["diff"] == 0) & (sd == 0)).all())


def config_differences(a: Config, b: Config) -> dict:
    """{field: (value in A, value in B)} for every Config field that differs."""
    import dataclasses
    da, db = dataclasses.asdict(a), dataclasses.asdict(b)
    return {k: (da[k], db[k]) for k in da if da[k] != db[k]}


def difference_figure(table: pd.DataFrame, metrics: Sequence[str], *, title: str,
                      subtitle: str) -> "Figure":
    """One panel per metric: the mean paired difference B − A per setting, error bars =
    95 % t-interval (none where too few pairs), a zero line."""
    from matplotlib.figure import Figure

    from .plots import _metric_label
    labels = list(dict.fromkeys(table["label"]))
    n = len(labels)
    width = max(7.0, (0.45 * n + 1.8) * len(metrics))
    fig = Figure(figsize=(width, 4.4))
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    for ax, m in zip(axes, metrics):
        t = table[table.metric == m].set_index("label").reindex(labels)
        x = np.arange(n)
        ax.bar(x, t["diff"], color=np.where(t["diff"] >= 0, "C0", "C3"), edgecolor="black",
               linewidth=0.5)
        ok = np.isfinite(t["ci_low"]).to_numpy() & np.isfinite(t["ci_high"]).to_numpy()
        if ok.any():
            ax.errorbar(x[ok], t["diff"][ok],
                        yerr=[(t["diff"] - t["ci_low"])[ok], (t["ci_high"] - t["diff"])[ok]],
                        fmt="none", ecolor="black", elinewidth=0.8, capsize=3)
        ax.axhline(0, color="black", lw=0.7)
        ax.set_xticks(x, labels, rotation=45 if max(map(len, labels)) > 4 else 0,
                      ha="right" if max(map(len, labels)) > 4 else "center", fontsize=8)
        ax.set_xlabel("setting", fontsize=8)
        ax.set_ylabel("B − A: " + _metric_label(m), fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    pairs = table["pairs"]
    note = (f"bars: mean paired difference B − A over n = {pairs.min()}"
            + (f"–{pairs.max()}" if pairs.max() != pairs.min() else "")
            + " paired runs per setting (same run keys); error bars: 95 % t-interval")
    fig.suptitle(title, fontsize=11)
    fig.text(0.5, 0.905, subtitle, ha="center", va="top", fontsize=8, color="0.25")
    fig.text(0.01, 0.015, note, fontsize=7.5, ha="left", va="bottom")
    fig.subplots_adjust(top=0.8, bottom=0.25 if n and max(map(len, labels)) > 4 else 0.2,
                        left=0.8 / width, right=1 - 0.2 / width, wspace=0.35)
    return fig


@mio.one_line_on_signals("an earlier figure of that name is left as it was", "rerun it to start over")
def main(argv: Sequence[str] | None = None) -> int:
    """`python -m mjxswarm.compare A B [--metrics M,...] [-o FILE] [--format FMT]`."""
    from . import plots, results, tables
    p = argparse.ArgumentParser(
        prog="python -m mjxswarm.compare",
        description="Paired differences B − A between two output folders (sweeps or PSO runs) "
                    "whose runs share their keys (same label, run and seed), with 95 %% "
                    "t-intervals, and a figure of them.",
        epilog="Example: python -m mjxswarm.compare results/planar/paper results/mjx/paper")
    p.add_argument("a", metavar="A", help="output folder A (holds manifest.json)")
    p.add_argument("b", metavar="B", help="output folder B")
    p.add_argument("--metrics", default="tasks_per_min,one_minus_d_per_n",
                   help="comma-separated metrics (default: tasks_per_min,one_minus_d_per_n)")
    p.add_argument("-o", "--output", default="compare.png",
                   help="figure file (default compare.png; its suffix is replaced per --format)")
    p.add_argument("--format", default=None, metavar="FMT",
                   help="figure format(s): png, pdf, svg (default: the suffix of -o)")
    mio.one_line_parser_error(p)
    args = p.parse_args(argv)
    try:
        ra, rb = results.load(args.a), results.load(args.b)
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        table = paired(ra.runs, rb.runs, metrics)
        formats = plots.parse_formats(args.format or Path(args.output).suffix or "png")
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if table.empty:
        print(f"error: no runs of {args.a} and {args.b} share (label, run, seed): they cannot be "
              "paired; run the same sweep file (same seed) into both", file=sys.stderr)
        return 2
    print(f"A: {ra.path}\nB: {rb.path}")
    diffs = config_differences(ra.config, rb.config)
    print("Config: " + ("same" if not diffs else
                        "; ".join(f"{k}: {va!r} in A, {vb!r} in B" for k, (va, vb) in diffs.items())))
    unpaired = len(ra.runs) + len(rb.runs) - 2 * int(table.groupby("label")["pairs"].first().sum())
    if unpaired:
        print(f"note: {unpaired} runs have no partner in the other folder and are left out")
    if ra.path.resolve() == rb.path.resolve():
        print("note: A and B are the same folder: every difference below is zero by construction")
    elif identical_runs(table):
        print("note: every paired run has the same values in A and B (the metrics compared): "
              "the differences below are exactly zero")
    print()
    header = f"{'setting':10s} {'metric':20s} {'pairs':>5s} {'A':>9s} {'B':>9s} {'B - A':>9s}  95 % t-interval"
    print(header)
    print("-" * len(header))
    for _, r in table.iterrows():
        ci = ("n/a (fewer than %d pairs)" % tables.MIN_RUNS if not np.isfinite(r.ci_low)
              else f"[{r.ci_low:+.3f}, {r.ci_high:+.3f}]")
        print(f"{str(r.label):10s} {r.metric:20s} {r.pairs:5d} {r.mean_a:9.3f} {r.mean_b:9.3f} "
              f"{r['diff']:+9.3f}  {ci}")
    title = f"{rb.manifest.get('input', {}).get('name', rb.path.name)} (B) − " \
            f"{ra.manifest.get('input', {}).get('name', ra.path.name)} (A), paired by run"
    sub = ("Config differs: " + ", ".join(f"{k} {va} → {vb}" for k, (va, vb) in diffs.items())
           if diffs else "same Config") + f"; A = {ra.path}, B = {rb.path}"
    fig = difference_figure(table, metrics, title=title, subtitle=sub)
    written = plots.save(fig, args.output, formats)
    for f in written.values():
        print(f"figure: {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
