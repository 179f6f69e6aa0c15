"""The sensitivity table's variants file and its bookkeeping."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mjxswarm import claims, fidelity, sweep
from mjxswarm.config import Config


def test_shipped_variants_each_change_one_choice_of_the_reference():
    top, variants = fidelity.load_variants(sweep.sweeps_dir() / "fidelity.toml")
    assert top["seed"] != 0                       # held out from the paper sweep's seed
    ref = claims.model_config(Config(), "reference")
    assert variants[0].model == "reference" and not variants[0].config
    assert any(v.model == "calibrated" for v in variants)
    for v in variants:
        cfg = claims.model_config(Config(), v.model, v.config)
        if v.model == "reference" and v.config:
            changed = {k for k in v.config if getattr(cfg, k) != getattr(ref, k)}
            assert changed == set(v.config) and changed, v.name


@pytest.mark.parametrize("text, message", [
    ("[[variants]]\nname = 'a'\nmodel = 'webots'\n", "model = 'webots'"),
    ("[[variants]]\nname = 'a'\nconfig = { arena = 2 }\n", "unknown Config fields"),
    ("[[variants]]\nname = 'a'\nconfig = { camera_period = 0 }\n", "camera_period"),
    ("[[variants]]\nname = 'a'\n[[variants]]\nname = 'a'\n", "repeat"),
    ("seed = 1\n", "no \\[\\[variants\\]\\]"),
    ("[[variants]]\nname = 'a'\ncolour = 1\n", "unknown keys"),
    ("[[variants]]\nname = 'a'\nparams = { wheel_slipp = 0.1 }\n", "not a Params field"),
    ("[[variants]]\nname = 'a'\nparams = { wheel_slip = 2.0 }\n", "wheel_slip"),
])
def test_bad_variants_files_are_refused_with_the_place(tmp_path, text, message):
    path = tmp_path / "f.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        fidelity.load_variants(path)


def _report(verdicts, agree):
    ours = pd.DataFrame({"id": [f"c{i}" for i in range(len(verdicts))], "verdict": verdicts})
    orig = pd.DataFrame({"id": ours.id, "verdict": ["holds", "fails", "n/a"][: len(verdicts)]})
    settings = pd.DataFrame({"label": ["a", "b"], "agree": agree, f"{claims.NT}_agree": [True, True],
                             f"{claims.DN}_agree": agree, f"{claims.NT}_ours": [5.0, 9.0]})
    return {"ours": ours, "original": orig, "settings": settings}


def test_sensitivity_counts_flips_against_the_first_variant():
    vs = [fidelity.Variant("base", "", "default", {}), fidelity.Variant("other", "", "default", {})]
    table = fidelity.sensitivity({"base": _report(["holds", "holds", "fails"], [True, False]),
                                  "other": _report(["holds", "fails", "fails"], [True, True])}, vs)
    assert table.holds.tolist() == [2, 1]
    assert table.same_as_original.tolist() == [1, 2] and table.tested_on_both.tolist() == [2, 2]
    assert table.settings_agree.tolist() == [1, 2]
    assert table.flipped_vs_first.tolist() == ["", "c1"]
    assert "`c1`" in fidelity.format_markdown(table, "base")


def test_fidelity_chance_matches_the_normal_law():
    """benchmarks/fidelity_chance.py (docs/fidelity.md's "How far the target can be
    reached"): uncorrelated metrics at k = 1 agree with probability P(|N(0,1)| < 2)^2, and
    the seeds share the original sample, so their counts are correlated."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "benchmarks" / "fidelity_chance.py"
    spec = importlib.util.spec_from_file_location("fidelity_chance", path)
    chance = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(chance)
    rng = np.random.default_rng(0)
    ok = chance.agree_counts(np.zeros(18), 40_000, 2, 1.0, rng)
    assert abs(ok.mean() - 0.9545 ** 2) < 0.005
    n = ok.sum(-1)
    # seeds share the original's sample: their counts correlate (0.13; 0 +- 0.005 if not)
    assert np.corrcoef(n[:, 0], n[:, 1])[0, 1] > 0.08
    rho = chance.run_level_correlation()
    assert len(rho) == 18 and all(-1 < r < 0 for r in rho.values())
