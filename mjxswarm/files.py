"""Where the shipped sweep and tuning files are, and which file a name means: one
resolver for `python -m mjxswarm.sweep` and `python -m mjxswarm.pso`."""
from __future__ import annotations

import os
from pathlib import Path

from .spec import SpecError


def sweeps_dir() -> Path | None:
    """The sweeps/ folder shipped beside the package (a source checkout or `pip install
    -e .`), else ./sweeps, else None."""
    for d in (Path(__file__).resolve().parent.parent / "sweeps",
              Path(__file__).resolve().parent / "sweeps", Path.cwd() / "sweeps"):
        if (d / "paper.toml").is_file():
            return d
    return None


def default_sweep_file() -> Path:
    """sweeps/paper.toml, found relative to the package; a clear error when absent."""
    d = sweeps_dir()
    if d is None:
        here = Path(__file__).resolve().parent
        raise SpecError("no FILE given and the default sweep sweeps/paper.toml was not found "
                        f"(looked beside the package in {here.parent / 'sweeps'} and in "
                        f"{Path.cwd() / 'sweeps'}); pass a sweep file: "
                        "python -m mjxswarm.sweep path/to/sweep.toml", file="sweeps/paper.toml")
    return d / "paper.toml"


def resolve_file(arg: str | None) -> Path:
    """FILE as given; a bare name ("fig3_4_fixed") means that file in sweeps/."""
    if arg is None:
        return default_sweep_file()
    p = Path(arg)
    if p.exists() or p.suffix == ".toml" or os.sep in arg:
        return p
    d = sweeps_dir()
    if d is not None and (d / f"{arg}.toml").is_file():
        return d / f"{arg}.toml"
    known = sorted(f.stem for f in d.glob("*.toml")) if d is not None else []
    raise SpecError("file not found" + (f"; the sweeps in {d} are: {', '.join(known)}"
                                        if known else ""), file=arg)
