"""Sweep files: the schema (docs/sweeps.md), parsing a TOML text into a `Sweep`, and the
hash of what determines its results."""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from .. import metrics as mmetrics
from .. import presets, spec
from ..config import PARAM_NAMES, Config, Params

CONFIG_KEYS = spec.CONFIG_KEYS      # the [config] and [base] tables: spec.config_table, base_table
BASE_KEYS = spec.BASE_KEYS
TOP_KEYS = ("name", "description", "runs", "seed", "backend", "metrics", "claims",
            "config", "base", "settings", "grid")
SETTING_KEYS = ("label", "preset", "caption", "group") + PARAM_NAMES
GRID_KEYS = ("label",) + PARAM_NAMES
DEFAULT_METRICS = mmetrics.PAPER_METRICS
MAX_SETTINGS = 100_000   # settings per sweep (each is built and labelled in Python)
MAX_RUNS = 2**32         # runs per setting: run numbers are 32-bit words of the keys
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class SweepError(RuntimeError):
    """A sweep that cannot run as asked (e.g. --resume of a changed sweep file). For
    callers that word their own advice (the claims report): `changed` says what differs
    from the run a --resume would continue, `damaged` that its plan.json is unreadable."""

    def __init__(self, message: str, *, changed: str | None = None, damaged: bool = False):
        super().__init__(message)
        self.changed, self.damaged = changed, damaged


@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """A sweep file, resolved: S settings (params batched (S,)), runs each."""

    name: str
    description: str
    config: Config
    params: Params                 # (S,)
    labels: tuple
    captions: tuple
    groups: tuple                  # "" where a setting names no group
    axes: tuple                    # grid axis names; () for a list of settings
    runs: int
    seed: int
    metrics: tuple                 # shown in the figure and the printed table
    claims: tuple                  # the paper's statements about this figure
    source: str                    # the file's text
    path: str | None = None

    @property
    def n_settings(self) -> int:
        return len(self.labels)

    @property
    def total_runs(self) -> int:
        return self.n_settings * self.runs

    def fingerprint(self) -> dict:
        """What makes results differ: the file's text, and runs, seed and backend after
        command-line overrides, and "results", a hash of everything resolved that
        determines the rows (`results_hash`). A resumed sweep must match it exactly."""
        return {"sha256": hashlib.sha256(self.source.encode()).hexdigest(),
                "runs": self.runs, "seed": self.seed, "backend": self.config.backend,
                "results": results_hash(self)}


def results_hash(sweep: Sweep) -> str:
    """sha256 of what determines a sweep's rows: the resolved Config (every field), every
    setting's Params (float32 bits), labels and groups, runs per setting, seed and the
    package version. Equal hashes mean equal run tables (the simulator is deterministic);
    a sweep built in Python (e.g. with another Config) differs even with the same text."""
    from .. import __version__
    h = hashlib.sha256()
    h.update(json.dumps({"config": dataclasses.asdict(sweep.config), "labels": list(sweep.labels),
                         "groups": list(sweep.groups), "runs": sweep.runs, "seed": sweep.seed,
                         "n_settings": sweep.n_settings, "version": __version__},
                        sort_keys=True, default=str).encode())
    for name, values in sweep.params.to_dict().items():
        h.update(name.encode() + b"\0" + np.ascontiguousarray(values, np.float32).tobytes())
    return h.hexdigest()


# ---- loading ------------------------------------------------------------------------

def _number(sp: spec.Spec, keys) -> float:
    return sp.value(keys, "number", allow_inf=True)


def _preset_values(sp: spec.Spec, keys) -> dict | None:
    name = spec.preset_name(sp, keys)
    return None if name is None else presets.get(name).params.to_dict()


def _config(sp: spec.Spec, backend: str | None) -> Config:
    """The shared [config] table (spec.config_table), with the top-level `backend` key
    and the command line's --backend over it."""
    overrides = {}
    top = sp.value(("backend",), "str", default=None)
    if top is not None:
        if isinstance(sp.data.get("config"), dict) and "backend" in sp.data["config"]:
            raise sp.error(("backend",), "is set twice (top level and [config]): set it once")
        overrides["backend"] = top
    if backend is not None:
        overrides["backend"] = backend
    return spec.config_table(sp, overrides, overrides_at=("backend",))


def _fmt(v: float) -> str:
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:g}"


def _settings_list(sp, base_preset, base_values):
    items = sp.value(("settings",), "list")
    if not items:
        raise sp.error(("settings",), "is empty: give at least one [[settings]] table")
    out = []
    seen: dict = {}
    for i, _ in enumerate(items):
        keys = ("settings", i)
        table = sp.check_keys(keys, SETTING_KEYS, required=("label",))
        label = sp.value((*keys, "label"), "str")
        if not label:
            raise sp.error((*keys, "label"), "is empty: give each setting a label, e.g. \"a\"")
        if label in seen:
            raise sp.error((*keys, "label"), f"= {label!r} is used twice (also settings[{seen[label]}])")
        seen[label] = i
        values = dict(_preset_values(sp, (*keys, "preset")) or base_preset or {})
        values.update(base_values)
        values.update(spec.param_values(sp, keys, table))
        with sp.converting(keys, PARAM_NAMES):
            params = Params(**values)
        caption = sp.value((*keys, "caption"), "str", default="")
        group = sp.value((*keys, "group"), "str", default="")
        out.append((label, caption, group, params))
    return out, ()


def _grid(sp, base_preset, base_values):
    table = sp.check_keys(("grid",), GRID_KEYS)
    axes = [k for k in table if k != "label"]
    if not axes:
        raise sp.error(("grid",), f"has no axes: give one or more parameters, each with an "
                       f"array of values; valid keys: {', '.join(GRID_KEYS)}")
    values_of = {}
    for a in axes:
        vals = sp.value(("grid", a), "list")
        if not vals:
            raise sp.error(("grid", a), "is empty: give at least one value")
        vals = [_number(sp, ("grid", a, j)) for j in range(len(vals))]
        for j, v in enumerate(vals):
            if v in vals[:j]:
                raise sp.error(("grid", a, j), f"= {_fmt(v)} appears twice on this axis")
        with sp.converting(("grid",), PARAM_NAMES):
            Params(**{**(base_preset or {}), **base_values, a: vals})  # range check, axis line
        values_of[a] = vals
    size = math.prod(len(v) for v in values_of.values())
    if size > MAX_SETTINGS:
        raise sp.error(("grid",), f"has {size} points ({' x '.join(str(len(values_of[a])) for a in axes)}), "
                       f"over the limit of {MAX_SETTINGS} settings per sweep: use fewer values "
                       "or split it into several sweeps")
    fmt = sp.value(("grid", "label"), "str", default=None)
    out = []
    for combo in itertools.product(*(values_of[a] for a in axes)):
        point = dict(zip(axes, combo))
        if fmt is None:
            label = ", ".join(f"{a}={_fmt(v)}" for a, v in point.items())
        else:
            try:
                label = fmt.format(**point)
            except (KeyError, IndexError, ValueError) as e:
                raise sp.error(("grid", "label"), f"= {fmt!r} cannot be formatted ({e!r}): "
                               f"use the axis names {', '.join(axes)}, e.g. \"{{{axes[0]}:g}}\"")
        with sp.converting(("grid",), PARAM_NAMES):
            params = Params(**{**(base_preset or {}), **base_values, **point})
        out.append((label, "", "", params))
    labels = [o[0] for o in out]
    if len(set(labels)) != len(labels):
        raise sp.error(("grid", "label"), "gives the same label to two grid points: use every axis")
    return out, tuple(axes)


def parse(sp: spec.Spec, *, runs: int | None = None, seed: int | None = None,
          backend: str | None = None) -> Sweep:
    """A Sweep from a parsed spec; runs/seed/backend (command-line) override the file."""
    sp.check_keys((), TOP_KEYS, required=("name",))
    name = sp.value(("name",), "str")
    if not _NAME.match(name):
        raise sp.error(("name",), f"= {name!r} is not allowed: it names the output folder; use "
                       "letters, digits, '_', '-', '.' (starting with a letter or digit)")
    description = sp.value(("description",), "str", default="")
    file_runs = sp.value(("runs",), "int", default=40, lo=1, hi=MAX_RUNS)
    file_seed = sp.value(("seed",), "int", default=0, lo=0, hi=2**31 - 1)
    config = _config(sp, backend)
    base = spec.base_table(sp)
    base_preset, base_values = base.preset_values, base.values
    has_settings, has_grid = "settings" in sp.data, "grid" in sp.data
    if has_settings == has_grid:
        raise sp.error((), "needs exactly one of [[settings]] (a list of labelled settings) "
                       "and [grid] (axes of a cartesian product)"
                       + ("; it has both" if has_settings else "; it has neither"))
    rows, axes = (_settings_list if has_settings else _grid)(sp, base_preset, base_values)
    valid_metrics = mmetrics.metric_names(config)
    metric_list = sp.value(("metrics",), "list", default=list(DEFAULT_METRICS))
    if not metric_list:
        raise sp.error(("metrics",), "is empty: name at least one metric")
    if "metrics" in sp.data:
        for j, _ in enumerate(metric_list):
            sp.value(("metrics", j), "str", choices=valid_metrics)
    claims = sp.value(("claims",), "list", default=[])
    for j, _ in enumerate(claims):
        sp.value(("claims", j), "str")
    return Sweep(
        name=name, description=description, config=config,
        params=Params.stack([r[3] for r in rows]),
        labels=tuple(r[0] for r in rows), captions=tuple(r[1] for r in rows),
        groups=tuple(r[2] for r in rows), axes=axes,
        runs=file_runs if runs is None else runs, seed=file_seed if seed is None else seed,
        metrics=tuple(metric_list), claims=tuple(claims), source=sp.text,
        path=None if sp.path is None else str(sp.path))


def loads(text: str, path: str | Path | None = None, **overrides: Any) -> Sweep:
    """A Sweep from TOML text (see `parse` for the overrides)."""
    return parse(spec.loads(text, path), **overrides)


def load(path: str | Path, **overrides: Any) -> Sweep:
    """A Sweep from a TOML file (see `parse` for the overrides)."""
    return parse(spec.load(path), **overrides)


