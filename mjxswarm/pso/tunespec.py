"""PSO tuning files (TOML): the search space, the base setting, the objective, the budget.

Schema (docs/pso.md has the long form):

    name = "pso_private_adaptive"      # optional, default: the file's stem; output DIR/<name>/
    description = "..."                # optional
    strategy = "private_adaptive"      # private_fixed | private_adaptive | private_specialised | public
    compare = ["fig5a", "fig5b"]       # optional; default: the strategy's figure of the paper

    [config]   # optional Config overrides (structure: horizon_s, n_events, backend, ...)

    [base]     # the starting setting, as in sweep files: every field not searched comes from it
    preset = "fig5b"                   # optional preset; then Params fields override it
    theta_up = 1.0

    [search.theta]                     # one table per searched Params field
    lower = 2.0
    upper = 12.0
    scale = "linear"                   # linear | log | inverse (see space.py)
    inf_above = 300.0                  # only for scale = "log" with upper = "inf"

    [objective]
    mode = "weighted"                  # weighted | pareto
    weights = { tasks_per_min = 1.0, one_minus_d_per_n = 1.0 }
    scales = { tasks_per_min = 10.0, one_minus_d_per_n = 1.0 }

    [pso]
    particles = 20, iterations = 30, runs = 40, final_runs = 200, final_candidates = 5,
    seed = 0, seed_preset = true, and any PSOOptions field (topology, neighbours, inertia,
    cognitive, social, velocity_clamp, boundary, reevaluate, contenders, initial,
    archive_size); unset ones: FILE_DEFAULTS, then PSOOptions' own

`load(path)` returns a `TuneSpec`; every problem is a located `SpecError`.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

from .. import presets
from ..io import MAX_SEED   # run keys use 32-bit words: larger seeds would wrap
from ..config import PARAM_NAMES, Config, Params
from ..spec import Spec, SpecError, base_table, config_table
from ..spec import load as load_spec
from ..spec import loads as loads_spec
from .core import BOUNDS_MODES, INITIAL, TOPOLOGIES, PSOOptions
from .space import SCALES, Dimension, Space

METRICS = ("tasks_per_min", "one_minus_d_per_n")
DEFAULT_SCALES = {"tasks_per_min": 10.0, "one_minus_d_per_n": 1.0}
MODES = ("weighted", "pareto")

# Fields that make a strategy what it is; a strategy may search (and set nonzero) only its
# own. Other fields (theta, steepness, theta_up, saturation, ...) are free everywhere.
_STRATEGY_FIELDS = ("delta_theta", "spec_down", "spec_up", "alpha", "beta")
STRATEGIES = {
    "private_fixed": dict(fields=(), figure="fig3_4"),
    "private_adaptive": dict(fields=("delta_theta",), figure="fig5_6"),
    "private_specialised": dict(fields=("delta_theta", "spec_down", "spec_up"), figure="fig7_8"),
    "public": dict(fields=("delta_theta", "alpha", "beta"), figure="fig9_10"),
}

TOP_KEYS = ("name", "description", "strategy", "compare", "config", "base", "search",
            "objective", "pso")
SEARCH_KEYS = ("lower", "upper", "scale", "inf_above")
OBJECTIVE_KEYS = ("mode", "weights", "scales")
RUN_KEYS = ("particles", "iterations", "runs", "final_runs", "final_candidates", "seed",
            "seed_preset")
OPTION_KEYS = ("topology", "neighbours", "inertia", "cognitive", "social", "velocity_clamp",
               "boundary", "reevaluate", "contenders", "initial", "archive_size", "informants")
# swarm options a file does not set: minimize's defaults (the winners of
# benchmarks/bench_tuners.py, docs/pso.md); contenders applies to the weighted mode only
FILE_DEFAULTS = {"weighted": dict(topology="fips", inertia=0.7298, contenders=5),
                 "pareto": dict(inertia=0.6, archive_size=20)}


@dataclasses.dataclass(frozen=True)
class TuneSpec:
    """A checked tuning file. `space` holds the base Params and the searched dimensions."""
    name: str
    description: str
    path: str | None
    text: str
    preset: str | None
    strategy: str
    compare: tuple[str, ...]
    config: Config
    space: Space
    mode: str
    weights: dict
    scales: dict
    particles: int
    iterations: int
    runs: int
    final_runs: int
    final_candidates: int
    seed: int
    seed_preset: bool
    options: PSOOptions

    def with_overrides(self, **changes: Any) -> "TuneSpec":
        """The spec with command-line overrides (particles, iterations, runs, seed) applied
        and checked."""
        changes = {k: v for k, v in changes.items() if v is not None}
        for k, v in changes.items():
            if k not in ("particles", "iterations", "runs", "seed"):
                raise ValueError(f"unknown override {k!r}: allowed particles, iterations, runs, seed")
            low = 0 if k == "seed" else (2 if k == "particles" else 1)
            high = MAX_SEED if k == "seed" else None
            if not isinstance(v, int) or isinstance(v, bool) or v < low or \
                    (high is not None and v > high):
                raise ValueError(f"--{k} {v!r} is out of range: allowed an integer >= {low}"
                                 + (f" and <= {high}" if high is not None else ""))
        out = dataclasses.replace(self, **changes)
        if "particles" in changes:
            p = changes["particles"]
            # fewer particles than contenders: every personal best is a contender
            out = dataclasses.replace(out, options=out.options.replace(
                particles=p, contenders=min(out.options.contenders, p),
                informants=min(out.options.informants, p)))
        out.check_size()
        return out

    def check_size(self) -> None:
        """Refuse, before any work, a plan that cannot run: setting ids of the run keys
        past 32 bits, or tables (one iteration's episodes, the history, the final
        re-evaluation) larger than the host can hold (`sim.check_rows`)."""
        from ..sim import MAX_ID, check_rows
        rows = self.options.rows
        last_id = self.iterations * rows       # the final re-evaluation's setting id
        if last_id > MAX_ID:
            raise ValueError(
                f"iterations x rows per iteration = {self.iterations} x {rows} = {last_id} "
                f"setting ids, over the {MAX_ID} of the 32-bit run keys: use fewer "
                "iterations or particles")
        check_rows(self.config, rows * self.runs, f"one PSO iteration ({rows} rows x "
                   f"{self.runs} runs)")
        check_rows(self.config, self.iterations * rows, "the PSO history")
        final = (self.final_candidates + 1 + len(self.compare)) * self.final_runs
        check_rows(self.config, final, "the PSO's final re-evaluation")

    def fingerprint(self) -> str:
        """Hash of everything that determines the result (file text, overrides, the
        resolved Config, base Params, search space, objective, swarm options and package
        version): a checkpoint from another spec is refused on --resume."""
        from .. import __version__
        blob = json.dumps(dict(
            text=self.text, particles=self.particles, iterations=self.iterations,
            runs=self.runs, seed=self.seed,
            # the resolved spec, so a TuneSpec changed in Python is not taken for the file's
            config=dataclasses.asdict(self.config), strategy=self.strategy,
            compare=list(self.compare), mode=self.mode, weights=self.weights,
            scales=self.scales, final_runs=self.final_runs,
            final_candidates=self.final_candidates, seed_preset=self.seed_preset,
            options=dataclasses.asdict(self.options),
            search={d.name: d.describe() for d in self.space.dims},
            base={k: v.tolist() for k, v in self.space.base.to_dict().items()},
            version=__version__), sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _number_or_inf(spec: Spec, keys, default=None) -> float:
    v = spec.lookup(keys, None)
    if v is None:
        if default is None:
            raise spec.error(keys[:-1], f"missing required key {keys[-1]!r}; valid keys here: "
                             f"{', '.join(SEARCH_KEYS)}")
        return default
    if isinstance(v, str) and v.strip().lower() in ("inf", "+inf", "infinity"):
        return math.inf
    return spec.value(keys, "float", allow_inf=True)


def from_spec(spec: Spec) -> TuneSpec:
    """Check a parsed file and build the TuneSpec; raises a located SpecError."""
    top = spec.check_keys((), TOP_KEYS, required=("strategy", "base", "search"))
    path = spec.path
    name = spec.value(("name",), "str", default=path.stem if path else "pso")
    if not name or any(c in name for c in "/\\") or name in (".", ".."):
        raise spec.error(("name",), f"= {name!r} is not allowed: a folder name without slashes")
    description = spec.value(("description",), "str", default="")
    # the [config] and [base] tables: read as sweep files read them (spec.config_table,
    # spec.base_table)
    config = config_table(spec)
    base_ = base_table(spec, required=True)
    preset, fixed, base = base_.preset, base_.values, base_.params
    strategy = spec.value(("strategy",), "str", choices=tuple(STRATEGIES))
    figure = STRATEGIES[strategy]["figure"]
    compare = spec.value(("compare",), "list", default=list(presets.FIGURES[figure]))
    if not compare:
        raise spec.error(("compare",), "= [] is not allowed: name at least one preset")
    if "compare" in top:
        for i in range(len(compare)):
            spec.value(("compare", i), "str", choices=presets.NAMES)

    # search space
    search = spec.value(("search",), "table")
    if not search:
        raise spec.error(("search",), f"is empty: add a [search.<field>] table for at least "
                         f"one of {', '.join(PARAM_NAMES)}")
    dims = []
    for field in search:
        if field not in PARAM_NAMES:
            raise spec.error(("search", field), f"unknown key {field!r}; valid keys here: "
                             f"{', '.join(PARAM_NAMES)}")
        keys = ("search", field)
        spec.check_keys(keys, SEARCH_KEYS, required=("lower", "upper"))
        lower = spec.value(keys + ("lower",), "float")
        upper = _number_or_inf(spec, keys + ("upper",))
        scale = spec.value(keys + ("scale",), "str", default="linear", choices=SCALES)
        inf_above = spec.lookup(keys + ("inf_above",), None)
        if inf_above is not None:
            inf_above = spec.value(keys + ("inf_above",), "float", lo=0, lo_open=True)
        if math.isinf(upper) and field != "steepness":
            raise spec.error(keys + ("upper",), f"= inf is not allowed for {field}: only "
                             "steepness (n) may reach inf")
        if field in _STRATEGY_FIELDS and field not in STRATEGIES[strategy]["fields"]:
            raise spec.error(keys, f"is not searched by strategy {strategy!r}: it searches "
                             f"{', '.join(STRATEGIES[strategy]['fields']) or 'none'} of "
                             f"{', '.join(_STRATEGY_FIELDS)}; choose another strategy")
        with spec.converting(keys, SEARCH_KEYS):
            dim = Dimension(field, lower, upper, scale, inf_above)
            # the bounds must be valid values of the field
            Params(**{field: dim.lower})
            Params(**{field: dim.upper})
        dims.append(dim)
    searched = {d.name for d in dims}
    for field in _STRATEGY_FIELDS:
        if field not in STRATEGIES[strategy]["fields"] and field not in searched:
            if float(getattr(base, field)) != 0.0:
                where = ("base", field) if field in fixed else ("base", "preset")
                raise spec.error(where, f"{field} = {float(getattr(base, field))} in the base "
                                 f"setting contradicts strategy {strategy!r} (which keeps it 0)")
    space = Space(tuple(dims), base)

    # objective
    objective = spec.value(("objective",), "table", default={})
    if objective:
        spec.check_keys(("objective",), OBJECTIVE_KEYS)
    mode = spec.value(("objective", "mode"), "str", default="weighted", choices=MODES)
    weights = {m: 1.0 for m in METRICS}
    scales = dict(DEFAULT_SCALES)
    for table, values, kw in (("weights", weights, dict(lo=0)),
                              ("scales", scales, dict(lo=0, lo_open=True))):
        if table in objective:
            given = spec.check_keys(("objective", table), METRICS)
            if table == "weights":
                values.update({m: 0.0 for m in METRICS})   # unnamed metrics weigh 0
            for m in given:
                values[m] = spec.value(("objective", table, m), "float", **kw)
    if not any(w > 0 for w in weights.values()):
        raise spec.error(("objective", "weights"), "are all 0: give at least one metric a weight > 0")

    # budget and swarm options
    pso = spec.value(("pso",), "table", default={})
    spec.check_keys(("pso",), RUN_KEYS + OPTION_KEYS) if pso else None
    k = ("pso",)
    particles = spec.value(k + ("particles",), "int", default=20, lo=2)
    iterations = spec.value(k + ("iterations",), "int", default=30, lo=1)
    runs = spec.value(k + ("runs",), "int", default=40, lo=1)
    final_runs = spec.value(k + ("final_runs",), "int", default=200, lo=2)
    final_candidates = spec.value(k + ("final_candidates",), "int", default=5, lo=1)
    seed = spec.value(k + ("seed",), "int", default=0, lo=0, hi=MAX_SEED)
    seed_preset = spec.value(k + ("seed_preset",), "bool", default=True)
    opt = {}
    kinds = dict(topology=("str", dict(choices=TOPOLOGIES)), neighbours=("int", dict(lo=1)),
                 inertia=("float", dict(lo=0)), cognitive=("float", dict(lo=0)),
                 social=("float", dict(lo=0)), velocity_clamp=("float", dict(lo=0, lo_open=True, hi=2)),
                 boundary=("str", dict(choices=BOUNDS_MODES)), reevaluate=("bool", {}),
                 contenders=("int", dict(lo=0)), initial=("str", dict(choices=INITIAL)),
                 archive_size=("int", dict(lo=1)), informants=("int", dict(lo=0)))
    for key, (kind, kw) in kinds.items():
        if key in pso:
            opt[key] = spec.value(k + (key,), kind, **kw)
    for key, value in FILE_DEFAULTS[mode].items():
        opt.setdefault(key, min(value, particles) if key == "contenders" else value)
    with spec.converting(("pso",), OPTION_KEYS + ("particles",)):
        options = PSOOptions(particles=particles, objectives=2 if mode == "pareto" else 1, **opt)
    out = TuneSpec(name=name, description=description, path=str(path) if path else None,
                   text=spec.text, preset=preset, strategy=strategy, compare=tuple(compare),
                   config=config, space=space, mode=mode, weights=weights, scales=scales,
                   particles=particles, iterations=iterations, runs=runs,
                   final_runs=final_runs, final_candidates=final_candidates, seed=seed,
                   seed_preset=seed_preset, options=options)
    try:
        out.check_size()
    except ValueError as e:
        raise spec.error(("pso",), str(e)) from None
    return out


def load(path: str | Path) -> TuneSpec:
    """Read, parse and check a tuning file."""
    return from_spec(load_spec(path))


def loads(text: str, path: str | Path | None = None) -> TuneSpec:
    """Parse and check tuning-file text (path only names it in errors)."""
    return from_spec(loads_spec(text, Path(path) if path else None))


__all__ = ["TuneSpec", "load", "loads", "from_spec", "SpecError", "STRATEGIES", "METRICS"]
