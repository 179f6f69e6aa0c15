"""The command lines show the CPU as one XLA host device per core (mjxswarm.host):
set before jax starts, the user's own XLA_FLAGS count wins, a bad value is refused."""
from __future__ import annotations

import os
import subprocess
import sys

ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "JAX_PLATFORMS": "cpu"}
ENV["XLA_FLAGS"] = os.environ.get("MJXSWARM_TEST_XLA_FLAGS", "")   # the session's only
ENV.pop("MJXSWARM_HOST_DEVICES", None)

PROBE = ("from mjxswarm import host; set_ = host.use_cores(); import jax; "
         "print(set_, jax.local_device_count(), host.cores())")


def _probe(**env):
    out = subprocess.run([sys.executable, "-c", PROBE], env={**ENV, **env},
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    set_, count, cores = out.stdout.split()
    return set_, int(count), int(cores)


def test_cli_processes_get_one_cpu_device_per_core_or_what_is_asked():
    set_, count, cores = _probe()
    assert count == cores and set_ == (str(cores) if cores > 1 else "None")
    assert _probe(MJXSWARM_HOST_DEVICES="3")[:2] == ("3", 3)
    assert _probe(MJXSWARM_HOST_DEVICES="1")[:2] == ("None", 1)
    # the user's own count wins, and is left as it was
    flags = f"{ENV['XLA_FLAGS']} --xla_force_host_platform_device_count=5".strip()
    assert _probe(XLA_FLAGS=flags, MJXSWARM_HOST_DEVICES="3")[:2] == ("None", 5)


def test_after_jax_started_nothing_changes(monkeypatch):
    import jax
    jax.numpy.zeros(1).block_until_ready()       # this process's backends are up
    from mjxswarm import host
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setenv("MJXSWARM_HOST_DEVICES", "3")
    assert host.use_cores() is None and os.environ["XLA_FLAGS"] == ""


def test_a_bad_host_device_count_is_a_one_line_usage_error():
    out = subprocess.run([sys.executable, "-m", "mjxswarm.sweep", "--runs", "1"],
                         env={**ENV, "MJXSWARM_HOST_DEVICES": "two"}, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2
    assert "MJXSWARM_HOST_DEVICES='two' is not allowed: an integer >= 1" in out.stderr
