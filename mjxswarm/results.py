"""Reading an output folder back: `mjxswarm.results.load(DIR)`.

A sweep folder (`python -m mjxswarm.sweep`) holds runs.parquet, summary.csv, manifest.json;
a tuning folder (`python -m mjxswarm.pso`) holds final.parquet, history.parquet, best.json,
manifest.json. `load` returns what either holds, with the resolved `Config` rebuilt from
the Parquet metadata (or the manifest), so a later analysis never guesses the horizon,
the backend or the camera model of the runs it reads.

The Parquet files carry, under the key "mjxswarm" of their key-value metadata (see
`mjxswarm.io.read_parquet_metadata`): schema_version, kind, the full Config (`config`),
the Config fields that differ from the defaults (`config_changed`), the parameters that
vary between settings (`varying_params`), seed, runs per setting, package version and git
revision.
"""
from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import pandas as pd

from . import io as mio
from .metrics import PAPER_METRICS
from .config import FUNCTION_FIELDS, PARAM_NAMES, Config, Params

__all__ = ["Results", "load", "table_metadata", "config_changes", "SCHEMA_VERSION"]

SCHEMA_VERSION = mio.SCHEMA_VERSION
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Config)}


def config_changes(config: Config) -> dict:
    """The Config fields whose value differs from the default (e.g. {"horizon_s": 60.0})."""
    return {k: v for k, v in dataclasses.asdict(config).items() if _DEFAULTS.get(k) != v}


def table_metadata(kind: str, config: Config, **extra: Any) -> dict:
    """The metadata our Parquet files carry (mio.atomic_write_parquet(..., metadata=))."""
    from . import __version__
    return {"kind": kind, "config": dataclasses.asdict(config),
            "config_changed": config_changes(config), "version": __version__,
            "git_revision": mio.git_revision(), **extra}


@dataclasses.dataclass(frozen=True)
class Results:
    """An output folder's contents. kind: "sweep" or "pso"; runs: one row per run (sweep:
    runs.parquet; PSO: final.parquet, the final re-evaluation); summary: per setting (sweep:
    summary.csv; PSO: recomputed from the final runs by label); manifest: manifest.json;
    config: the resolved Config the runs used; metadata: the runs table's Parquet metadata;
    best (PSO: best.json) and history (PSO: history.parquet), else None."""

    path: Path
    kind: str
    runs: pd.DataFrame
    summary: pd.DataFrame
    manifest: dict
    config: Config
    metadata: dict
    best: dict | None = None
    history: pd.DataFrame | None = None

    @property
    def metrics(self) -> list[str]:
        """Metric columns of the summary (those with a _mean column)."""
        return [c[:-5] for c in self.summary.columns if c.endswith("_mean")]


def _config_from(meta: dict, manifest: dict, where: Path) -> Config:
    cfg = meta.get("config")
    if cfg is None:   # written before the metadata existed: the manifest has it
        inp = manifest.get("input") or manifest.get("sweep") or {}
        cfg = inp.get("config") or manifest.get("config")
    if cfg is None:
        raise ValueError(f"{where}: no Config in the Parquet metadata or the manifest")
    # a user's function (Config.response, .modulation) is stored by name only: not rebuilt
    known = {f.name for f in dataclasses.fields(Config)} - set(FUNCTION_FIELDS)
    return Config(**{k: v for k, v in cfg.items() if k in known})


def row_params(row: Any) -> Params:
    """The Params of one row of a run table (runs.parquet, final.parquet: every Params
    field is a column)."""
    return Params(**{k: float(row[k]) for k in PARAM_NAMES})


def load(path: str | os.PathLike) -> Results:
    """The runs, summary, manifest and Config of a sweep or tuning output folder
    (DIR/<name>/ as the command lines print it)."""
    from . import tables
    d = Path(path)
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: no such folder (give the folder holding manifest.json, "
                                "e.g. results/paper)")
    man_path = d / "manifest.json"
    manifest = json.loads(man_path.read_text()) if man_path.is_file() else {}
    if (d / "runs.parquet").is_file():
        runs_path = d / "runs.parquet"
        meta = mio.read_parquet_metadata(runs_path)
        runs = pd.read_parquet(runs_path)
        summary = pd.read_csv(d / "summary.csv") if (d / "summary.csv").is_file() else None
        config = _config_from(meta, manifest, d)
        if summary is None:
            from .metrics import metric_names
            summary = tables.summarise(runs, ["setting", "label"], list(metric_names(config)))
        return Results(d, "sweep", runs, summary, manifest, config, meta)
    if (d / "final.parquet").is_file():
        runs_path = d / "final.parquet"
        meta = mio.read_parquet_metadata(runs_path)
        runs = pd.read_parquet(runs_path)
        metrics = [m for m in (*PAPER_METRICS, "score") if m in runs]
        summary = tables.summarise(runs, "label", metrics)
        best = json.loads((d / "best.json").read_text()) if (d / "best.json").is_file() else None
        history = (pd.read_parquet(d / "history.parquet")
                   if (d / "history.parquet").is_file() else None)
        return Results(d, "pso", runs, summary, manifest, _config_from(meta, manifest, d), meta,
                       best=best, history=history)
    raise FileNotFoundError(f"{d}: neither runs.parquet (a sweep) nor final.parquet (a tuning "
                            "run) is there; is the run finished?")
