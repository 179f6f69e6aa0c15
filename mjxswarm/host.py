"""The CPU's cores as XLA host devices, for the command lines (docs/sweeps.md "Several
devices").

On one XLA CPU device a step's many small operations run mostly one after another, on
about one core (docs/performance.md "Session of 2026-12-17 (fifth)"). Shown as several
host devices (XLA_FLAGS=--xla_force_host_platform_device_count=N), the batch is sharded
over them (`sim.evaluate`) and each runs its shard at the same time: the same results
(tests/test_sweep_run.py), 1.6–1.8x faster on a 2-core CPU. The command lines that
simulate call `use_cores()` first; library users set XLA_FLAGS themselves.

XLA reads the count when jax's CPU client starts, so this acts only before the first
computation of the process. Only the CPU backend's devices change: on a GPU machine the
GPUs stay the default devices.
"""
from __future__ import annotations

import os

FLAG = "--xla_force_host_platform_device_count"
ENV = "MJXSWARM_HOST_DEVICES"


def cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def requested() -> int:
    """The host device count asked for: $MJXSWARM_HOST_DEVICES (an integer >= 1), else
    the core count. ValueError naming the variable for anything else."""
    raw = os.environ.get(ENV)
    if raw is None or raw.strip() == "":
        return cores()
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{ENV}={raw!r} is not allowed: an integer >= 1 (1: one CPU device; "
                         f"unset: one per core, {cores()} here)")
    return n


def show_as(n: int) -> int | None:
    """Before jax's CPU client starts, add FLAG=n to XLA_FLAGS. Returns n, or None where
    nothing changed: XLA_FLAGS already names a count (the user's choice), n is 1, or jax's
    backends already started (setting it then would only reach child processes)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if FLAG in flags or n == 1:
        return None
    try:
        from jax._src import xla_bridge
        started = xla_bridge.backends_are_initialized()
    except (ImportError, AttributeError):     # no such query in this jax: assume started
        started = True
    if started:
        return None
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}={n}".strip()
    return n


def use_cores() -> int | None:
    """`show_as(requested())`: the CPU as one device per core, or as many as
    $MJXSWARM_HOST_DEVICES asks (not read where XLA_FLAGS already names a count)."""
    if FLAG in os.environ.get("XLA_FLAGS", ""):
        return None
    return show_as(requested())


def use_cores_for(parser) -> int | None:
    """`use_cores()` for a command line: a bad $MJXSWARM_HOST_DEVICES ends it through
    `parser.error` (argparse's one-line usage error, exit status 2)."""
    try:
        return use_cores()
    except ValueError as e:
        parser.error(str(e))
