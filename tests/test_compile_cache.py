"""The persistent compilation cache: a second process compiles nothing and gives the
same results; `--no-compile-cache` leaves the cache alone."""
import json
import os
import subprocess
import sys

import pytest

from mjxswarm import compile_cache

PROGRAM = r"""
import json, sys
import jax, numpy as np
events = {"hits": 0, "misses": 0}
def listen(name, **kw):
    if name == "/jax/compilation_cache/cache_hits": events["hits"] += 1
    if name == "/jax/compilation_cache/cache_misses": events["misses"] += 1
jax.monitoring.register_event_listener(listen)
import mjxswarm as mx
from mjxswarm import compile_cache, presets
compile_cache.enable(sys.argv[1])
table = mx.simulate(mx.Config(horizon_s=0.5), presets.get("fig9a").params, runs=2)
print(json.dumps(dict(events, tasks=table["tasks"].tolist())))
"""


def _run(folder):
    out = subprocess.run([sys.executable, "-c", PROGRAM, str(folder)], capture_output=True,
                         text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_second_process_loads_every_program_from_the_cache(tmp_path):
    cold, warm = _run(tmp_path), _run(tmp_path)
    assert cold["misses"] > 0 and cold["hits"] == 0
    assert warm["misses"] == 0 and warm["hits"] == cold["misses"]  # nothing compiled again
    assert warm["tasks"] == cold["tasks"]
    assert any(tmp_path.iterdir())


def test_default_folder_follows_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("MJXSWARM_CACHE_DIR", str(tmp_path / "c"))
    assert compile_cache.default_dir() == tmp_path / "c"
    monkeypatch.delenv("MJXSWARM_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert compile_cache.default_dir() == tmp_path / "x" / "mjxswarm" / "jax"


@pytest.mark.slow   # long (issue 15: the default suite within 6 min)
def test_sweep_cli_flag_skips_the_cache(tmp_path):
    sweep = tmp_path / "tiny.toml"
    sweep.write_text('name = "tiny"\nruns = 2\n[config]\nhorizon_s = 0.5\n'
                     '[[settings]]\nlabel = "a"\npreset = "fig9a"\n')
    env = dict(os.environ, MJXSWARM_CACHE_DIR=str(tmp_path / "cache"))
    args = [sys.executable, "-m", "mjxswarm.sweep", str(sweep), "--quiet", "--out"]
    subprocess.run(args + [str(tmp_path / "out1"), "--no-compile-cache"], env=env, check=True,
                   capture_output=True)
    assert not (tmp_path / "cache").exists()
    # another folder: a finished one is replaced only with --overwrite
    subprocess.run(args + [str(tmp_path / "out2")], env=env, check=True, capture_output=True)
    assert any((tmp_path / "cache").iterdir())


@pytest.mark.parametrize("module", ["mjxswarm.sweep.__main__", "mjxswarm.pso.__main__",
                                    "mjxswarm.calibrate", "mjxswarm.fidelity"])
def test_every_cli_offers_the_flag(module, capsys):
    import importlib
    with pytest.raises(SystemExit) as e:
        importlib.import_module(module).main(["--help"])
    assert e.value.code == 0
    assert "--no-compile-cache" in capsys.readouterr().out


def test_flag_off_leaves_the_folder_alone(monkeypatch, tmp_path):
    import argparse
    monkeypatch.setenv("MJXSWARM_CACHE_DIR", str(tmp_path / "c"))
    parser = argparse.ArgumentParser()
    compile_cache.add_flag(parser)
    assert compile_cache.from_args(parser.parse_args(["--no-compile-cache"])) is None
    assert not (tmp_path / "c").exists()


COUNT = r"""
import json, sys
import jax
misses = [0]
def listen(name, **kw):
    if name == "/jax/compilation_cache/cache_misses": misses[0] += 1
jax.monitoring.register_event_listener(listen)
import mjxswarm as mx
from mjxswarm import compile_cache, presets
compile_cache.enable(sys.argv[1])
config = mx.Config(horizon_s=0.5)
mx.simulate(config, "fig9a", runs=2)
simulate = misses[0]
key = mx.run_key(0, 0, 0)
before = misses[0]
mx.rollout(config, presets.get("fig9a").params, key)
print(json.dumps(dict(simulate=simulate, rollout=misses[0] - before)))
"""


def test_a_cold_process_compiles_few_programs(tmp_path):
    """A first `simulate` and `rollout` in a fresh process compile a handful of programs,
    not one per operation of their host-side steps (run keys, the rollout's metrics: each
    an XLA compile of its own when run eagerly, about 60 of them before; on a GPU every
    one costs a cold process time)."""
    out = subprocess.run([sys.executable, "-c", COUNT, str(tmp_path)], capture_output=True,
                         text=True, check=True).stdout
    counts = json.loads(out.strip().splitlines()[-1])
    assert counts["simulate"] <= 4, counts
    assert counts["rollout"] <= 2, counts
