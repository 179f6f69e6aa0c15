"""Checkpoints of a tuning run: the swarm state, history and convergence after every
iteration, with the spec's fingerprint and a SHA-256 of the arrays; `load` refuses a
damaged, edited or foreign one with a `TuneError` that says what to do."""
from __future__ import annotations

import hashlib
import io as _bytes_io
from pathlib import Path

import numpy as np

from .. import io as mio
from . import core
from .tunespec import TuneSpec


class TuneError(ValueError):
    """A tuning run that cannot start as asked (locked or finished folder, damaged or
    foreign checkpoint); the message says what to do."""


def grid_sizes(spec: TuneSpec) -> str:
    """The neighbour grid's sizes this platform's plan gives the spec's Config
    (`neighbours.signature`; "" on the all-pairs path): a run that overflows a table
    differs under other sizes, and CPUs and GPUs keep different candidates, so a
    checkpoint is resumed only under the sizes it was written with."""
    from .. import neighbours
    return neighbours.platform_signature(spec.config) or ""


def save(path: Path, spec: TuneSpec, state, done: int, history: dict,
                     convergence: dict) -> None:
    arrays = {f"state/{k}": v for k, v in core.state_to_arrays(state).items()}
    arrays.update({f"history/{k}": np.asarray(v) for k, v in history.items()})
    arrays.update({f"convergence/{k}": np.asarray(v) for k, v in convergence.items()})
    arrays["fingerprint"] = np.array(spec.fingerprint())
    arrays["neighbours"] = np.array(grid_sizes(spec))
    arrays["done"] = np.array(done)
    arrays["checksum"] = np.array(arrays_checksum(arrays))
    buf = _bytes_io.BytesIO()
    np.savez(buf, **arrays)
    mio.atomic_write_bytes(path, buf.getvalue())


def arrays_checksum(arrays: dict) -> str:
    """sha256 over every array's name, dtype, shape and bytes but "checksum" itself."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        if k == "checksum":
            continue
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def load(path: Path, spec: TuneSpec):
    """(state, done, history, convergence) of a checkpoint of this spec; TuneError when
    it is damaged, edited, of another spec or inconsistent."""
    def damaged(why):
        return TuneError(f"{path}: refusing to resume: the checkpoint is damaged ({why}); "
                         "run without --resume to start over")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # truncated, not a zip, not numpy
        raise damaged(f"{type(e).__name__}: {e}") from None
    if "checksum" not in arrays or "fingerprint" not in arrays or "done" not in arrays:
        raise damaged("it lacks its fingerprint or checksum")
    if str(arrays["checksum"]) != arrays_checksum(arrays):
        raise damaged("its contents do not match its checksum")
    if str(arrays["fingerprint"]) != spec.fingerprint():
        raise TuneError(
            f"{path}: refusing to resume: the checkpoint was written for a different "
            "tuning file or different --particles/--iterations/--runs/--seed (or another "
            "resolved setting or package version); run without --resume to start over")
    # checkpoints from before the sizes were recorded: as on the all-pairs path
    then, now = str(arrays.get("neighbours", "")), grid_sizes(spec)
    if then != now:
        raise TuneError(
            f"{path}: refusing to resume: the checkpoint was written under other neighbour "
            f"grid sizes (the execution plan's defaults for a platform or version: "
            f"{then or 'none, all pairs'} then, {now or 'none, all pairs'} now); run without "
            "--resume to start over, or resume on the platform that wrote it")
    done = arrays["done"]
    if done.shape != () or done.dtype.kind not in "iu" or not 0 <= int(done) <= spec.iterations:
        raise damaged(f"done={done!r}, allowed an integer 0..{spec.iterations}")
    done = int(done)
    history = {k[8:]: list(v) for k, v in arrays.items() if k.startswith("history/")}
    convergence = {k[12:]: list(v) for k, v in arrays.items() if k.startswith("convergence/")}
    rows = done * spec.options.rows
    bad = [k for k, v in history.items() if len(v) != rows] + \
        [k for k, v in convergence.items() if len(v) != done]
    if bad or (done and not (history and convergence)):
        raise damaged(f"its history does not hold {done} iterations ({', '.join(bad[:3])})")
    try:
        state = core.state_from_arrays({k[6:]: v for k, v in arrays.items()
                                        if k.startswith("state/")})
    except (KeyError, TypeError, ValueError) as e:
        raise damaged(f"swarm state: {e}") from None
    if np.shape(state.position) != (spec.options.particles, len(spec.space.dims)):
        raise damaged(f"swarm state of shape {np.shape(state.position)}")
    return state, done, history, convergence
