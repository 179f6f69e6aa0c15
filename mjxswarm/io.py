"""Crash-safe file output and run manifests, shared by the sweep and PSO command lines.

Every writer puts the data in a temporary file in the target's directory, flushes and
fsyncs it, then `os.replace`s it onto the target: a reader (or a resumed run) sees either
the old file or the whole new one, never a torn one, even after kill -9 or power loss.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json",
           "atomic_write_parquet", "read_parquet_metadata", "frame_checksum", "manifest",
           "git_revision", "dependency_versions", "SCHEMA_VERSION", "PARQUET_KEY",
           "OutputLocked", "output_lock", "remove_temp_files", "file_mode", "cli_failure"]

# Version of the layout of manifest.json and of the metadata in our Parquet files; raise it
# when a key changes meaning or moves (docs/sweeps.md "Provenance" lists the keys).
SCHEMA_VERSION = 1
PARQUET_KEY = b"mjxswarm"   # key of our JSON in a Parquet file's key-value metadata


LOCK_NAME = ".lock"


class OutputLocked(RuntimeError):
    """Another live process is writing the same output folder."""


def file_mode() -> int:
    """Permissions of a new file under the user's umask (0o644 under the usual 022)."""
    try:  # Linux: read without changing it (os.umask is process-wide and not thread-safe)
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows: directories cannot be opened
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """A temporary file next to `path` (`.<name>.<random>.tmp`, the user's umask) for a
    writer that needs a path of its own (ffmpeg): on a clean exit from the block it is
    fsynced and renamed onto `path`; on any exception, Ctrl-C included, it is removed and
    `path` is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        try:
            os.fchmod(fd, file_mode())   # mkstemp makes 0600; use the user's umask
        except (AttributeError, OSError):  # pragma: no cover (Windows)
            pass
        os.close(fd)
        yield Path(tmp)
        fd = os.open(tmp, os.O_RDWR)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)


def _atomic(path, write) -> Path:
    """Call write(file object opened "wb") on a temp file next to `path`, then rename."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        write(f)
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically; returns the path."""
    return _atomic(path, lambda f: f.write(data))


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write `text` to `path` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode(encoding))


def _json_default(o: Any):
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, (_dt.datetime, _dt.date)):
        return o.isoformat()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int = 2) -> Path:
    """Write `obj` as JSON (numpy scalars/arrays, paths and datetimes converted; inf and
    nan written as JSON's Infinity/NaN extensions, which Python reads back)."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, default=_json_default) + "\n")


def atomic_write_parquet(df: pd.DataFrame, path: str | os.PathLike,
                         metadata: dict | None = None) -> Path:
    """Write a pandas DataFrame to Parquet (pyarrow) atomically; the index is dropped.
    metadata: a JSON-able dict stored in the file's key-value metadata under "mjxswarm"
    (with "schema_version" added), read back by `read_parquet_metadata`."""
    if metadata is None:
        return _atomic(path, lambda f: df.to_parquet(f, engine="pyarrow", index=False))
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.Table.from_pandas(df, preserve_index=False)
    ours = json.dumps({"schema_version": SCHEMA_VERSION, **metadata}, default=_json_default)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           PARQUET_KEY: ours.encode()})
    return _atomic(path, lambda f: pq.write_table(table, f))


def frame_checksum(df: "pd.DataFrame") -> str:
    """sha256 over a DataFrame's column names, dtypes and values (in order): any edited
    value, row or column changes it; the same data read back from Parquet gives the same."""
    import numpy as np
    h = hashlib.sha256()
    for name in df.columns:
        col = df[name]
        values = col.to_numpy()
        h.update(f"{name}\0{col.dtype}\0{len(values)}\0".encode())
        if values.dtype.kind in "biufc":
            h.update(np.ascontiguousarray(values).tobytes())
        else:
            h.update("\0".join(map(str, values.tolist())).encode())
    return h.hexdigest()


# ---- one writer per output folder ------------------------------------------------------

def _holder(text: str) -> str:
    try:
        info = json.loads(text)
        return (f"pid {info.get('pid')} on host {info.get('host')} "
                f"(since {info.get('started_utc')}, {info.get('command', '?')})")
    except (ValueError, AttributeError):
        return "another process (no holder recorded)"


class output_lock:
    """An advisory lock (fcntl.flock) on DIR/.lock for the life of a `with` block: one
    writer per output folder. A second writer gets `OutputLocked` naming the holder (pid,
    host, start time). The operating system drops the lock when its process ends (even
    by kill -9), so the lock file a dead process leaves is taken over by the next run;
    its old holder is reported in `previous`. Where flock is unavailable (Windows) no
    lock is taken. Network file systems need working POSIX locks (NFSv4 has them)."""

    def __init__(self, directory, command: str = ""):
        self.directory = Path(directory)
        self.command = command
        self.fd: int | None = None
        self.previous: str | None = None

    def __enter__(self) -> "output_lock":
        try:
            import fcntl
        except ImportError:  # pragma: no cover
            return self
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / LOCK_NAME
        fd = os.open(path, os.O_RDWR | os.O_CREAT, file_mode())
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                text = os.pread(fd, 4096, 0).decode(errors="replace")
            finally:
                os.close(fd)
            raise OutputLocked(
                f"{self.directory} is being written by {_holder(text)}: wait for it to "
                "finish, or pass another --out") from None
        old = os.pread(fd, 4096, 0).decode(errors="replace").strip()
        if old:
            self.previous = _holder(old)   # a run that ended without releasing (killed)
        info = {"pid": os.getpid(), "host": platform.node(), "command": self.command,
                "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            try:
                os.ftruncate(self.fd, 0)  # released cleanly: no holder left behind
            except OSError:
                pass
            os.close(self.fd)             # closing drops the flock
            self.fd = None


def remove_temp_files(directory: str | os.PathLike) -> list[Path]:
    """Delete the temporary files (".<name>.<random>.tmp") that writes interrupted by a
    kill left in `directory` (never renamed onto a result, so never part of one). Call
    it only while holding the folder's lock. Returns the removed paths."""
    directory = Path(directory)
    removed = []
    if directory.is_dir():
        for f in directory.glob(".*.tmp"):
            try:
                f.unlink()
                removed.append(f)
            except FileNotFoundError:
                pass
    return removed


def read_parquet_metadata(path: str | os.PathLike) -> dict:
    """The dict `atomic_write_parquet(..., metadata=...)` stored in a Parquet file; {} when
    the file has none (written by another tool or an older version) or cannot be read."""
    import pyarrow.parquet as pq
    try:
        raw = (pq.read_schema(path).metadata or {}).get(PARQUET_KEY)
        out = {} if raw is None else json.loads(raw)
    except Exception:   # unreadable or damaged: no metadata to trust
        return {}
    return out if isinstance(out, dict) else {}


def git_revision(directory: str | os.PathLike | None = None) -> str | None:
    """The git commit of `directory` (default: this package's checkout), with "-dirty"
    when tracked files are modified; None outside a git checkout or without git."""
    directory = Path(directory) if directory else Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=directory, capture_output=True,
                             text=True, timeout=10)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=directory, capture_output=True, text=True, timeout=10)
        return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _requirement_names(dist: str) -> list[str]:
    """Names of the distributions `dist` requires (extras left out, markers evaluated)."""
    from importlib import metadata
    try:
        reqs = metadata.requires(dist) or []
    except metadata.PackageNotFoundError:
        return []
    names = []
    for r in reqs:
        req, _, marker = r.partition(";")
        if "extra" in marker:
            continue
        if marker.strip():
            try:
                from packaging.markers import Marker
                if not Marker(marker.strip()).evaluate():
                    continue
            except Exception:   # no `packaging`, or a marker it cannot read: keep it
                pass
        m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", req)
        if m:
            names.append(m.group(1))
    return names


def dependency_versions(dist: str = "mjxswarm") -> dict[str, str | None]:
    """Installed version of every distribution `dist` needs, directly or through another
    (its requirements without extras, recursively), and of every installed jax plugin
    (e.g. jax-cuda12-plugin); None where one is not installed. Sorted by name."""
    from importlib import metadata
    seen: dict[str, str | None] = {}
    todo = _requirement_names(dist)
    todo += [d.metadata["Name"] for d in metadata.distributions()
             if (d.metadata["Name"] or "").lower().startswith(("jax", "jaxlib"))]
    while todo:
        name = todo.pop()
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in seen:
            continue
        try:
            seen[key] = metadata.version(name)
        except metadata.PackageNotFoundError:
            seen[key] = None
            continue
        todo += _requirement_names(name)
    return dict(sorted(seen.items()))


def manifest(kind: str | None = None, **extra: Any) -> dict:
    """What produced a result: schema version, kind ("sweep", "pso"), the command line
    (`sys.orig_argv`) and working directory, package, jax and python versions, every
    dependency's version, jax devices and device kind, platform, git revision (when there
    is one), UTC time; `extra` items are added (and win)."""
    import jax

    from . import __version__
    try:
        import jaxlib
        jaxlib_version = jaxlib.__version__
    except (ImportError, AttributeError):
        jaxlib_version = None
    devices = jax.devices()
    argv = list(getattr(sys, "orig_argv", sys.argv))
    out = {
        "schema_version": SCHEMA_VERSION,
        "kind": kind,
        "command": {"argv": argv, "line": shlex.join(argv), "cwd": os.getcwd()},
        "package": "mjxswarm",
        "version": __version__,
        "jax": jax.__version__,
        "jaxlib": jaxlib_version,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "backend": jax.default_backend(),
        "devices": [str(d) for d in devices],
        "device_kind": devices[0].device_kind if devices else None,
        "process_index": jax.process_index(),
        "process_count": jax.process_count(),
        "git_revision": git_revision(),
        "dependencies": dependency_versions(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    out.update(extra)
    return out


# ---- command-line endings --------------------------------------------------------------

class Terminated(BaseException):
    """Raised in the main thread when SIGTERM arrives (see `sigterm_raises`); like
    KeyboardInterrupt it unwinds through every `finally`, so atomic writes clean up."""


def cli_failure(error: BaseException, saved: str,
                how: str = "rerun with --resume to continue") -> int:
    """Print the one line a command-line tool ends with on `error` and return its exit
    status: 130 on Ctrl-C, 143 on SIGTERM (`saved` says what is kept, `how` how to go on),
    2 for an unwritable output path (OSError) or any refused input or state."""
    if isinstance(error, KeyboardInterrupt):
        print(f"\ninterrupted: {saved}; {how}", file=sys.stderr)
        return 130
    if isinstance(error, Terminated):
        print(f"terminated: {saved}; {how}", file=sys.stderr)
        return 143
    if isinstance(error, OSError):   # unwritable, missing or odd output paths
        where = f" {error.filename}" if error.filename else ""
        print(f"error: cannot write the outputs{where}: {error.strerror or error}", file=sys.stderr)
        return 2
    print(f"error: {error}", file=sys.stderr)
    return 2


_terminate_requested = False
_interrupt_requested = False


class sigterm_raises:
    """Within a `with` block, SIGTERM raises `Terminated` instead of killing the process
    at once, so a command line can end cleanly (exit 143) with its finished work saved.
    Outside the main thread it does nothing.

    Python swallows an exception raised where it cannot propagate (a garbage-collector
    callback, a `__del__`, a weakref finaliser: JAX runs its own at gc time) and prints it
    as "Exception ignored in ... Traceback". A signal's exception can land there: SIGTERM's
    `Terminated`, or Ctrl-C's KeyboardInterrupt, which would then be lost and the command
    run on. So within the block such a swallowed `Terminated` or KeyboardInterrupt is
    recorded instead of printed (`sys.unraisablehook`; every other unraisable exception
    goes to the hook that was there before), `check_terminated()` at each unit of work (a
    sweep's chunk, a PSO iteration) raises it again, and the block's end raises it if
    nothing did: the command still ends with 143 or 130, its one line and no traceback."""

    def __enter__(self):
        import signal
        import threading
        global _terminate_requested, _interrupt_requested
        self._old = self._old_hook = None
        _terminate_requested = _interrupt_requested = False
        if threading.current_thread() is threading.main_thread():
            def handler(signum, frame):
                global _terminate_requested
                _terminate_requested = True
                raise Terminated()
            self._old = signal.signal(signal.SIGTERM, handler)
            self._old_hook = previous = sys.unraisablehook

            def hook(unraisable):
                global _terminate_requested, _interrupt_requested
                if isinstance(unraisable.exc_value, Terminated):
                    _terminate_requested = True
                elif isinstance(unraisable.exc_value, KeyboardInterrupt):
                    _interrupt_requested = True
                else:
                    previous(unraisable)
            sys.unraisablehook = hook
        return self

    def __exit__(self, exc_type, exc, tb):
        global _terminate_requested, _interrupt_requested
        if self._old is not None:
            import signal
            signal.signal(signal.SIGTERM, self._old)
            sys.unraisablehook = self._old_hook
        terminate, interrupt = _terminate_requested, _interrupt_requested
        _terminate_requested = _interrupt_requested = False
        if exc_type is None:
            if terminate:
                raise Terminated()
            if interrupt:
                raise KeyboardInterrupt()
        return False


def check_terminated() -> None:
    """Raise `Terminated` if SIGTERM arrived inside `sigterm_raises` and its exception
    was swallowed on the way, KeyboardInterrupt if a Ctrl-C's was (see there); a no-op
    otherwise. Called between units of work, never inside traced code."""
    if _terminate_requested:
        raise Terminated()
    if _interrupt_requested:
        raise KeyboardInterrupt()


def one_line_on_signals(saved: str, how: str):
    """Decorator for a command line's `main(argv) -> int`: Ctrl-C and SIGTERM end it with
    `cli_failure`'s one line (130 / 143, `saved` and `how` as there) instead of a
    traceback or an abrupt kill. (The sweep and PSO command lines end themselves, in the
    `except` of their other errors; calibrate too, its `saved` naming the output folder it
    parses.)"""
    import functools

    def wrap(main):
        @functools.wraps(main)
        def run(argv=None) -> int:
            try:
                with sigterm_raises():
                    return main(argv)
            except (KeyboardInterrupt, Terminated) as e:
                return cli_failure(e, saved, how)
        return run
    return wrap


class plain_warnings:
    """Command lines: print the package's own warnings (`SmallSampleWarning`,
    `FlatObjectiveWarning`, ...) as one line "warning: <message>" on stderr, without
    the source line Python's default format adds; other warnings keep that format.
    Only the format changes, so `warnings` filters and recorders (pytest.warns) still
    see every warning."""

    def __enter__(self):
        import warnings
        self._old = warnings.formatwarning

        def format(message, category, filename, lineno, line=None):
            if category.__module__.split(".")[0] == "mjxswarm":
                return f"\nwarning: {message}\n"
            return self._old(message, category, filename, lineno, line)
        warnings.formatwarning = format
        return self

    def __exit__(self, *exc):
        import warnings
        warnings.formatwarning = self._old
        return False


def int_flag(flag: str, lo: int, hi: int | None = None):
    """An argparse `type` for an integer flag in lo..hi: a bad value is refused where it
    enters, naming the flag, the value and what is allowed."""
    import argparse

    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} {s!r}: expected an integer") from None
        if v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" + (f" and <= {hi}" if hi is not None else "")
            raise argparse.ArgumentTypeError(f"{flag} {v}: out of range, allowed {rng}")
        return v
    return parse


MAX_SEED = 2**32 - 1   # run keys use 32-bit words (sim.MAX_ID, a layer io may not import): larger seeds would wrap


def one_line_parser_error(parser) -> None:
    """Make an argparse parser report a usage error as one line ("error: ...; see
    --help") with exit status 2, instead of the usage block."""
    def error(message: str):
        parser.exit(2, f"error: {message} (see {parser.prog} --help)\n")
    parser.error = error
