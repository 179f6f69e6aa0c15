"""Calibration of the model's open choices against the original project's own runs:
`python -m mjxswarm.calibrate [FILE] [--out DIR] [--seed S] [--runs N] [--resume]`.

The original code (Bromind/DIS) fixes most of what the paper's text leaves open
(`Config.reference()`, docs/fidelity.md). What neither fixes is calibrated here with
mjxswarm's own PSO: continuous choices are `Params` fields searched in a box (one value for
every setting), discrete ones are enumerated (each value tried on its settings), on one seed;
the claims report is then run on seeds the calibration never saw (`python -m
mjxswarm.fidelity`, `sweeps/fidelity.toml`).

The objective, `fidelity_loss`, is a function users can call: for each candidate, the 18
paper settings are simulated (`runs` runs each, chained where the Config says so, the same
run keys for every candidate so that candidates differ only by their values), and compared
with the original's runs setting by setting as in the claims report, by
z = (mean ours - mean theirs) / sqrt(sem_ours^2 + sem_theirs^2) on N/T and on d/N. The loss
is the mean over the 36 (setting, metric) pairs of min(|z|, cap): a smooth, bounded stand-in
for "settings agree (|z| < 2)" that one outlier cannot dominate. Lower is better; 0 is a
perfect match of every mean.

FILE (default `sweeps/pso_calibrate.toml`) gives `model` ("default" or "reference"), Config
`[config]` changes, `seed`, `runs`, `[search]` (Params field = [low, high]), `[[choices]]`
(name, param, values, optional labels the choice applies to), and `[pso]` (particles,
iterations, final_candidates, final_evaluations). Each choice is decided first, on the
settings it applies to, with the searched fields at their defaults; then one PSO searches
the continuous fields on every setting (`calibrate`). Writes OUT/calibration.json (each
choice's losses, the best values, loss, settings agreeing, convergence), OUT/calibration.md
and OUT/manifest.json. Every objective call's losses go to OUT/evaluations.npz as they are
computed (`Evaluations`), so an interrupted calibration continues with `--resume`, with the
same result as an uninterrupted one.
"""
from __future__ import annotations

import argparse
import sys
import time
import tomllib
from io import BytesIO
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from . import claims, original, presets
from .config import CALIBRATED_PARAMS, PARAM_NAMES, Config, Params

__all__ = ["PAPER_LABELS", "CALIBRATED_PARAMS", "Choice", "fidelity_loss", "load_file",
           "calibrate", "main"]


PAPER_LABELS = tuple(f"{f}{c}" for f, cs in (("3", "abcdef"), ("5", "abcd"), ("7", "abcd"),
                                             ("9", "abcd")) for c in cs)
METRICS = (claims.NT, claims.DN)


class Choice(tuple):
    """A discrete open choice: (name, param, values, labels); labels () = every setting."""
    __slots__ = ()

    def __new__(cls, name: str, param: str, values: Sequence[float], labels: Sequence[str] = ()):
        return super().__new__(cls, (name, param, tuple(float(v) for v in values), tuple(labels)))

    name = property(lambda s: s[0])
    param = property(lambda s: s[1])
    values = property(lambda s: s[2])
    labels = property(lambda s: s[3])


def _original_stats(labels: Sequence[str]) -> dict[str, np.ndarray]:
    """Per metric: (L, 3) arrays of the original's mean, variance (ddof 1) and run count."""
    runs = original.load()
    out = {}
    for m in METRICS:
        rows = []
        for label in labels:
            x = runs.loc[runs["label"].astype(str) == label, m].to_numpy(np.float64)
            if len(x) < 2:
                raise ValueError(f"labels: the original project has {len(x)} runs of {label!r}; "
                                 f"allowed the paper's settings {PAPER_LABELS}")
            rows.append((x.mean(), x.var(ddof=1), len(x)))
        out[m] = np.array(rows)
    return out


def z_scores(ours: Mapping[str, np.ndarray], theirs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """z of our runs against the original's per setting: ours[metric] (..., L, K) run values,
    theirs[metric] (L, 3) from `_original_stats`. Returns (..., L) per metric."""
    out = {}
    for m in METRICS:
        x = np.asarray(ours[m], np.float64)
        k = x.shape[-1]
        with np.errstate(invalid="ignore"):
            mean, var = x.mean(-1), x.var(-1, ddof=1)
        t_mean, t_var, t_n = theirs[m][:, 0], theirs[m][:, 1], theirs[m][:, 2]
        se = np.sqrt(var / k + t_var / t_n)
        out[m] = np.where(se > 0, (mean - t_mean) / np.where(se > 0, se, 1.0), 0.0)
    return out


def _check_names(names: Sequence[str], what: str) -> None:
    for n in names:
        if n not in PARAM_NAMES:
            raise ValueError(f"{what}: {n!r} is not a Params field; allowed {PARAM_NAMES}")


def fidelity_loss(config: Config, names: Sequence[str], values: Any, *, seed: int = 1,
                  runs: int = 40, labels: Sequence[str] = PAPER_LABELS, cap: float = 4.0,
                  overrides: Sequence[tuple[str, float, Sequence[str]]] = (),
                  return_details: bool = False):
    """Loss of each candidate against the original project's runs (module docstring).

    config: the model (e.g. `Config.reference()`); names: D Params fields; values (P, D)
    their candidate values, one row per candidate, the same value for every setting;
    overrides: (param, value, labels) set on those settings (labels () = all) before the
    candidate's values, for enumerated choices. Runs `runs` runs of each setting in `labels`
    (run keys from `seed`, identical across candidates). Returns the loss (P,) (lower is
    better), and with return_details=True also {"z": {metric: (P, L)}, "agree": (P,)
    settings with |z| < 2 on both metrics, "means": {metric: (P, L)}}.
    """
    from .execution import plan_for
    from .sim import _evaluate_chained, _run_keys, evaluate_fn
    _check_names(names, "names")
    values = np.atleast_2d(np.asarray(values, np.float64))
    if values.shape[1] != len(names):
        raise ValueError(f"values has shape {values.shape}: allowed (P, {len(names)}), one "
                         f"column per name {tuple(names)}")
    if not isinstance(runs, (int, np.integer)) or runs < 2:
        raise ValueError(f"runs={runs!r} is out of range: allowed an integer >= 2 (a z-score "
                         "needs a spread)")
    if not (isinstance(cap, (int, float)) and cap > 0):
        raise ValueError(f"cap={cap!r} is out of range: allowed a number > 0")
    labels = tuple(labels)
    theirs = _original_stats(labels)
    base = [presets.get("fig" + l).params for l in labels]
    for param, value, only in overrides:
        _check_names([param], "overrides")
        base = [p.replace(**{param: value}) if not only or l in only else p
                for p, l in zip(base, labels)]
    settings = [b.replace(**{n: float(v) for n, v in zip(names, row)})
                for row in values for b in base]
    params = Params.stack(settings)
    n_set = len(labels)
    # one program for the (L, K) keys (run_key called eagerly per run dispatched each of
    # its operations, L x K times)
    keys = _run_keys(seed, np.repeat(np.arange(n_set, dtype=np.uint32)[:, None], runs, 1),
                     np.tile(np.arange(runs, dtype=np.uint32), (n_set, 1)))   # (L, K, 2)
    keys = jnp.tile(keys, (len(values), 1, 1))                        # (P * L, K, 2)
    if config.chain_runs:     # run k of a setting continues run k - 1's controllers
        m = _evaluate_chained(config, plan_for(config, len(settings)), params, keys)
    else:
        flat = jax.tree_util.tree_map(lambda a: np.repeat(np.asarray(a), runs, axis=0), params)
        m = evaluate_fn(config, batch=len(settings) * runs)(flat, keys.reshape(-1, keys.shape[-1]))
    ours = {k: np.asarray(m[k]).reshape(len(values), n_set, runs) for k in METRICS}
    z = z_scores(ours, theirs)
    # a setting with no task in some run has no finite d/N: counted as a full miss (cap)
    capped = [np.where(np.isfinite(z[k]), np.minimum(np.abs(z[k]), cap), cap) for k in METRICS]
    loss = np.mean(capped, axis=(0, 2))
    if not return_details:
        return loss
    agree = np.all([np.abs(z[k]) < 2 for k in METRICS], axis=0).sum(-1)
    return loss, {"z": z, "agree": agree, "means": {k: ours[k].mean(-1) for k in METRICS}}


def load_file(path) -> dict:
    """The calibration file as a dict with checked fields (ValueError naming file and field)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f"{path}: {e}") from None
    allowed = {"name", "description", "model", "config", "seed", "runs", "search", "choices", "pso"}
    unknown = set(data) - allowed
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}: allowed {sorted(allowed)}")
    model = data.get("model", "reference")
    config = claims.model_config(Config(), model, data.get("config", {}))
    search = data.get("search", {})
    if not search:
        raise ValueError(f"{path}: [search] is empty: give at least one Params field = [low, high]")
    _check_names(search, f"{path}: [search]")
    bounds = []
    for n, b in search.items():
        if not (isinstance(b, list) and len(b) == 2 and all(isinstance(v, (int, float)) for v in b)
                and b[0] < b[1]):
            raise ValueError(f"{path}: search.{n} = {b!r}: allowed [low, high] with low < high")
        Params(**{n: b[0]}), Params(**{n: b[1]})      # inside the field's own bounds
        bounds.append((float(b[0]), float(b[1])))
    choices = []
    for i, c in enumerate(data.get("choices", [])):
        where = f"{path}: choices[{i}]"
        bad = set(c) - {"name", "param", "values", "labels", "description"}
        if bad:
            raise ValueError(f"{where}: unknown keys {sorted(bad)}")
        _check_names([c.get("param")], f"{where}.param")
        if c["param"] in search:
            raise ValueError(f"{where}.param = {c['param']!r} is also searched in [search]")
        vals = c.get("values")
        if not (isinstance(vals, list) and vals):
            raise ValueError(f"{where}.values = {vals!r}: allowed a non-empty list of numbers")
        for v in vals:
            Params(**{c["param"]: v})
        labs = c.get("labels", [])
        for l in labs:
            if l not in PAPER_LABELS:
                raise ValueError(f"{where}.labels: {l!r} is not one of {PAPER_LABELS}")
        choices.append(Choice(c.get("name", c["param"]), c["param"], vals, labs))
    pso = dict(particles=8, iterations=8, final_candidates=3, final_evaluations=1)
    for k, v in data.get("pso", {}).items():
        if k not in pso:
            raise ValueError(f"{path}: pso.{k}: unknown; allowed {sorted(pso)}")
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= (1 if k != "final_candidates" else 0)):
            raise ValueError(f"{path}: pso.{k} = {v!r}: allowed an integer >= 1")
        pso[k] = v
    return dict(name=data.get("name", path.stem), description=data.get("description", ""),
                model=model, config_changes=data.get("config", {}), config=config,
                seed=int(data.get("seed", 1)), runs=int(data.get("runs", 40)),
                names=tuple(search), bounds=bounds, choices=choices, pso=pso)


def _initial(spec: Mapping) -> np.ndarray:
    """The searched fields' Params defaults, clipped into the search box: where the
    discrete choices are compared."""
    default = Params()
    return np.array([min(max(float(getattr(default, n)), lo), hi)
                     for n, (lo, hi) in zip(spec["names"], spec["bounds"])])


EVALUATIONS = "evaluations.npz"


def fingerprint(spec: Mapping, seed: int, runs: int, labels: Sequence[str]) -> str:
    """SHA-256 of what a calibration's losses depend on: the resolved file (model, Config,
    search box, choices, PSO budget), seed, runs, the settings and the package version."""
    import hashlib

    from . import __version__
    what = {k: spec[k] for k in ("model", "config", "names", "bounds", "choices", "pso")}
    return hashlib.sha256(repr((sorted(what.items()), int(seed), int(runs), tuple(labels),
                                __version__)).encode()).hexdigest()


class Evaluations:
    """Every objective call's losses so far, in order, saved after each call (atomically)
    to OUT/evaluations.npz, so that an interrupted calibration can go on (`--resume`).

    The calibration is deterministic (seeded PSO, fixed run keys), so a resumed run makes
    the same calls in the same order: call i takes the saved losses of call i, bit for bit,
    where it asks the same candidates in the same stage; from the first call not saved (or
    one that differs) on, each is computed as the uninterrupted run computed it. So the
    resumed result equals the uninterrupted one. The file holds its `fingerprint`;
    another calibration's is refused, never mixed in."""

    def __init__(self, path: str | Path | None, fingerprint: str,
                 calls: Sequence[tuple[str, np.ndarray]] = (), made_at: str | None = None):
        self.path = None if path is None else Path(path)
        self.fingerprint = fingerprint
        self.calls = [(k, np.asarray(v, np.float64)) for k, v in calls]
        self.kept = len(self.calls)     # calls loaded from an earlier run
        self.made_at = made_at          # the git revision that computed them
        self.reused = 0                 # calls of this run answered from them
        self._next = 0
        self._revision: str | None = None   # this code's, asked once when first saving

    @classmethod
    def load(cls, path: str | Path, fingerprint: str) -> "Evaluations":
        """The saved calls at `path`; ValueError if damaged or another calibration's."""
        import zipfile
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                saved = str(z["fingerprint"])
                keys, sizes, losses = z["keys"], z["sizes"], z["losses"]
                made_at = str(z["git_revision"]) if "git_revision" in z.files else ""
            if keys.ndim != 1 or sizes.shape != keys.shape or sizes.sum() != losses.size \
                    or (sizes < 1).any():
                raise ValueError("keys, sizes and losses disagree")
            ends = np.cumsum(sizes)
            calls = [(str(k), losses[e - n:e]) for k, n, e in zip(keys, sizes, ends)]
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise ValueError(f"cannot --resume from {path}: it is damaged ({type(e).__name__}: "
                             f"{e}); rerun without --resume to start over") from None
        if saved != fingerprint:
            raise ValueError(f"cannot --resume from {path}: it holds another calibration's "
                             "evaluations (the file, --seed, --runs or the package version "
                             "changed); rerun without --resume to start over, or pass "
                             "another --out")
        return cls(path, fingerprint, calls, made_at or None)

    def loss(self, stage: str, values: Any, compute: Callable[[np.ndarray], Any]) -> np.ndarray:
        """The next objective call: the saved losses if the saved call at this place asked
        the same `values` (P, D) in the same `stage` (a key of its settings and overrides),
        else compute(values) (P,), saved."""
        values = np.atleast_2d(np.asarray(values, np.float64))
        key = f"{stage}|{values.shape}|{values.tobytes().hex()}"
        i, self._next = self._next, self._next + 1
        if i < len(self.calls) and self.calls[i][0] == key:
            self.reused += 1
            return self.calls[i][1].copy()
        losses = np.asarray(compute(values), np.float64)
        del self.calls[i:]            # a replay that differs: what follows is not this run's
        self.calls.append((key, losses.copy()))
        if self.path is not None:
            from . import io as mio
            if self._revision is None:
                self._revision = mio.git_revision() or ""
            buf = BytesIO()
            np.savez(buf, fingerprint=np.array(self.fingerprint),
                     git_revision=np.array(self._revision),
                     keys=np.array([k for k, _ in self.calls], dtype=str),
                     sizes=np.array([v.size for _, v in self.calls], np.int64),
                     losses=np.concatenate([v.ravel() for _, v in self.calls]))
            mio.atomic_write_bytes(self.path, buf.getvalue())
        return losses


def _stage(labels: Sequence[str], overrides: Sequence) -> str:
    return repr((tuple(labels), tuple((p, float(v), tuple(o)) for p, v, o in overrides)))


def calibrate(spec: Mapping, *, seed: int | None = None, runs: int | None = None,
              labels: Sequence[str] = PAPER_LABELS, progress=print,
              evaluations: Evaluations | None = None) -> dict:
    """Two stages (module docstring): (1) each enumerated choice is decided on the settings
    it applies to alone (its labels; the loss is a mean over settings, so a choice that
    touches only some settings moves only their terms), with the searched fields at their
    Params defaults; (2) one PSO over the searched fields on every setting, with the chosen
    values. Returns {"choices": [per choice: the loss of each value, the chosen one],
    "chosen": {name: value}, "values", "loss", "settings_agree", "settings", "history",
    "z", "evaluations", "seconds"}. evaluations: where each objective call's losses are
    kept and looked up (`Evaluations`: saved to a file, an interrupted run resumes); by
    default kept in memory only."""
    from .pso import minimize
    seed = spec["seed"] if seed is None else seed
    runs = spec["runs"] if runs is None else runs
    if evaluations is None:
        evaluations = Evaluations(None, fingerprint(spec, seed, runs, labels))
    names, config = spec["names"], spec["config"]
    lo = np.array([b[0] for b in spec["bounds"]])
    hi = np.array([b[1] for b in spec["bounds"]])
    x0 = _initial(spec)
    t0 = time.perf_counter()
    decided, overrides, chosen = [], [], {}
    for i, c in enumerate(spec["choices"], 1):
        on = tuple(l for l in labels if not c.labels or l in c.labels)
        progress(f"[choice {i}/{len(spec['choices'])}] {c.name}: {c.param} in {list(c.values)} on "
                 f"{', '.join(on)} ({runs} runs each, seed {seed}, {dict(zip(names, x0))})")
        losses = []
        for v in c.values:
            trial = overrides + [(c.param, v, on)]
            losses.append(float(evaluations.loss(_stage(on, trial), x0[None], lambda x: fidelity_loss(
                config, names, x, seed=seed, runs=runs, labels=on, overrides=trial))[0]))
            progress(f"    {c.param} = {v:g}: loss {losses[-1]:.3f} ({time.perf_counter() - t0:.0f} s)")
        best = c.values[int(np.argmin(losses))]
        decided.append({"name": c.name, "param": c.param, "labels": list(on),
                        "losses": dict(zip(map(str, c.values), losses)), "chosen": best})
        overrides.append((c.param, best, on))
        chosen[c.name] = best
    progress(f"[PSO] over {', '.join(names)}: {spec['pso']['particles']} particles x "
             f"{spec['pso']['iterations']} iterations, {len(labels)} settings x {runs} runs each "
             f"(seed {seed}), choices {chosen or '(none)'}")
    t1 = time.perf_counter()

    stage = _stage(labels, overrides)

    def f(x):
        return evaluations.loss(stage, x, lambda v: fidelity_loss(
            config, names, v, seed=seed, runs=runs, labels=labels, overrides=overrides))

    def cb(t, state):
        progress(f"    iteration {t + 1}/{spec['pso']['iterations']}: best loss "
                 f"{float(state.best_f[0]):.3f} at {np.round(np.asarray(state.best_x), 4).tolist()} "
                 f"({time.perf_counter() - t1:.0f} s)")
    res = minimize(f, (lo, hi), particles=spec["pso"]["particles"],
                   iterations=spec["pso"]["iterations"], seed=seed,
                   final_candidates=spec["pso"]["final_candidates"],
                   final_evaluations=spec["pso"]["final_evaluations"], callback=cb)
    loss, det = fidelity_loss(config, names, np.asarray(res.x)[None], seed=seed, runs=runs,
                              labels=labels, overrides=overrides, return_details=True)
    out = {"choices": decided, "chosen": chosen, "values": dict(zip(names, map(float, res.x))),
           "loss": float(loss[0]), "settings_agree": int(det["agree"][0]),
           "settings": len(labels), "history": [float(h) for h in res.history],
           "z": {m: dict(zip(labels, map(float, det["z"][m][0]))) for m in METRICS},
           "evaluations": int(res.nfev), "seconds": time.perf_counter() - t0}
    progress(f"    best: {out['values']}, loss {out['loss']:.3f}, "
             f"{out['settings_agree']} of {len(labels)} settings agree on seed {seed}")
    return out


def format_markdown(result: Mapping, spec: Mapping, seed: int, runs: int) -> str:
    lines = ["| choice | settings | value: loss | chosen |", "|---|---|---|---|"]
    for c in result["choices"]:
        lines.append(f"| {c['name']} ({c['param']}) | {', '.join(c['labels'])} | "
                     + ", ".join(f"{v}: {l:.3f}" for v, l in c["losses"].items())
                     + f" | {c['chosen']:g} |")
    lines += ["", "| " + " | ".join(spec["names"]) + " | loss | settings agree | evaluations |",
              "|" + "---|" * (len(spec["names"]) + 3),
              "| " + " | ".join(f"{result['values'][n]:.4g}" for n in spec["names"])
              + f" | {result['loss']:.3f} | {result['settings_agree']} of {result['settings']} | "
              f"{result['evaluations']} |",
              f"\nmodel {spec['model']} with {spec['config_changes'] or 'no changes'}; seed {seed}, "
              f"{runs} runs per setting; loss = mean over (setting, metric) of min(|z|, 4)"]
    return "\n".join(lines)


def _calibrate_into(out: Path, spec: Mapping, seed: int, runs: int, resume: bool) -> dict:
    """calibrate(), its losses kept in OUT/evaluations.npz: continued with resume, else
    started over (saying so if an unfinished run's are discarded)."""
    from . import io
    store, fp = out / EVALUATIONS, fingerprint(spec, seed, runs, PAPER_LABELS)
    if resume and store.is_file():
        evaluations = Evaluations.load(store, fp)
        print(f"resuming: {evaluations.kept} objective calls of the earlier run kept ({store})",
              flush=True)
        here = io.git_revision()
        if evaluations.made_at != here:
            print(f"note: resuming losses computed at git revision {evaluations.made_at}; this "
                  f"code is {here}", flush=True)
    else:
        if resume:
            print(f"note: nothing to resume in {out}; starting from the beginning", flush=True)
        elif store.is_file():
            print(f"note: discarding the losses of an earlier, unfinished calibration in {out} "
                  "(use --resume to continue one)", flush=True)
        evaluations = Evaluations(store, fp)
    result = calibrate(spec, seed=seed, runs=runs, progress=lambda s: print(s, flush=True),
                       evaluations=evaluations)
    if evaluations.reused:
        print(f"({evaluations.reused} objective calls answered from {store})", flush=True)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    from . import compile_cache, host, io
    from .files import sweeps_dir
    p = argparse.ArgumentParser(prog="python -m mjxswarm.calibrate", description=__doc__.split("\n\n")[0])
    p.add_argument("file", nargs="?", help="calibration file (default sweeps/pso_calibrate.toml)")
    p.add_argument("--out", default="results/calibration", help="output folder")
    p.add_argument("--seed", type=io.int_flag("--seed", 0, io.MAX_SEED),
                   help="seed of the calibration runs (default: the file's)")
    p.add_argument("--runs", type=int, help="runs per setting (default: the file's)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing calibration.json")
    p.add_argument("--resume", action="store_true",
                   help=f"continue an interrupted calibration from OUT/{EVALUATIONS}")
    compile_cache.add_flag(p)
    io.one_line_parser_error(p)
    a = p.parse_args(argv)
    if a.runs is not None and a.runs < 2:
        p.error(f"--runs {a.runs}: allowed an integer >= 2 (a z-score needs a spread)")
    host.use_cores_for(p)
    compile_cache.from_args(a)
    out = Path(a.out)
    saved = f"the losses computed so far are saved in {out / EVALUATIONS}"
    try:
        path = Path(a.file) if a.file else sweeps_dir() / "pso_calibrate.toml"
        spec = load_file(path)
        seed = spec["seed"] if a.seed is None else a.seed
        runs = spec["runs"] if a.runs is None else a.runs
        if (out / "calibration.json").exists() and not a.overwrite:
            raise ValueError(f"{out / 'calibration.json'} exists: pass --overwrite to replace it, "
                             "or choose another --out")
        out.mkdir(parents=True, exist_ok=True)
        with io.output_lock(out, command="calibrate"), io.sigterm_raises():
            result = _calibrate_into(out, spec, seed, runs, a.resume)
    except (KeyboardInterrupt, io.Terminated) as e:
        return io.cli_failure(e, saved)
    except (OSError, ValueError, io.OutputLocked) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    io.atomic_write_json(out / "calibration.json", {
        "file": str(path), "model": spec["model"], "config_changes": spec["config_changes"],
        "seed": seed, "runs": runs, "search": dict(zip(spec["names"], spec["bounds"])),
        "pso": spec["pso"], "result": result})
    md = format_markdown(result, spec, seed, runs)
    io.atomic_write_text(out / "calibration.md", md + "\n")
    io.atomic_write_json(out / "manifest.json", io.manifest(kind="calibration", file=str(path),
                                                            seed=seed, runs=runs))
    print(md)
    print(f"\nwrote {out / 'calibration.json'}, {out / 'calibration.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
