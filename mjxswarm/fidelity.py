"""Sensitivity of the paper's claims to the model's open choices:
`python -m mjxswarm.fidelity [FILE] [--out DIR] [--seed S] [--all-sweeps]`.

FILE (default `sweeps/fidelity.toml`) lists variants, each a model (`"default"` or
`"reference"`, see `claims.model_config`) and Config changes. For each variant the paper
sweep (with `--all-sweeps` also the claims_* sweeps) is run or reused under
OUT/<variant>/ and every claim tested (`mjxswarm.claims`); the table says, per variant,
how many claims hold, how many verdicts equal the original's, how many settings agree with
the original on both metrics (|z| < 2), the N/T range over the 18 settings, and which claims
flip against the first variant. Writes OUT/sensitivity.csv and OUT/sensitivity.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import tomllib
from pathlib import Path
from typing import Sequence

import pandas as pd

from . import claims
from . import io as mio
from .config import Config, Params

__all__ = ["Variant", "load_variants", "sensitivity", "main"]

_CONFIG_FIELDS = {f.name for f in dataclasses.fields(Config)}


@dataclasses.dataclass(frozen=True)
class Variant:
    name: str
    description: str
    model: str
    config: dict
    params: dict = dataclasses.field(default_factory=dict)


def load_variants(path) -> tuple[dict, list[Variant]]:
    """(top-level settings, variants) of a fidelity file; ValueError naming the file and
    the variant for unknown keys, models or Config fields, or bad values."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f"{path}: {e}") from None
    unknown = set(data) - {"name", "description", "seed", "runs", "variants"}
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}: allowed name, description, seed, runs, variants")
    out = []
    for i, v in enumerate(data.get("variants", [])):
        where = f"{path}: variants[{i}]"
        bad = set(v) - {"name", "description", "model", "config", "params"}
        if bad:
            raise ValueError(f"{where}: unknown keys {sorted(bad)}: allowed name, description, "
                             "model, config, params")
        if not isinstance(v.get("name"), str) or not v["name"] or "/" in v["name"]:
            raise ValueError(f"{where}.name = {v.get('name')!r}: allowed a non-empty name without '/'")
        model = v.get("model", "default")
        if model not in claims.MODELS:
            raise ValueError(f"{where}.model = {model!r}: allowed one of {claims.MODELS}")
        cfg = dict(v.get("config", {}))
        wrong = set(cfg) - _CONFIG_FIELDS
        if wrong:
            raise ValueError(f"{where}.config: unknown Config fields {sorted(wrong)}")
        try:
            claims.model_config(Config(), model, cfg)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}.config: {e}") from None
        prm = dict(v.get("params", {}))
        try:
            claims.model_params(model, prm)
            Params(**prm)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}.params: {e}") from None
        out.append(Variant(v["name"], v.get("description", ""), model, cfg, prm))
    if not out:
        raise ValueError(f"{path}: no [[variants]]")
    names = [v.name for v in out]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: variant names repeat: {names}")
    return data, out


def sensitivity(reports: dict[str, dict], variants: Sequence[Variant]) -> pd.DataFrame:
    """One row per variant from `claims.run` results (by variant name)."""
    base = reports[variants[0].name]["ours"].set_index("id").verdict
    rows = []
    for v in variants:
        r = reports[v.name]
        ours, orig, settings = r["ours"], r["original"], r["settings"]
        k, m = claims.count(ours)
        both = (ours.verdict != "n/a").to_numpy() & (orig.verdict != "n/a").to_numpy()
        same = int((ours.verdict.to_numpy()[both] == orig.verdict.to_numpy()[both]).sum())
        verdicts = ours.set_index("id").verdict
        flips = [i for i in verdicts.index if verdicts[i] != base[i] and verdicts[i] != "n/a"]
        nt = settings[f"{claims.NT}_ours"]
        rows.append({
            "variant": v.name, "description": v.description, "holds": k, "tested": m,
            "same_as_original": same, "tested_on_both": int(both.sum()),
            "settings_agree": int(settings.agree.sum()), "settings": len(settings),
            "nt_agree": int(settings[f"{claims.NT}_agree"].sum()),
            "dn_agree": int(settings[f"{claims.DN}_agree"].sum()),
            "nt_min": float(nt.min()), "nt_max": float(nt.max()),
            "flipped_vs_first": " ".join(flips)})
    return pd.DataFrame(rows)


def format_markdown(table: pd.DataFrame, first: str) -> str:
    head = ("| variant | claims hold | verdict = original's | settings agree (both / N/T / d/N) "
            f"| N/T range (tasks/min) | claims flipped vs `{first}` |\n|---|---|---|---|---|---|")
    lines = [head]
    for r in table.itertuples():
        lines.append(f"| `{r.variant}`: {r.description} | {r.holds} of {r.tested} | "
                     f"{r.same_as_original} of {r.tested_on_both} | {r.settings_agree} / {r.nt_agree} / "
                     f"{r.dn_agree} of {r.settings} | {r.nt_min:.1f}–{r.nt_max:.1f} | "
                     f"{', '.join(f'`{f}`' for f in r.flipped_vs_first.split()) or '–'} |")
    return "\n".join(lines)


@mio.one_line_on_signals("each variant's finished sweeps and chunks are saved",
                         "rerun the same command to continue")
def main(argv: Sequence[str] | None = None) -> int:
    from . import compile_cache, host
    from . import sweep as msweep
    p = argparse.ArgumentParser(prog="python -m mjxswarm.fidelity", description=__doc__.split("\n\n")[0])
    p.add_argument("file", nargs="?", help="variants file (default sweeps/fidelity.toml)")
    p.add_argument("--out", default="results/fidelity", help="folder for the variants' runs and the table")
    p.add_argument("--seed", type=mio.int_flag("--seed", 0, mio.MAX_SEED),
                   help="seed of every run (default: the file's)")
    p.add_argument("--runs", type=int, help="runs per setting (default: the sweep files')")
    p.add_argument("--all-sweeps", action="store_true", help="also the claims_* sweeps (4 more per variant)")
    p.add_argument("--boot", type=int, default=200, help="bootstrap resamples for robustness (default 200)")
    compile_cache.add_flag(p)
    mio.one_line_parser_error(p)
    a = p.parse_args(argv)
    claims.check_flags(p, a.runs, a.boot)
    host.use_cores_for(p)
    compile_cache.from_args(a)
    try:
        path = Path(a.file) if a.file else msweep.sweeps_dir() / "fidelity.toml"
        top, variants = load_variants(path)
        seed = a.seed if a.seed is not None else top.get("seed")
        runs = a.runs if a.runs is not None else top.get("runs")
        out = Path(a.out)
        reports = {}
        for i, v in enumerate(variants, 1):
            print(f"[{i}/{len(variants)}] {v.name}: {v.description}", flush=True)
            reports[v.name] = claims.run(
                out / v.name, model=v.model, config_changes=v.config, param_changes=v.params,
                seed=seed, runs=runs,
                sweeps=None if a.all_sweeps else ("paper",), n_boot=a.boot, quiet=True)
            k, m = claims.count(reports[v.name]["ours"])
            print(f"    {k} of {m} claims hold", flush=True)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    table = sensitivity(reports, variants)
    out.mkdir(parents=True, exist_ok=True)
    mio.atomic_write_text(out / "sensitivity.csv", table.to_csv(index=False))
    md = format_markdown(table, variants[0].name)
    mio.atomic_write_text(out / "sensitivity.md", md + "\n")
    print(md)
    print(f"\nwrote {out / 'sensitivity.csv'}, {out / 'sensitivity.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
