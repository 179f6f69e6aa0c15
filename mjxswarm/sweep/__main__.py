"""`python -m mjxswarm.sweep [FILE] [options]`: the command line (docs/sweeps.md)."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Sequence


from .. import compile_cache, host
from .. import io as mio
from ..spec import SpecError



from ..files import resolve_file
from .schema import MAX_RUNS, SweepError, load
from .run import _say, run


# ---- command line -------------------------------------------------------------------

def _float_flag(flag: str):
    def parse(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} {s!r}: expected a number") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{flag} {v}: out of range, allowed > 0")
        return v
    return parse


def _formats_flag(s: str) -> tuple[str, ...]:
    from ..plots import parse_formats
    try:
        return parse_formats(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--format {s!r}: allowed png, pdf, svg or a "
                                         "comma-separated list of them, e.g. png,pdf") from None


def _parser() -> argparse.ArgumentParser:
    from ..config import BACKENDS
    p = argparse.ArgumentParser(
        prog="python -m mjxswarm.sweep",
        description="Run a parameter sweep described by a TOML file (schema: docs/sweeps.md) "
                    "and write runs.parquet, summary.csv, figure.png, manifest.json and "
                    "report.html under OUT/<name>/.",
        epilog="Examples: python -m mjxswarm.sweep  (the whole paper: sweeps/paper.toml); "
               "python -m mjxswarm.sweep fig5_6_adaptive --runs 10; "
               "python -m mjxswarm.sweep my.toml --out /tmp/r --resume")
    p.add_argument("file", nargs="?", metavar="FILE",
                   help="sweep file, or the name of one in sweeps/ (e.g. fig3_4_fixed); "
                        "default: sweeps/paper.toml (all 18 settings of the paper)")
    p.add_argument("--runs", type=mio.int_flag("--runs", 1, MAX_RUNS), metavar="N",
                   help="runs per setting (overrides the file's `runs`; default there: 40)")
    p.add_argument("--seed", type=mio.int_flag("--seed", 0, 2**31 - 1), metavar="S",
                   help="base seed (overrides the file's `seed`); run keys depend only on "
                        "(seed, setting, run)")
    p.add_argument("--backend", choices=BACKENDS, metavar="B",
                   help=f"physics backend, one of {', '.join(BACKENDS)} (overrides the file)")
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output folder; results go to DIR/<name>/ (default: results)")
    p.add_argument("--chunk-size", type=mio.int_flag("--chunk-size", 1), metavar="RUNS",
                   help="runs per compiled call, overriding the automatic choice (which fits "
                        "a memory budget and keeps devices busy); all chunks have this size, "
                        "the last one padded")
    p.add_argument("--memory-gib", type=_float_flag("--memory-gib"), metavar="GIB",
                   help="memory budget per device for the automatic chunk size (default: half "
                        "an accelerator's memory, 4 GiB on CPU shared by its forced devices)")
    p.add_argument("--resume", action="store_true",
                   help="keep the finished chunks of an interrupted run of the same sweep in "
                        "DIR/<name>/ and run only the rest; refused if the sweep changed")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results of a finished sweep in DIR/<name>/ (refused "
                        "without it)")
    p.add_argument("--format", default="png", metavar="FMT", type=_formats_flag,
                   help="figure format(s), comma-separated: png, pdf, svg (default: png)")
    p.add_argument("--no-gif", action="store_true",
                   help="no episode animation in report.html (saves one compile)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, table or messages")
    compile_cache.add_flag(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    mio.one_line_parser_error(parser)
    args = parser.parse_args(argv)
    host.use_cores_for(parser)
    compile_cache.from_args(args)
    try:
        path = resolve_file(args.file)
        sweep = load(path, runs=args.runs, seed=args.seed, backend=args.backend)
        with mio.sigterm_raises(), mio.plain_warnings():
            manifest = run(sweep, args.out, chunk_size=args.chunk_size, resume=args.resume,
                           quiet=args.quiet, memory_gib=args.memory_gib, overwrite=args.overwrite,
                           formats=args.format)
            if manifest.get("files"):      # process 0 wrote the outputs: the report beside them
                from .. import report
                path = report.write(Path(args.out) / sweep.name, gif=not args.no_gif)
                _say(args.quiet, f"{'report':>9}: {path}")
    except (SpecError, SweepError, ValueError, OSError, KeyboardInterrupt, mio.Terminated) as e:
        return mio.cli_failure(e, "finished chunks are saved")
    return 0


if __name__ == "__main__":
    sys.exit(main())
