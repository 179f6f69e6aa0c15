"""Sweep files (mjxswarm.sweep.schema): schema errors (located, listing valid keys),
expansion of settings and grids, the shipped figure files against the paper's captions.
No simulation runs here."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from mjxswarm import Params, presets, sweep
from mjxswarm.spec import SpecError

SWEEPS = Path(__file__).resolve().parent.parent / "sweeps"

GOOD = """\
name = "t"
runs = 4
seed = 3

[config]
horizon_s = 3
n_events = 3
n_robots = 2

[base]
comm_range = 0.3

[[settings]]
label = "a"
theta = 5

[[settings]]
label = "b"
theta = 8
steepness = 10
"""


def _err(text: str, path="bad.toml", **kw) -> SpecError:
    with pytest.raises(SpecError) as e:
        sweep.loads(text, path, **kw)
    return e.value


def _line(text: str, needle: str) -> int:
    return next(i for i, l in enumerate(text.splitlines(), 1) if needle in l)


# ---- schema errors ------------------------------------------------------------------

def test_unknown_top_level_key_names_key_file_line_and_valid_keys():
    text = GOOD.replace("seed = 3", "seed = 3\nrunz = 5")
    e = _err(text)
    assert e.file == "bad.toml" and e.line == _line(text, "runz") and e.key == ("runz",)
    msg = str(e)
    assert msg.startswith(f"bad.toml:{e.line}: runz") and "unknown key 'runz'" in msg
    for k in sweep.TOP_KEYS:
        assert k in msg


def test_unknown_setting_key_lists_params_fields():
    text = GOOD.replace('theta = 8\n', 'theta = 8\nthreshold = 3\n')
    e = _err(text)
    assert e.key == ("settings", 1, "threshold") and e.line == _line(text, "threshold")
    assert "steepness" in str(e) and "delta_theta" in str(e) and "label" in str(e)


def test_unknown_config_key_lists_config_fields():
    text = GOOD.replace("n_robots = 2", "n_robot = 2")
    e = _err(text)
    assert e.key == ("config", "n_robot") and e.line == _line(text, "n_robot")
    assert "n_robots" in str(e) and "horizon_s" in str(e)


@pytest.mark.parametrize("old,new,key,words", [
    ("runs = 4", 'runs = "ten"', ("runs",), "wrong type"),
    ("runs = 4", "runs = 2.5", ("runs",), "wrong type"),
    ("theta = 8", 'theta = "high"', ("settings", 1, "theta"), "wrong type"),
    ("horizon_s = 3", 'horizon_s = "3"', ("config", "horizon_s"), "wrong type"),
    ("n_events = 3", "n_events = 3.0", ("config", "n_events"), "wrong type"),
    ('label = "a"', "label = 1", ("settings", 0, "label"), "wrong type"),
])
def test_wrong_types(old, new, key, words):
    text = GOOD.replace(old, new, 1)
    e = _err(text)
    assert e.key == key and e.line == _line(text, new) and words in str(e)


@pytest.mark.parametrize("old,new,key,words", [
    ("runs = 4", "runs = 0", ("runs",), "allowed >= 1"),
    ("seed = 3", "seed = -1", ("seed",), "allowed >= 0"),
    ("theta = 8", "theta = -1", ("settings", 1, "theta"), "theta=-1.0 is out of range"),
    ("steepness = 10", "steepness = 0", ("settings", 1, "steepness"), "out of range"),
    ("comm_range = 0.3", "comm_range = -0.3", ("base", "comm_range"), "out of range"),
    ("theta = 5", "theta = nan", ("settings", 0, "theta"), "nan"),
    ("n_robots = 2", "n_robots = 0", ("config", "n_robots"), "n_robots=0 is out of range"),
    ("horizon_s = 3", "horizon_s = -3", ("config", "horizon_s"), "out of range"),
])
def test_values_out_of_range(old, new, key, words):
    text = GOOD.replace(old, new, 1)
    e = _err(text)
    assert e.key == key, str(e)
    assert e.line == _line(text, new) and words in str(e)


def test_structural_errors():
    assert "exactly one of [[settings]]" in str(_err(GOOD + '\n[grid]\ntheta = [1, 2]\n'))
    no_settings = GOOD.split("[[settings]]")[0]
    assert "has neither" in str(_err(no_settings))
    e = _err(GOOD.replace('label = "b"', 'label = "a"'))
    assert e.key == ("settings", 1, "label") and "used twice" in str(e)
    e = _err(GOOD.replace('label = "b"\n', ''))
    assert e.key == ("settings", 1) and "missing required key 'label'" in str(e)
    e = _err(GOOD.replace('name = "t"', 'name = "../up"'))
    assert e.key == ("name",) and "output folder" in str(e)
    e = _err(GOOD.replace('name = "t"\n', ''))
    assert "missing required key 'name'" in str(e)
    e = _err(GOOD.replace('label = "a"', 'label = "a"\npreset = "fig3z"'))
    assert e.key == ("settings", 0, "preset") and "fig3a" in str(e) and "fig9d" in str(e)
    e = _err(GOOD.replace("[config]", 'backend = "planar"\n[config]\nbackend = "mjx"'))
    assert "set it once" in str(e)
    e = _err(GOOD.replace("[config]", 'backend = "bullet"\n[config]'))
    assert "backend" in str(e) and "planar" in str(e)
    e = _err(GOOD.replace("runs = 4", 'runs = 4\nmetrics = ["tasks_per_minute"]'))
    assert e.key == ("metrics", 0) and "tasks_per_min" in str(e)


def test_toml_syntax_error_has_line():
    text = GOOD.replace("theta = 8", "theta = = 8")
    e = _err(text)
    assert e.line == _line(text, "theta = = 8") and "not valid TOML" in str(e)


def test_grid_errors():
    head = GOOD.split("[[settings]]")[0]
    e = _err(head + "[grid]\ntheta = []\n")
    assert e.key == ("grid", "theta") and "empty" in str(e)
    e = _err(head + "[grid]\ntheta = [1, 2, 1]\n")
    assert e.key == ("grid", "theta", 2) and "twice" in str(e)
    text = head + "[grid]\nsteepness = [2, inf]\ntheta = [1,\n  -2]\n"
    e = _err(text)
    assert e.key == ("grid", "theta") and "theta=-2.0 is out of range" in str(e)
    e = _err(head + '[grid]\ntheta = [1, 2]\nlabel = "{thta}"\n')
    assert e.key == ("grid", "label") and "theta" in str(e)
    e = _err(head + "[grid]\nlabel = \"x\"\n")
    assert "no axes" in str(e)
    e = _err(head + "[grid]\nthetas = [1]\n")
    assert e.key == ("grid", "thetas") and "unknown key" in str(e)


def test_file_errors(tmp_path):
    with pytest.raises(SpecError, match="file not found"):
        sweep.load(tmp_path / "none.toml")


def test_cli_schema_error_exits_2_and_runs_nothing(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace("theta = 8", "theta = -8"))
    rc = sweep.main([str(f), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and f"{f}:{_line(f.read_text(), 'theta = -8')}" in err
    assert "settings[1].theta" in err
    assert not (tmp_path / "out").exists()


def test_cli_flags_validated(capsys):
    for argv, words in ((["--runs", "0"], "--runs 0"), (["--chunk-size", "x"], "--chunk-size"),
                        (["--backend", "bullet"], "--backend"), (["--seed", "-3"], "--seed")):
        with pytest.raises(SystemExit) as e:
            sweep.main(argv)
        assert e.value.code == 2 and words in capsys.readouterr().err


def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit):
        sweep.main(["--help"])
    out = capsys.readouterr().out
    for flag in ("FILE", "--runs", "--seed", "--backend", "--out", "--chunk-size", "--resume",
                 "--quiet", "--memory-gib", "paper.toml"):
        assert flag in out


# ---- expansion ----------------------------------------------------------------------

def test_settings_expand_with_precedence():
    text = """\
name = "p"
[base]
preset = "fig9a"
beta = 0.3
comm_range = 0.2
[[settings]]
label = "base preset, base values"
[[settings]]
label = "own preset, then base values, then own"
preset = "fig5c"
comm_range = 0.1
"""
    s = sweep.loads(text)
    p0, p1 = s.params[0], s.params[1]
    assert p0 == presets.get("fig9a").params.replace(beta=0.3, comm_range=0.2)
    assert p1 == presets.get("fig5c").params.replace(beta=0.3, comm_range=0.1)
    assert s.labels == ("base preset, base values", "own preset, then base values, then own")


def test_overrides_and_defaults():
    s = sweep.loads(GOOD, runs=7, seed=11, backend="mjx")
    assert (s.runs, s.seed, s.config.backend) == (7, 11, "mjx")
    s = sweep.loads(GOOD)
    assert (s.runs, s.seed, s.config.n_robots, s.config.horizon_s) == (4, 3, 2, 3.0)
    assert s.params == Params.stack([Params(theta=5, comm_range=0.3),
                                     Params(theta=8, steepness=10, comm_range=0.3)])
    assert s.metrics == sweep.DEFAULT_METRICS and s.total_runs == 8
    assert sweep.loads(GOOD.replace("runs = 4\n", "")).runs == 40


def test_grid_expands_to_the_cartesian_product_in_file_order():
    s = sweep.load(SWEEPS / "grid_theta_n.toml")
    thetas = [2, 3, 4, 5, 6, 8, 10, 12]
    ns = [2, 5, 10, 30, math.inf]
    assert s.n_settings == 40 and s.axes == ("theta", "steepness") and s.total_runs == 1600
    want = [(t, n) for t in thetas for n in ns]
    got = list(zip(s.params.theta.tolist(), s.params.steepness.tolist()))
    assert got == want
    assert s.labels[0] == "theta=2, n=2" and s.labels[-1] == "theta=12, n=inf"
    base = presets.get("fig3a").params
    for i, (t, n) in enumerate(want):
        assert s.params[i] == base.replace(theta=t, steepness=n)


def test_grid_default_labels_name_every_axis():
    head = GOOD.split("[[settings]]")[0]
    s = sweep.loads(head + "[grid]\ndelta_theta = [0, 0.01]\nbeta = [0.1]\n")
    assert s.labels == ("delta_theta=0, beta=0.1", "delta_theta=0.01, beta=0.1")
    assert np.allclose(s.params.comm_range, 0.3)


# ---- the shipped files against the paper ----------------------------------------------

FIGURE_FILES = {"fig3_4": "fig3_4_fixed", "fig5_6": "fig5_6_adaptive",
                "fig7_8": "fig7_8_specialised", "fig9_10": "fig9_10_public"}

# The paper's captions, transcribed: figure -> label -> values they state.
INF = math.inf
CAPTIONS = {
    "fig3_4": {"a": dict(theta=5, steepness=INF), "b": dict(theta=8, steepness=INF),
               "c": dict(theta=5, steepness=10), "d": dict(theta=8, steepness=10),
               "e": dict(theta=5, steepness=30), "f": dict(theta=8, steepness=30)},
    "fig5_6": {"a": dict(steepness=30, delta_theta=0.1), "b": dict(steepness=30, delta_theta=0.01),
               "c": dict(steepness=30, delta_theta=0.1), "d": dict(steepness=30, delta_theta=0.01)},
    "fig7_8": {"a": dict(steepness=30, theta=5, spec_down=1, spec_up=1, delta_theta=0),
               "b": dict(steepness=30, theta=5, spec_down=1, spec_up=2, delta_theta=0),
               # -0.5/+1.5 as the original project's results file (PrivVar7.m); the caption says +0.5
               "c": dict(steepness=30, theta=5, spec_down=0.5, spec_up=1.5, delta_theta=0.01),
               # theta = 10 as the original project's run (PrivVar8); the caption says 5
               "d": dict(steepness=30, theta=10, spec_down=1, spec_up=1, delta_theta=0.01)},
    "fig9_10": {"a": dict(alpha=1, steepness=INF, comm_range=0.4, beta=0.1, delta_theta=0.01),
                "b": dict(alpha=1, steepness=INF, comm_range=0.4, beta=0.2, delta_theta=0.01),
                "c": dict(alpha=1, steepness=INF, comm_range=0.4, beta=0.1, delta_theta=0),
                "d": dict(alpha=1, steepness=INF, comm_range=0.4, beta=0.2, delta_theta=0)},
}


@pytest.mark.parametrize("figure", list(FIGURE_FILES))
def test_figure_files_match_captions_and_presets(figure):
    s = sweep.load(SWEEPS / f"{FIGURE_FILES[figure]}.toml")
    names = presets.FIGURES[figure]
    assert s.name == FIGURE_FILES[figure] and s.runs == 40 and s.seed == 0
    assert s.labels == tuple(n[-1] for n in names) == tuple(CAPTIONS[figure])
    assert s.config == presets.get(names[0]).config   # the paper's config: 5 robots, 180 s
    assert s.claims, "each figure file carries the paper's claims"
    for i, name in enumerate(names):
        assert s.params[i] == presets.get(name).params, name
        for field, value in CAPTIONS[figure][s.labels[i]].items():
            assert float(getattr(s.params[i], field)) == pytest.approx(value), (name, field)
        # the caption text in the file states the same numbers
        for field, value in _caption_values(s.captions[i]).items():
            assert float(getattr(s.params[i], field)) == pytest.approx(value), (name, field)
        assert _caption_values(s.captions[i]), s.captions[i]


def _caption_values(caption: str) -> dict:
    """Values a caption such as "theta = 5, n = +inf" or "specialisation -1/+2, no
    adaptation" states."""
    num = r"([-+]?(?:inf|\d+(?:\.\d+)?))"
    out = {}
    for word, field in (("theta", "theta"), ("n", "steepness"), ("delta_theta", "delta_theta"),
                        ("beta", "beta")):
        m = re.search(rf"(?<![a-z_]){word} = {num}", caption)
        if m:
            out[field] = float(m.group(1))
    m = re.search(rf"specialisation -{num}/\+{num}", caption)
    if m:
        out["spec_down"], out["spec_up"] = float(m.group(1)), float(m.group(2))
    if "no adaptation" in caption:
        out["delta_theta"] = 0.0
    return out


def test_paper_file_holds_all_18_settings():
    s = sweep.load(SWEEPS / "paper.toml")
    assert s.n_settings == 18 and s.runs == 40 and s.config.horizon_s == 180
    assert s.config.n_steps == 2812
    assert s.labels == tuple(n[3:] for n in presets.NAMES)
    assert s.params == presets.batch()
    assert len(set(s.groups)) == 4
    for figure, file in FIGURE_FILES.items():  # same captions as the per-figure files
        f = sweep.load(SWEEPS / f"{file}.toml")
        idx = [s.labels.index(figure.split("_")[0][3:] + l) for l in f.labels]
        assert [s.captions[i] for i in idx] == list(f.captions)
