"""Guard of the architecture refactor (issue 15): a fixed-seed mini-sweep of all 18 paper
settings on the CPU, for the default Config, Config.reference() and Config.calibrated(),
must give the run table stored in tests/data/guard_runs.csv bit for bit (every metric of
every run). The calibrated rows were added on 2026-12-18 (git 662fb34, a CPU-plan change
said to give the same bits, had changed the calibrated model's runs unseen: the wheel
slip's arithmetic is fused differently; docs/fidelity.md); the other rows did not change.

The table was written before `sim.step` was restructured (git 87b89c8 on main); regenerate
it only for a change that is meant to change results, with
    PYTHONPATH=. python tests/test_guard.py --write
and say why in the commit message.
"""
from __future__ import annotations

import pathlib
import sys

import numpy as np
import pandas as pd

DATA = pathlib.Path(__file__).parent / "data" / "guard_runs.csv"
RUNS, SEED, HORIZON_S = 2, 7, 30.0     # 469 steps: events processed, thresholds moved


def _table() -> pd.DataFrame:
    import jax
    from mjxswarm import presets
    from mjxswarm.config import Config, Params
    from mjxswarm.sim import simulate

    assert jax.default_backend() == "cpu", "the stored table is the CPU's"
    names = list(presets.PRESETS)
    params = Params.stack([presets.PRESETS[n].params for n in names])
    parts = []
    for model, config in (("default", Config(horizon_s=HORIZON_S)),
                          ("reference", Config.reference(horizon_s=HORIZON_S)),
                          ("calibrated", Config.calibrated(horizon_s=HORIZON_S))):
        df = simulate(config, params, runs=RUNS, seed=SEED, labels=names)
        df.insert(0, "model", model)
        parts.append(df)
    return pd.concat(parts, ignore_index=True)


def _write(df: pd.DataFrame) -> None:
    DATA.parent.mkdir(exist_ok=True)
    # 9 significant digits: a float32 reads back to the same bits
    df.to_csv(DATA, index=False, float_format="%.9g")


def _table_at_default_optimisation(tmp_path) -> pd.DataFrame:
    """`_table()` in a fresh process compiled as users' programs are: without the test
    session's faster-compiling XLA flags (tests/conftest.py), which change last bits."""
    import subprocess

    from conftest import users_env
    out = tmp_path / "guard.parquet"
    subprocess.run([sys.executable, __file__, "--parquet", str(out)], env=users_env(), check=True,
                   timeout=600)
    return pd.read_parquet(out)


def test_run_table_unchanged(tmp_path):
    import jax
    if jax.default_backend() != "cpu":
        import pytest
        pytest.skip("the stored table is the CPU's")
    stored = pd.read_csv(DATA)
    got = _table_at_default_optimisation(tmp_path)
    assert list(got.columns) == list(stored.columns)
    assert len(got) == len(stored) == 3 * 18 * RUNS
    # the guard is only worth something where runs do things: most settings process events
    per_setting = stored.groupby(["model", "label"]).tasks.sum()
    assert (per_setting > 0).mean() > 0.8, per_setting
    for col in got.columns:
        g, s = got[col].to_numpy(), stored[col].to_numpy()
        if g.dtype.kind == "f":
            g, s = g.astype(got[col].dtype), s.astype(got[col].dtype)
            same = (g == s) | (np.isnan(g) & np.isnan(s))
        else:
            same = g.astype(str) == s.astype(str)
        bad = np.flatnonzero(~same)
        assert not len(bad), (f"{col}: {len(bad)} of {len(g)} runs differ, first "
                              f"{stored.loc[bad[0], ['model', 'label', 'run']].to_dict()}: "
                              f"got {g[bad[0]]!r}, stored {s[bad[0]]!r}")


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        _write(_table())
        print(f"wrote {DATA}")
    elif sys.argv[1:2] == ["--parquet"] and len(sys.argv) == 3:   # the test's own process
        _table().to_parquet(sys.argv[2], index=False)
    else:
        sys.exit("usage: python tests/test_guard.py --write")
