"""How often would a *perfect* model pass issue 11's settings target by chance?

    python benchmarks/fidelity_chance.py [--draws 200000] [--inflation 1.0 1.2] [--seed 0]

A perfect model draws its 40 runs of a setting from the same distribution as the original's
40. Then, per setting and metric, with A (ours, one per seed) and B (the original's, the same
sample for every seed) standard normal and the original's run-level correlation rho between
N/T and d/N in both, z = k (A - B) / sqrt(2), where k inflates the SD of each mean over the
independent-runs value the z uses (the runs are chains: k = 1 independent runs, about 1.2 at
a lag-1 autocorrelation of 0.2). A setting agrees when |z| < 2 on both metrics. Prints the
chance that at least `need` of the 18 settings agree on one seed and on every one of
`seeds` seeds (the seeds share B, so they are not independent), with and without 3c counted
as a sure miss (its d/N contradicts the original's own 3e: docs/fidelity.md).
"""
from __future__ import annotations

import argparse

import numpy as np

from mjxswarm import original


def run_level_correlation() -> dict[str, float]:
    """Per setting, the correlation of N/T and d/N over the original's runs."""
    runs = original.load()
    return {lab: float(np.corrcoef(g.tasks_per_min, g.distance_per_task)[0, 1])
            for lab, g in runs.groupby("label", sort=False)}


def agree_counts(rho: np.ndarray, draws: int, seeds: int, k: float,
                 rng: np.random.Generator) -> np.ndarray:
    """(draws, seeds) numbers of agreeing settings of a perfect model, rho (S,)."""
    s = len(rho)
    # a pair of correlated normals per (draw, setting): x, rho x + sqrt(1 - rho^2) y
    def pair(shape):
        x, y = rng.standard_normal(shape), rng.standard_normal(shape)
        return x, rho * x + np.sqrt(1 - rho ** 2) * y
    b1, b2 = pair((draws, 1, s))                       # the original's sample, shared
    a1, a2 = pair((draws, seeds, s))                   # ours, one per seed
    z1, z2 = k * (a1 - b1) / np.sqrt(2), k * (a2 - b2) / np.sqrt(2)
    return (np.abs(z1) < 2) & (np.abs(z2) < 2)         # (draws, seeds, S)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--draws", type=int, default=200_000)
    ap.add_argument("--inflation", type=float, nargs="+", default=[1.0, 1.2])
    ap.add_argument("--seeds", type=int, default=2, help="held-out seeds that must all pass")
    ap.add_argument("--need", type=int, default=16, help="settings that must agree (of 18)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.draws < 1000:
        ap.error(f"--draws must be at least 1000, got {args.draws}")
    corr = run_level_correlation()
    labels = list(corr)
    rho = np.array([corr[lab] for lab in labels])
    print(f"run-level correlation of N/T and d/N in the original's runs: mean {rho.mean():+.2f}, "
          f"range {rho.min():+.2f} to {rho.max():+.2f} over {len(rho)} settings")
    rng = np.random.default_rng(args.seed)
    i3c = labels.index("3c")
    print(f"{'k':>4} {'3c':>8} {'P(setting agrees)':>18} {'P(>=%d, one seed)' % args.need:>18} "
          f"{'P(>=%d, all %d seeds)' % (args.need, args.seeds):>22}")
    for k in args.inflation:
        ok = agree_counts(rho, args.draws, args.seeds, k, rng)
        for miss3c in (False, True):
            o = ok.copy()
            if miss3c:
                o[..., i3c] = False
            n = o.sum(-1)                                   # (draws, seeds)
            one = (n[:, 0] >= args.need).mean()
            every = (n >= args.need).all(-1).mean()
            se = np.sqrt(every * (1 - every) / args.draws)
            print(f"{k:4.2f} {'miss' if miss3c else 'as any':>8} {o.mean():18.3f} {one:18.3f} "
                  f"{every:15.3f} ± {se:.3f}")


if __name__ == "__main__":
    main()
