"""Running a sweep: chunks through `sim.simulate_runs`, written atomically, resumable;
the summary table and figure."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np
import pandas as pd

from .. import io as mio
from .. import execution
from .. import metrics as mmetrics
from ..config import PARAM_NAMES
from .schema import Sweep, SweepError
from ..budget import memory_budget, per_arena_bytes
from .plan import auto_chunk_size, plan_chunks

if TYPE_CHECKING:
    from matplotlib.figure import Figure


# ---- execution ----------------------------------------------------------------------

def _chunk_frame(sweep: Sweep, start: int, stop: int, chunk_size: int,
                 devices: int | None, segments: int = 1,
                 progress: Callable[[int], Any] | None = None) -> pd.DataFrame:
    """Rows [start, stop) of the flat (setting, run) batch, computed in a padded batch of
    chunk_size so every chunk hits the same compiled program. Columns as `simulate`.
    segments, progress: as in `sim.simulate_runs` (progress inside the chunk)."""
    from .. import sim
    ids = np.arange(start, stop)
    frame = sim.simulate_runs(sweep.config, sweep.params, ids // sweep.runs, ids % sweep.runs,
                              sweep.seed, labels=sweep.labels, batch=chunk_size, devices=devices,
                              segments=segments, progress=progress)
    if any(sweep.groups):
        frame.insert(2, "group", np.asarray(sweep.groups, dtype=object)[ids // sweep.runs])
    return frame


def _chunk_path(chunks_dir: Path, i: int) -> Path:
    return chunks_dir / f"chunk_{i:06d}.parquet"


def _short(key: str, value) -> str:
    """A fingerprint entry for a message: hashes cut to 12 characters, the grid's sizes
    whole."""
    return str(value) if key == "neighbours" else str(value)[:12]


def _chunk_metadata(plan_hash: str, i: int, start: int, stop: int, frame: pd.DataFrame) -> dict:
    """What a chunk file carries besides its rows: the plan it belongs to, its index and
    flat run range, and a checksum of its contents."""
    return {"plan": plan_hash, "chunk": i, "start": start, "stop": stop,
            "sha256": mio.frame_checksum(frame)}


def _check_chunk(df: pd.DataFrame, meta: dict | None, sweep: Sweep, plan_hash: str, i: int,
                 start: int, stop: int) -> str | None:
    """Why a chunk file is not chunk i of this plan (None when it is): its fingerprint
    (plan hash, index, range, checksum) and its rows (settings, runs, seed, labels,
    parameters) are checked against the plan."""
    if not meta or "plan" not in meta:
        return "it carries no fingerprint"
    if meta.get("plan") != plan_hash:
        return "it belongs to another sweep or plan"
    if (meta.get("chunk"), meta.get("start"), meta.get("stop")) != (i, start, stop):
        return (f"it is chunk {meta.get('chunk')} (runs {meta.get('start')}..{meta.get('stop')}), "
                f"not chunk {i} (runs {start}..{stop})")
    if len(df) != stop - start:
        return f"it has {len(df)} rows, not {stop - start}"
    if meta.get("sha256") != mio.frame_checksum(df):
        return "its contents do not match its checksum (edited or damaged)"
    ids = np.arange(start, stop)
    setting, run = ids // sweep.runs, ids % sweep.runs
    try:
        if not (np.array_equal(df["setting"].to_numpy(), setting)
                and np.array_equal(df["run"].to_numpy(), run)):
            return "its (setting, run) ids are not those of its range"
        if not np.all(df["seed"].to_numpy() == sweep.seed):
            return "its seed is not the sweep's"
        if list(df["label"]) != [sweep.labels[k] for k in setting]:
            return "its labels are not the sweep's"
        d = sweep.params.to_dict()
        for name in PARAM_NAMES:
            if not np.array_equal(df[name].to_numpy(np.float32), d[name][setting]):
                return f"its {name} values are not the sweep's"
    except (KeyError, ValueError, TypeError) as e:
        return f"its columns are not a sweep chunk's ({e})"
    return None


def _read_chunk(path: Path, sweep: Sweep, plan_hash: str, i: int, start: int, stop: int
                ) -> tuple[pd.DataFrame | None, str | None]:
    """(chunk i, None) when the file holds exactly chunk i of this plan; else (None, why)
    (why is None when there is no file)."""
    if not path.is_file():
        return None, None
    try:
        df = pd.read_parquet(path)
    except Exception as e:
        return None, f"it cannot be read ({type(e).__name__})"
    why = _check_chunk(df, mio.read_parquet_metadata(path), sweep, plan_hash, i, start, stop)
    return (None, why) if why else (df, None)


def _summary_columns(sweep: Sweep) -> list[str]:
    """Parameters that differ between settings (grid axes first)."""
    d = sweep.params.to_dict()
    varying = [n for n in PARAM_NAMES if np.unique(d[n]).size > 1]
    return list(sweep.axes) + [n for n in varying if n not in sweep.axes]


def summarise(sweep: Sweep, runs: pd.DataFrame, n_boot: int = 1000) -> pd.DataFrame:
    """Per-setting table: setting, label, [group], varying parameters, runs, and mean,
    std, sem, 95 % t-interval of every metric (`tables.summarise`: NaN, with a
    SmallSampleWarning, below tables.MIN_RUNS runs)."""
    import warnings

    from .. import tables
    metric_cols = list(mmetrics.metric_names(sweep.config))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", tables.SmallSampleWarning)
        stats = tables.summarise(runs, ["setting"], metric_cols, n_boot=n_boot, seed=sweep.seed)
    stats = stats.sort_values("setting", kind="stable").reset_index(drop=True)
    if any(issubclass(w.category, tables.SmallSampleWarning) for w in caught):
        few = [f"{sweep.labels[s]} ({n} run{'s' * (n != 1)})"
               for s, n in zip(stats["setting"], stats["runs"]) if n < tables.MIN_RUNS]
        warnings.warn(f"sweep {sweep.name}: 95 % intervals need at least {tables.MIN_RUNS} runs "
                      f"per setting; they are NaN (n/a) for "
                      + (", ".join(few[:8]) + (" ..." if len(few) > 8 else "") if few
                         else "some metrics with missing values")
                      + ("; std is NaN at 1 run" if any("1 run)" in f for f in few) else ""),
                      tables.SmallSampleWarning, stacklevel=2)
    for w in caught:
        if not issubclass(w.category, tables.SmallSampleWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    idx = stats["setting"].to_numpy()
    front = {"setting": idx, "label": np.asarray(sweep.labels, dtype=object)[idx]}
    if any(sweep.groups):
        front["group"] = np.asarray(sweep.groups, dtype=object)[idx]
    d = sweep.params.to_dict()
    for n in _summary_columns(sweep):
        front[n] = d[n][idx]
    return pd.concat([pd.DataFrame(front), stats.drop(columns=["setting"])], axis=1)


def figure(sweep: Sweep, summary: pd.DataFrame) -> "Figure":
    """The sweep's figure from its summary: heatmaps for a two-axis grid, else bars; title
    from the file's description, subtitle from the data (runs per setting, horizon,
    backend, git revision), setting captions and the paper's claims under the panels."""
    from .. import plots
    subtitle = plots.run_description(summary["runs"], sweep.config.horizon_s,
                                     sweep.config.backend, mio.git_revision())
    claims = [f"Paper: {c}" for c in sweep.claims]
    if len(sweep.axes) == 2:
        return plots.heatmap_figure(summary, sweep.metrics, sweep.axes[0], sweep.axes[1],
                                    title=sweep.description or sweep.name, subtitle=subtitle,
                                    notes=claims)
    return plots.bar_figure(summary, sweep.metrics, group="group" if any(sweep.groups) else None,
                            title=sweep.description or sweep.name, subtitle=subtitle,
                            captions=list(sweep.captions), notes=claims)


def _barrier(name: str) -> None:
    import jax
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils
        multihost_utils.sync_global_devices(name)


def _say(quiet: bool, *lines: str) -> None:
    if not quiet:
        print(*lines, sep="\n", flush=True)


def run(sweep: Sweep, out: str | os.PathLike = "results", *, chunk_size: int | None = None,
        resume: bool = False, quiet: bool = False, devices: int | None = None,
        memory_gib: float | None = None, n_boot: int = 1000, overwrite: bool = False,
        formats: Sequence[str] = ("png",)) -> dict:
    """Run a sweep (see `_run`) holding OUT/<name>/.lock: one writer per output folder; a
    second one gets SweepError naming the holder. A folder with a finished sweep
    (manifest.json) is replaced only with overwrite=True (or continued with resume)."""
    import contextlib

    import jax
    folder = Path(out) / sweep.name
    with contextlib.ExitStack() as stack:
        if jax.process_index() == 0:
            try:
                stack.enter_context(mio.output_lock(folder, command=f"sweep {sweep.name}"))
            except mio.OutputLocked as e:
                raise SweepError(str(e)) from None
            except OSError as e:
                raise SweepError(f"cannot write to {folder}: {e.strerror or e}") from None
        return _run(sweep, out, chunk_size=chunk_size, resume=resume, quiet=quiet,
                    devices=devices, memory_gib=memory_gib, n_boot=n_boot, overwrite=overwrite,
                    formats=formats)


def _run(sweep: Sweep, out: str | os.PathLike = "results", *, chunk_size: int | None = None,
         resume: bool = False, quiet: bool = False, devices: int | None = None,
         memory_gib: float | None = None, n_boot: int = 1000, overwrite: bool = False,
         formats: Sequence[str] = ("png",)) -> dict:
    """Run a sweep, writing OUT/<name>/{runs.parquet, summary.csv, figure.png,
    manifest.json} and chunks/ (for resume). Returns the manifest (paths under "files").

    resume: keep the finished chunks of an earlier run of the same sweep and run the rest;
    refused (SweepError) when the sweep file, runs, seed or backend changed, or (on the
    neighbour grid) the grid's sizes, which are the platform's plan defaults. Under
    jax.distributed, process p runs chunks p, p+P, p+2P, ... (shared OUT needed) and
    process 0 writes the outputs. formats: the figure's formats ("png", "pdf", "svg");
    a two-axis grid is drawn as heatmaps, anything else as bars."""
    import jax
    from .. import neighbours, plots, sim, tables
    from .._progress import tqdm_class
    tqdm = tqdm_class()
    t_wall = time.perf_counter()
    if chunk_size is not None and (not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1):
        raise ValueError(f"chunk_size={chunk_size!r} is out of range: allowed an integer >= 1")
    n_dev = sim._n_devices(devices, sweep.config)
    platform = jax.local_devices()[0].platform
    proc, n_proc = jax.process_index(), jax.process_count()
    total = sweep.total_runs
    sim.check_rows(sweep.config, total, f"sweep {sweep.name}")   # before any work
    folder = Path(out) / sweep.name
    chunks_dir = folder / "chunks"
    plan_path = chunks_dir / "plan.json"
    fingerprint = sweep.fingerprint()
    # the grid's sizes are the platform's (Plan defaults): where a table overflows, runs
    # under other sizes differ, so a resume must not mix them (absent on all pairs)
    grid_sizes = neighbours.platform_signature(sweep.config)
    if grid_sizes is not None:
        fingerprint["neighbours"] = grid_sizes
    arena_bytes = per_arena_bytes(sweep.config)
    budget = memory_budget(platform, memory_gib, n_dev)

    # the plan: chunk size, fixed for the life of the sweep (resume reuses it)
    previous = None
    if plan_path.is_file():
        try:
            previous = json.loads(plan_path.read_text())
            old = previous["fingerprint"]
            if not (isinstance(old, dict) and isinstance(previous["chunk_size"], int)
                    and previous["chunk_size"] >= 1):
                raise ValueError("bad fields")
        except (OSError, ValueError, KeyError, TypeError) as e:
            if resume:
                raise SweepError(
                    f"cannot --resume {folder}: {plan_path} is damaged ({type(e).__name__}: "
                    f"{e}); rerun without --resume to start over", damaged=True) from None
            previous = None
    finished = folder / "manifest.json"
    if finished.is_file() and not overwrite and not (resume and previous is not None) \
            and proc == 0:   # (a --resume without a plan would start over: refused too)
        raise SweepError(
            f"{folder} already holds a finished sweep ({finished.name}); pass --overwrite to "
            "replace it, --resume to reuse its chunks, or another --out")
    if resume and previous is not None:
        old = previous.get("fingerprint", {})
        changed = [k for k in fingerprint if old.get(k) != fingerprint[k]]
        if changed:
            what = {"sha256": "the sweep file's contents", "runs": "--runs / runs",
                    "seed": "--seed / seed", "backend": "--backend / backend",
                    "results": "the resolved sweep (config, parameters, labels, runs, seed "
                               "or package version)",
                    "neighbours": "the neighbour grid's sizes (the execution plan's defaults "
                                  "for this platform or version)"}
            detail = "; ".join(
                f"{what[k]}: {_short(k, old.get(k))} then, {_short(k, fingerprint[k])} now"
                for k in changed)
            raise SweepError(
                f"cannot --resume {folder}: the sweep changed since that run started "
                f"({detail}). Rerun without --resume to start over, or pass another --out.",
                changed=detail)
        if chunk_size is not None and chunk_size != previous["chunk_size"]:
            raise SweepError(
                f"cannot --resume {folder} with --chunk-size {chunk_size}: it was started with "
                f"{previous['chunk_size']}; drop --chunk-size to reuse it")
        chunk_size = int(previous["chunk_size"])
        if previous.get("git_revision") != mio.git_revision():
            _say(quiet, f"note: resuming results made at git revision "
                        f"{previous.get('git_revision')}; this code is {mio.git_revision()}")
    elif resume:
        _say(quiet, f"note: nothing to resume in {folder}; starting from the beginning")
    if chunk_size is None:
        chunk_size = auto_chunk_size(total, n_dev, platform, arena_bytes, budget)
    chunks = plan_chunks(total, chunk_size)
    if proc == 0:
        fresh = not (resume and previous is not None)
        if fresh and chunks_dir.is_dir():
            stale = sorted(chunks_dir.glob("chunk_*.parquet"))
            if stale and previous is not None and len(stale) < previous.get("n_chunks", 0):
                _say(quiet, f"note: discarding {len(stale)} finished chunks of an earlier, "
                            f"unfinished run in {folder} (use --resume to continue one)")
            for f in stale:
                f.unlink()
            if overwrite:  # the finished outputs of the run being replaced
                for name in ("manifest.json", "runs.parquet", "summary.csv", "figure.png"):
                    (folder / name).unlink(missing_ok=True)
        for d in (chunks_dir, folder):
            mio.remove_temp_files(d)  # writes a kill interrupted: never renamed, never counted
        plan = {"fingerprint": fingerprint, "chunk_size": chunk_size, "n_chunks": len(chunks),
                "total_runs": total, "git_revision": mio.git_revision()}
        mio.atomic_write_json(plan_path, plan)
    _barrier("mjxswarm.sweep.plan")

    plan_hash = fingerprint["results"]
    if grid_sizes is not None:   # chunk files name the grid's sizes too
        plan_hash = hashlib.sha256((plan_hash + "\0" + grid_sizes).encode()).hexdigest()
    done, rejected = set(), []
    for i, (a, b) in enumerate(chunks):
        df, why = _read_chunk(_chunk_path(chunks_dir, i), sweep, plan_hash, i, a, b)
        if df is not None:
            done.add(i)
        elif why is not None:
            rejected.append((i, why))
    if rejected:
        i, why = rejected[0]
        _say(quiet, f"note: rerunning {len(rejected)} chunk file(s) in {chunks_dir} that do not "
                    f"match the plan (chunk {i}: {why})")
    todo = [i for i in range(len(chunks)) if i not in done and i % n_proc == proc]
    steps = sweep.config.n_steps
    _say(quiet, f"sweep {sweep.name}: {sweep.n_settings} settings x {sweep.runs} runs x "
                f"{sweep.config.horizon_s:g} s ({steps} steps) = {total} runs, in "
                f"{len(chunks)} chunks of {chunk_size} on {n_dev} {platform} device(s)"
                + (f"; {len(done)} already done" if done else ""))

    compile_s = 0.0
    memory = None
    # a chunk long enough to sit silent for many seconds reports progress segment by
    # segment of its episode loop (same results; a few more, smaller compiled programs)
    # (chained runs: one call per run instead)
    segments = 1 if quiet else execution.segments_for(sweep.config, chunk_size, n_dev, platform)
    if todo and not sweep.config.chain_runs:   # chained runs compile at their first chunk
        t0 = time.perf_counter()
        _say(quiet, f"compiling the simulator for chunks of {chunk_size} runs"
                    + (f" in {segments} segments of the episode (progress inside a chunk)"
                       if segments > 1 else "") + " ...")
        memory = sim.compile_evaluate(sweep.config, chunk_size, devices=n_dev, segments=segments)
        compile_s = time.perf_counter() - t0
        _say(quiet, f"compiled in {compile_s:.1f} s")
    run_s, steps_run = 0.0, 0
    bar = tqdm(total=sum(chunks[i][1] - chunks[i][0] for i in todo), unit="run",
               disable=quiet, desc=f"{sweep.name} ({len(todo)} chunk{'s' * (len(todo) != 1)})",
               leave=True, dynamic_ncols=True)
    try:
        for i in todo:
            mio.check_terminated()
            a, b = chunks[i]
            t0 = time.perf_counter()
            frame = _chunk_frame(sweep, a, b, chunk_size, n_dev, segments, bar.update)
            run_s += time.perf_counter() - t0
            steps_run += (b - a) * steps
            mio.atomic_write_parquet(frame, _chunk_path(chunks_dir, i),
                                     metadata=_chunk_metadata(plan_hash, i, a, b, frame))
            bar.set_postfix_str(f"{steps_run / max(run_s, 1e-9):,.0f} arena-steps/s")
    finally:
        bar.close()
    _barrier("mjxswarm.sweep.chunks")
    rate = steps_run / run_s if run_s > 0 else None
    if proc != 0:
        return {"files": {}, "arena_steps_per_s": rate, "compile_s": compile_s}

    frames = []
    for i, (a, b) in enumerate(chunks):
        df, why = _read_chunk(_chunk_path(chunks_dir, i), sweep, plan_hash, i, a, b)
        if df is None:
            raise SweepError(f"chunk {i} of {folder} is "
                             + (f"not this sweep's ({why})" if why else "missing")
                             + " after the run; rerun with --resume")
        frames.append(df)
    runs_df = pd.concat(frames, ignore_index=True)
    # a real check (not an assert: it must hold under python -O too)
    if len(runs_df) != total or runs_df.duplicated(["setting", "run"]).any():
        raise SweepError(f"the chunks of {folder} do not add up to the {total} runs of the "
                         "plan; rerun without --resume")
    summary = summarise(sweep, runs_df, n_boot=n_boot)
    formats = plots.parse_formats(formats)
    files = {"runs": folder / "runs.parquet", "summary": folder / "summary.csv",
             "figure": folder / f"figure.{formats[0]}", "manifest": folder / "manifest.json"}
    from .. import results as mresults
    mio.atomic_write_parquet(runs_df, files["runs"], metadata=mresults.table_metadata(
        "sweep", sweep.config, name=sweep.name, seed=sweep.seed, runs=sweep.runs,
        labels=list(sweep.labels), varying_params=_summary_columns(sweep)))
    mio.atomic_write_text(files["summary"], summary.to_csv(index=False))
    for fmt, p in plots.save(figure(sweep, summary), files["figure"], formats).items():
        files[f"figure_{fmt}"] = p
    wall_s = time.perf_counter() - t_wall
    inputs = {"name": sweep.name, "file": sweep.path, "text": sweep.source,
              "runs": sweep.runs, "seed": sweep.seed, "settings": sweep.n_settings,
              "labels": list(sweep.labels), "config": dataclasses.asdict(sweep.config),
              "config_changed": mresults.config_changes(sweep.config),
              "fingerprint": fingerprint}
    manifest = mio.manifest(
        "sweep", input=inputs, sweep=inputs,
        statistics={"interval": tables.describe_interval(), "error_bars": "SD (ddof = 1)"},
        execution={"chunk_size": chunk_size, "chunks": len(chunks), "chunks_run": len(todo),
                   "chunks_resumed": len(done), "devices_used": n_dev, "platform": platform,
                   "memory_budget_bytes": budget,
                   "compiled_temp_bytes_per_device":
                       None if memory is None else int(memory.temp_size_in_bytes)},
        timing={"wall_s": wall_s, "compile_s": compile_s, "run_s": run_s,
                "arena_steps_run": steps_run, "arena_steps_per_s": rate},
        files={k: str(v) for k, v in files.items()})
    mio.atomic_write_json(files["manifest"], manifest)
    if not quiet:
        print()
        print(tables.format_table(summary[["label", "runs"] + [c for c in summary.columns
                                  if any(c.startswith(m + "_") for m in sweep.metrics)]],
                                  sweep.metrics, index=["label"]))
        for c in sweep.claims:
            print(textwrap_claim(c))
        print()
        rate_txt = f", {rate:,.0f} arena-steps/s" if rate else ""
        print(f"done in {wall_s:.1f} s (compile {compile_s:.1f} s{rate_txt})")
        for k in ("runs", "summary", "manifest"):
            print(f"{k:>9}: {files[k]}")
        for fmt in formats:
            print(f"{'figure':>9}: {files[f'figure_{fmt}']}")
    return manifest


def textwrap_claim(text: str) -> str:
    import textwrap
    return textwrap.fill(f"paper: {text}", 100, subsequent_indent="       ")


