"""Parameter sweeps from TOML files: `python -m mjxswarm.sweep [FILE] [options]`.

A sweep file (schema in docs/sweeps.md) names settings (a list, as the paper's (a)-(f), or
the cartesian product of grid axes), runs per setting, seed and config overrides. The
sweep runs every (setting, run) pair as one flat batch through `sim.simulate_runs`, split into
chunks of equal size (the last one padded) so that one compiled program serves them all,
writes each finished chunk atomically, and ends with, under OUT/<name>/:

    runs.parquet    one row per run: setting, label, run, seed, every parameter, every metric
    summary.csv     per setting: mean, std, sem, 95 % t-interval of each metric, runs
    figure.png      one panel per metric, one bar per setting, error bars = SD (a two-axis
                    grid: heatmaps); also .pdf/.svg with --format
    manifest.json   sweep file, versions, devices, git revision, timings
    chunks/         plan.json and one parquet file per finished chunk (for --resume)

Run keys depend only on (seed, setting index, run index) (`sim.run_key`), so rows do not
depend on chunking, device count or interruptions.

Modules: schema (the file format and `Sweep`), plan (chunks), run (execution, resume,
summary, figure), __main__ (the command line); files.py finds the shipped sweep files.
"""
from __future__ import annotations

from typing import Sequence

from ..budget import memory_budget, per_arena_bytes
from ..files import default_sweep_file, resolve_file, sweeps_dir
from ..spec import SpecError
from .plan import auto_chunk_size, plan_chunks
from .run import _chunk_path, figure, run, summarise, textwrap_claim
from .schema import (BASE_KEYS, CONFIG_KEYS, DEFAULT_METRICS, GRID_KEYS, MAX_RUNS, MAX_SETTINGS,
                     SETTING_KEYS, TOP_KEYS, Sweep, SweepError, load, loads, parse, results_hash)


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m mjxswarm.sweep` (see __main__.py)."""
    from .__main__ import main as cli
    return cli(argv)


__all__ = ["Sweep", "SweepError", "load", "loads", "parse", "plan_chunks", "auto_chunk_size",
           "run", "summarise", "figure", "default_sweep_file", "sweeps_dir", "resolve_file",
           "main", "TOP_KEYS", "SETTING_KEYS", "BASE_KEYS", "CONFIG_KEYS", "GRID_KEYS",
           "DEFAULT_METRICS", "MAX_RUNS", "MAX_SETTINGS", "memory_budget", "per_arena_bytes",
           "results_hash", "textwrap_claim", "SpecError", "_chunk_path"]
