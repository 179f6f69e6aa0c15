"""Per-group summaries of run tables: mean, std, standard error, bootstrap interval.

`summarise(df, by, metrics)` gives one row per group with, for every metric m, the columns
m_mean, m_std (sample, ddof=1), m_sem (std / sqrt(runs)), m_ci_low, m_ci_high (95 %
percentile bootstrap interval of the mean), plus `runs` (rows in the group). The bootstrap
is vectorised numpy and seeded per group, so a group's interval depends only on its own
values, n_boot and seed (not on the other groups or their order).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

__all__ = ["bootstrap_ci", "summarise", "format_table", "STATS"]

STATS = ("mean", "std", "sem", "ci_low", "ci_high")


def bootstrap_ci(values, n_boot: int = 1000, seed: int = 0, level: float = 0.95
                 ) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of `values` (NaNs dropped).

    Resamples with replacement n_boot times in one (n_boot, n) draw. One value gives a
    zero-width interval at that value; no values give (nan, nan).
    """
    if not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise ValueError(f"n_boot={n_boot!r} is out of range: allowed an integer >= 1")
    if not 0 < level < 1:
        raise ValueError(f"level={level!r} is out of range: allowed 0 < level < 1")
    x = np.asarray(values, dtype=np.float64).ravel()
    x = x[~np.isnan(x)]
    if x.size == 0:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    means = x[idx].mean(axis=1)
    tail = (1 - level) / 2 * 100
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return (float(lo), float(hi))


def summarise(df: pd.DataFrame, by, metrics: Sequence[str], n_boot: int = 1000,
              seed: int = 0, level: float = 0.95) -> pd.DataFrame:
    """One row per group of `by` (a column name or list), in order of first appearance:
    the `by` columns, `runs`, then m_mean, m_std, m_sem, m_ci_low, m_ci_high per metric."""
    by = [by] if isinstance(by, str) else list(by)
    missing = [c for c in [*by, *metrics] if c not in df.columns]
    if missing:
        raise ValueError(f"columns {missing} not in the table: it has {list(df.columns)}")
    rows = []
    for key, group in df.groupby(by, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        row = dict(zip(by, key))
        row["runs"] = len(group)
        for m in metrics:
            x = group[m].to_numpy(dtype=np.float64)
            x = x[~np.isnan(x)]
            n = x.size
            std = float(np.std(x, ddof=1)) if n > 1 else (0.0 if n == 1 else float("nan"))
            lo, hi = bootstrap_ci(x, n_boot, seed, level)
            row[f"{m}_mean"] = float(np.mean(x)) if n else float("nan")
            row[f"{m}_std"] = std
            row[f"{m}_sem"] = std / np.sqrt(n) if n else float("nan")
            row[f"{m}_ci_low"] = lo
            row[f"{m}_ci_high"] = hi
        rows.append(row)
    columns = [*by, "runs", *(f"{m}_{s}" for m in metrics for s in STATS)]
    return pd.DataFrame(rows, columns=columns)


def format_table(summary: pd.DataFrame, metrics: Sequence[str], digits: int = 3,
                 index: Sequence[str] | None = None) -> str:
    """Plain-text table: the group columns (`index`, default every column before `runs`),
    runs, and per metric "mean ± std [ci_low, ci_high]"."""
    cols = list(summary.columns)
    if index is None:
        index = cols[: cols.index("runs")] if "runs" in cols else []
    header = [*index, "runs", *metrics]
    body = []
    for _, r in summary.iterrows():
        cells = [str(r[c]) for c in index] + [str(int(r["runs"]))]
        for m in metrics:
            cells.append(f"{r[f'{m}_mean']:.{digits}f} ± {r[f'{m}_std']:.{digits}f} "
                         f"[{r[f'{m}_ci_low']:.{digits}f}, {r[f'{m}_ci_high']:.{digits}f}]")
        body.append(cells)
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h)
              for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()
    out = [line(header), line(["-" * w for w in widths])]
    out += [line(b) for b in body]
    return "\n".join(out)
