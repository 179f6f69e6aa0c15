"""JAX's persistent compilation cache for the command-line tools.

`python -m mjxswarm.sweep`, `mjxswarm.pso`, `mjxswarm.calibrate` and `mjxswarm.fidelity`
turn it on (pass `--no-compile-cache` to skip it): compiled programs are written to a user cache folder
and a later process that compiles the same program (same code, shapes, JAX version and
device) loads it instead of compiling again. The folder is, first found:
`$MJXSWARM_CACHE_DIR`, `$XDG_CACHE_HOME/mjxswarm/jax`, `~/.cache/mjxswarm/jax`.
Deleting it is always safe. Library calls (`mjxswarm.simulate`, ...) leave JAX's settings
alone: call `enable()` to use the cache there too.
"""
from __future__ import annotations

import argparse
import os
import pathlib

import jax


def default_dir() -> pathlib.Path:
    """The cache folder `enable()` uses when given none (see the module docstring)."""
    if os.environ.get("MJXSWARM_CACHE_DIR"):
        return pathlib.Path(os.environ["MJXSWARM_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "mjxswarm" / "jax"


def enable(path: str | os.PathLike | None = None) -> pathlib.Path | None:
    """Turns on JAX's persistent compilation cache in `path` (default: `default_dir()`)
    for every program, however fast it compiled. Returns the folder, or None (with a
    warning) when it cannot be created: the tools then compile as without the cache."""
    folder = pathlib.Path(path).expanduser() if path is not None else default_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        import warnings
        warnings.warn(f"compilation cache folder {str(folder)!r} cannot be created ({e}); "
                      "compiling without the cache", stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # Cache everything: the simulator's small helper programs add up on a cold start.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder


def add_flag(parser: argparse.ArgumentParser) -> None:
    """Adds the command-line tools' `--no-compile-cache` flag to `parser`."""
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="do not use JAX's persistent compilation cache (default: on, in "
                             "$MJXSWARM_CACHE_DIR or ~/.cache/mjxswarm/jax; docs/performance.md)")


def from_args(args: argparse.Namespace) -> pathlib.Path | None:
    """Turns the cache on unless `args.no_compile_cache` (parsed from `add_flag`'s flag);
    returns the folder, or None when it is off."""
    return None if args.no_compile_cache else enable()
