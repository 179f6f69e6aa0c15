"""Summary tables (mjxswarm.tables): intervals, small samples, formatting."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mjxswarm import tables


def test_summarise_and_interval():
    df = pd.DataFrame({"g": ["x"] * 4 + ["y"] * 3 + ["z"], "m": [1., 2, 3, 4, 10, 12, 11, 5]})
    with pytest.warns(tables.SmallSampleWarning, match="z"):     # 1 run: no interval
        s = tables.summarise(df, "g", ["m"])
    assert list(s["g"]) == ["x", "y", "z"] and list(s["runs"]) == [4, 3, 1]
    assert s["m_mean"].tolist() == [2.5, 11.0, 5.0]
    assert s["m_std"].iloc[0] == pytest.approx(np.std([1, 2, 3, 4], ddof=1))
    assert s["m_sem"].iloc[0] == pytest.approx(s["m_std"].iloc[0] / 2)
    assert (s["m_ci_low"] <= s["m_mean"]).iloc[:2].all() and (s["m_mean"] <= s["m_ci_high"]).iloc[:2].all()
    # Student t: mean ± t(0.975, 3) * sem
    assert s["m_ci_high"].iloc[0] - 2.5 == pytest.approx(3.182446 * s["m_sem"].iloc[0], rel=1e-6)
    assert np.isnan(s["m_ci_low"].iloc[2]) and np.isnan(s["m_std"].iloc[2])
    with pytest.warns(tables.SmallSampleWarning):
        again = tables.summarise(df.iloc[::-1], "g", ["m"])
    assert again.set_index("g").loc["x", "m_ci_low"] == s.set_index("g").loc["x", "m_ci_low"]
    rng = np.random.default_rng(0)
    lo, hi = tables.bootstrap_ci(rng.normal(0, 1, 400), n_boot=2000, seed=0)
    assert -0.2 < lo < 0 < hi < 0.2 and hi - lo == pytest.approx(2 * 1.96 / 20, rel=0.2)
    text = tables.format_table(s, ["m"])
    assert "2.500 ± 1.291" in text and text.splitlines()[0].split()[:3] == ["g", "runs", "m"]
