"""Validate the macroscopic model (mjxswarm.macro) against the cached microscopic runs.

Reads benchmarks/data/macro_sim_*.csv (made once by benchmarks/macro_simtable.py), fits
the model's one constant (Options.loss_rate) on FIT_SETTINGS only (--fit), and writes:

  benchmarks/data/macro_validation.csv   per setting: simulated mean +- s.e. and predicted
                                         N/T, S1/S2/S3 fractions, distance; error in %
  docs/figures/macro_nt.png              predicted vs simulated N/T per setting
  docs/figures/macro_fractions.png       state fractions over time, model vs simulation

and prints the tables and target checks as Markdown (for docs/macroscopic.md).

    nice python benchmarks/macro_validate.py [--fit] [--no-figures] [--out FILE.csv]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar
from scipy.stats import spearmanr

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from macro_simtable import DATA, TRACE_SETTINGS, grid_params  # noqa: E402

from mjxswarm import macro, presets  # noqa: E402
from mjxswarm.config import Config, Params  # noqa: E402
from mjxswarm.io import atomic_write_text  # noqa: E402

# The fit uses these two grid settings only (not among the paper's 18).
FIT_SETTINGS = ("theta=4,n=inf", "theta=6,n=10")
FIXED = ("fig3a", "fig3b", "fig3c", "fig3d", "fig3e", "fig3f")
COLS = ("tasks_per_min", "frac_s1", "frac_s2", "frac_s3", "distance_m")


def sim_means(part: str) -> pd.DataFrame:
    d = pd.read_csv(DATA / f"macro_sim_{part}.csv")
    g = d.groupby("label", sort=False)
    out = g[list(COLS)].mean()
    out["nt_se"] = g.tasks_per_min.std() / np.sqrt(g.size())
    out["runs"] = g.size()
    # split halves (runs 0-19 vs 20-39): how well the simulation ranks settings against itself
    half = d.run < d.run.median()
    out["nt_half1"] = d[half].groupby("label", sort=False).tasks_per_min.mean()
    out["nt_half2"] = d[~half].groupby("label", sort=False).tasks_per_min.mean()
    return out


def settings(part: str) -> tuple[Config, Params, list[str]]:
    if part.startswith("paper"):
        p, labels = presets.batch(), list(presets.NAMES)
    else:
        p, labels = grid_params()
    return (Config.reference() if "reference" in part else Config()), p, labels


def predict_table(part: str, options: macro.Options) -> pd.DataFrame:
    config, p, labels = settings(part)
    sim = sim_means(part).loc[labels]
    m = macro.evaluate(config, p, options)
    t = pd.DataFrame(index=labels)
    t["part"] = part
    for c in COLS:
        t[f"sim_{c}"] = sim[c].values
        t[f"macro_{c}"] = m[c]
    t["sim_nt_se"] = sim.nt_se.values
    t["sim_nt_half1"], t["sim_nt_half2"] = sim.nt_half1.values, sim.nt_half2.values
    t["err_pct"] = 100 * (t.macro_tasks_per_min / t.sim_tasks_per_min - 1)
    t["fitted_on"] = [lab in FIT_SETTINGS for lab in labels]
    return t


def fit(options: macro.Options) -> float:
    config, p, labels = settings("grid_default")
    sim = sim_means("grid_default").loc[list(FIT_SETTINGS)].tasks_per_min.values
    idx = [labels.index(s) for s in FIT_SETTINGS]
    sub = p[np.asarray(idx)]

    def loss(rate):
        m = macro.evaluate(config, sub, macro.Options(**{**options.__dict__, "loss_rate": float(rate)}))
        return float(np.sum(np.log(m["tasks_per_min"] / sim) ** 2))
    res = minimize_scalar(loss, bounds=(0.0, 2.0), method="bounded", options=dict(xatol=1e-3))
    return float(res.x)


def md_table(t: pd.DataFrame) -> str:
    lines = ["| setting | sim N/T (± s.e.) | macro N/T | error | sim S1/S2/S3 | macro S1/S2/S3 |",
             "|---|---|---|---|---|---|"]
    for lab, r in t.iterrows():
        mark = " (fit)" if r.fitted_on else ""
        lines.append(
            f"| {lab}{mark} | {r.sim_tasks_per_min:.2f} ± {r.sim_nt_se:.2f} | {r.macro_tasks_per_min:.2f} | "
            f"{r.err_pct:+.1f} % | {r.sim_frac_s1:.2f}/{r.sim_frac_s2:.2f}/{r.sim_frac_s3:.2f} | "
            f"{r.macro_frac_s1:.2f}/{r.macro_frac_s2:.2f}/{r.macro_frac_s3:.2f} |")
    return "\n".join(lines)


def summary(t: pd.DataFrame, name: str) -> str:
    val = t[~t.fitted_on]
    rho = spearmanr(val.sim_tasks_per_min, val.macro_tasks_per_min).correlation
    rho_sim = spearmanr(val.sim_nt_half1, val.sim_nt_half2).correlation
    fixed = val[val.index.isin(FIXED)]
    other = val[~val.index.isin(FIXED)]
    out = [f"**{name}** ({len(val)} validation settings): mean |error| "
           f"{val.err_pct.abs().mean():.1f} %, max {val.err_pct.abs().max():.1f} %; Spearman "
           f"(macro vs sim) {rho:.2f}; the simulation against itself (runs 0-19 vs 20-39) {rho_sim:.2f}."]
    if len(fixed):
        out.append(f"Fixed-threshold settings within 10 %: {int((fixed.err_pct.abs() <= 10).sum())}/{len(fixed)}; "
                   f"others within 20 %: {int((other.err_pct.abs() <= 20).sum())}/{len(other)}.")
    else:
        out.append(f"Within 10 %: {int((val.err_pct.abs() <= 10).sum())}/{len(val)}; within 20 %: "
                   f"{int((val.err_pct.abs() <= 20).sum())}/{len(val)}.")
    return " ".join(out)


def figures(tabs: dict, options: macro.Options, out_dir: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    ax = axes[0]
    for part, style in (("paper_default", dict(c="C0", marker="o", label="18 paper settings, default Config")),
                        ("grid_default", dict(c="C1", marker="s", label="theta x n grid, default Config")),
                        ("paper_reference", dict(c="C2", marker="^", label="18 paper settings, Config.reference()"))):
        if part not in tabs:
            continue
        t = tabs[part]
        ax.errorbar(t.sim_tasks_per_min, t.macro_tasks_per_min, xerr=1.96 * t.sim_nt_se, fmt="none",
                    ecolor=style["c"], alpha=0.4)
        ax.scatter(t.sim_tasks_per_min, t.macro_tasks_per_min, facecolors=np.where(t.fitted_on, "none", style["c"]),
                   edgecolors=style["c"], marker=style["marker"], label=style["label"])
    lim = [0, 18]
    ax.plot(lim, lim, "k-", lw=0.8)
    ax.fill_between(lim, [0.9 * v for v in lim], [1.1 * v for v in lim], color="k", alpha=0.08, label="±10 %")
    ax.set(xlim=lim, ylim=lim, xlabel="simulated N/T (tasks/min, 40 runs, 95 % CI)",
           ylabel="macroscopic model N/T", title="N/T per setting (open: the 2 fit settings)")
    ax.legend(fontsize=7, loc="upper left")
    ax = axes[1]
    t = tabs["paper_default"]
    x = np.arange(len(t))
    ax.bar(x - 0.2, t.sim_tasks_per_min, 0.4, yerr=1.96 * t.sim_nt_se, label="simulation (95 % CI)", color="C0")
    ax.bar(x + 0.2, t.macro_tasks_per_min, 0.4, label="macroscopic model", color="C3")
    ax.set_xticks(x, t.index, rotation=70, fontsize=8)
    ax.set(ylabel="N/T (tasks/min)", title="The 18 paper settings, default Config")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out_dir / "macro_nt.png", dpi=110)
    plt.close(fig)
    # state fractions over time
    tr = pd.read_csv(DATA / "macro_sim_traces_default.csv")
    fig, axes = plt.subplots(1, len(TRACE_SETTINGS), figsize=(14, 3.6), sharey=True)
    for ax, name in zip(axes, TRACE_SETTINGS):
        s = tr[tr.label == name]
        tsec = s.step.values * Config().dt
        k = 16   # smooth the per-step simulated fractions over ~1 s
        for col, c, lab in (("frac_s1", "C0", "S1"), ("frac_s2", "C1", "S2"), ("frac_s3", "C2", "S3")):
            y = np.convolve(s[col].values, np.ones(k) / k, mode="same")
            ax.plot(tsec, y, color=c, alpha=0.55, lw=1, label=f"sim {lab}")
        m = macro.trajectory(Config(), presets.get(name).params, options)
        for col, c in (("s1", "C0"), ("s2", "C1"), ("s3", "C2")):
            ax.plot(m["t"], m[col], color=c, lw=2, ls="--", label=f"macro {col.upper()}")
        ax.set(title=name, xlabel="time (s)")
    axes[0].set_ylabel("fraction of robots")
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle("State fractions over time: simulation (mean of 20 runs, seed 1) vs macroscopic model", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_dir / "macro_fractions.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fit", action="store_true", help="refit Options.loss_rate on FIT_SETTINGS")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--out", type=Path, default=DATA / "macro_validation.csv",
                    help="the validation table (CSV; default benchmarks/data/macro_validation.csv, "
                         "the committed record)")
    a = ap.parse_args(argv)
    options = macro.FITTED
    if a.fit:
        t0 = time.time()
        rate = fit(options)
        options = macro.Options(**{**options.__dict__, "loss_rate": round(rate, 4)})
        print(f"fitted loss_rate = {rate:.4f} 1/s on {FIT_SETTINGS} ({time.time() - t0:.0f} s); "
              f"macro.FITTED has {macro.FITTED.loss_rate}")
    tabs = {}
    for part in ("paper_default", "paper_default_seed1", "grid_default", "paper_reference"):
        if (DATA / f"macro_sim_{part}.csv").exists():
            tabs[part] = predict_table(part, options)
    all_t = pd.concat(tabs.values())
    atomic_write_text(a.out, all_t.to_csv(index_label="label"))
    for part, t in tabs.items():
        print(f"\n### {part}\n")
        print(md_table(t))
        print()
        print(summary(t, part))
    both = pd.concat([tabs["paper_default"], tabs["grid_default"]])
    print()
    print(summary(both, "paper + grid, default Config"))
    if not a.no_figures:
        figures(tabs, options, ROOT.parent / "docs" / "figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
