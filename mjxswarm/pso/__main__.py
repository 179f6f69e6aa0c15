"""`python -m mjxswarm.pso [FILE] [--iterations N] [--particles P] [--runs R] [--seed S]
[--out DIR] [--resume] [--quiet] [--no-compile-cache]`: tune the parameters declared in FILE (docs/pso.md)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_FILE = "sweeps/pso_private_adaptive.toml"


def resolve_file(name: str) -> Path:
    """A path as given when it exists; else the file of that name (with or without
    .toml, with or without the sweeps/ prefix) in the sweeps/ folder shipped with the
    package, so `python -m mjxswarm.pso pso_public` works from any directory."""
    path = Path(name)
    if path.is_file():
        return path
    from ..files import sweeps_dir
    folder = sweeps_dir()
    if folder is not None:
        for candidate in (folder / path.name, folder / (path.name + ".toml")):
            if candidate.is_file():
                return candidate
    return path  # let the loader report the missing file with its name


def main(argv=None) -> int:
    from .. import compile_cache, host
    parser = argparse.ArgumentParser(
        prog="python -m mjxswarm.pso",
        description="Noise-resistant particle swarm tuning of the allocation strategy's "
                    "parameters on the simulator (schema of FILE: docs/pso.md). Each iteration "
                    "evaluates all particles (and re-evaluates their personal bests) in one "
                    "batched simulate call; the best candidates are re-evaluated at the end, "
                    "beside the paper's settings of the same strategy, on the same seeds.")
    parser.add_argument("file", nargs="?", default=DEFAULT_FILE,
                        help=f"tuning file (TOML); default {DEFAULT_FILE}")
    parser.add_argument("--iterations", type=int, help="PSO iterations (overrides the file)")
    parser.add_argument("--particles", type=int, help="swarm size (overrides the file)")
    parser.add_argument("--runs", type=int, help="runs per evaluation (overrides the file)")
    parser.add_argument("--seed", type=int, help="seed of the swarm and of every run's key")
    parser.add_argument("--out", default="results",
                        help="output root; files go to OUT/<name>/ (default: results)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from OUT/<name>/checkpoint.npz; ends with exactly the "
                             "result of an uninterrupted run (refused if the file changed)")
    parser.add_argument("--format", default="png", metavar="FMT",
                        help="figure format(s), comma-separated: png, pdf, svg (default: png)")
    parser.add_argument("--no-gif", action="store_true",
                        help="no episode animation in report.html (saves one compile)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary table")
    compile_cache.add_flag(parser)
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results of a finished run in OUT/<name>/ (refused "
                             "without it)")
    from .. import io as mio
    mio.one_line_parser_error(parser)
    args = parser.parse_args(argv)
    host.use_cores_for(parser)
    compile_cache.from_args(args)

    from ..plots import parse_formats
    from ..spec import SpecError
    from . import tune, tunespec
    try:
        formats = parse_formats(args.format)
    except ValueError:
        parser.error(f"--format {args.format!r}: allowed png, pdf, svg or a comma-separated "
                     "list of them, e.g. png,pdf")
    try:
        spec = tunespec.load(resolve_file(args.file)).with_overrides(
            iterations=args.iterations, particles=args.particles, runs=args.runs, seed=args.seed)
    except (SpecError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        with mio.sigterm_raises(), mio.plain_warnings():
            result = tune.run(spec, args.out, resume=args.resume, quiet=args.quiet,
                              overwrite=args.overwrite, formats=formats)
            from .. import report
            path = report.write(result.out_dir, gif=not args.no_gif)
            if not args.quiet:
                print(f"report: {path}")
    except (SpecError, ValueError, OSError, KeyboardInterrupt, mio.Terminated) as e:
        # TuneError, inputs refused where they enter, output paths, Ctrl-C, SIGTERM
        return mio.cli_failure(e, "the checkpoint of the last finished iteration is saved")
    return 0


if __name__ == "__main__":
    sys.exit(main())
