"""The 18 settings of the paper's figures 3-10 (pairs 3/4, 5/6, 7/8, 9/10 share settings).

Each preset is a `Preset(name, caption, params, config)`; `PRESETS[name]`, `get(name)`
and module attributes (`presets.fig3a`) reach them. All run on the default `Config`.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from .config import Config, Params

INF = math.inf


class Preset(NamedTuple):
    name: str
    caption: str
    params: Params
    config: Config


_FIG3 = ("Private, fixed thresholds (figs. 3/4): threshold theta and steepness n. "
         "({l}) theta = {theta}, n = {n}")
_FIG5 = ("Private, adaptive thresholds (figs. 5/6), steepness n = 30: ({l}) theta = {theta}, "
         "delta_theta = {dt}")
_FIG7 = ("Private, adaptive thresholds with specialisation (figs. 7/8), n = 30, initial "
         "theta = 5: ({l}) specialisation rate -{a}/+{b} and {adapt}")
# Figs. 9/10 ran on the controller that waits 19 search steps before a choice (STEPS_SEARCH;
# absent from the code of figs. 3-8).
_FIG9 = ("Public, adaptive thresholds (figs. 9/10), alpha = 1, n = inf, communication range "
         "40 cm: ({l}) beta = {beta} and {adapt}")

_TABLE = {
    "fig3a": (dict(theta=5, steepness=INF), _FIG3.format(l="a", theta=5, n="+inf")),
    "fig3b": (dict(theta=8, steepness=INF), _FIG3.format(l="b", theta=8, n="+inf")),
    "fig3c": (dict(theta=5, steepness=10), _FIG3.format(l="c", theta=5, n=10)),
    "fig3d": (dict(theta=8, steepness=10), _FIG3.format(l="d", theta=8, n=10)),
    "fig3e": (dict(theta=5, steepness=30), _FIG3.format(l="e", theta=5, n=30)),
    "fig3f": (dict(theta=8, steepness=30), _FIG3.format(l="f", theta=8, n=30)),
    # The caption lists only delta_theta; the text says "different thresholds": (a, b) use
    # theta = 5 and (c, d) theta = 10, as the original project's runs did (PrivVar3/4,
    # DESIGN.md §2b; figure 3's theta = 8 was our first reading).
    "fig5a": (dict(theta=5, steepness=30, delta_theta=0.1), _FIG5.format(l="a", theta=5, dt=0.1)),
    "fig5b": (dict(theta=5, steepness=30, delta_theta=0.01), _FIG5.format(l="b", theta=5, dt=0.01)),
    "fig5c": (dict(theta=10, steepness=30, delta_theta=0.1), _FIG5.format(l="c", theta=10, dt=0.1)),
    "fig5d": (dict(theta=10, steepness=30, delta_theta=0.01), _FIG5.format(l="d", theta=10, dt=0.01)),
    "fig7a": (dict(theta=5, steepness=30, spec_down=1, spec_up=1),
              _FIG7.format(l="a", a=1, b=1, adapt="no adaptation")),
    "fig7b": (dict(theta=5, steepness=30, spec_down=1, spec_up=2),
              _FIG7.format(l="b", a=1, b=2, adapt="no adaptation")),
    # Specialisation with adaptation: no +1 when a task ends in the original's code (only its
    # colour-blind mode has it), so theta_up = 0. The rate of (c): -0.5/+1.5 in the header of
    # the original's results file (PrivVar7.m), -0.5/+0.5 in the caption and Histograms.xlsx;
    # the calibration against the original's runs chose the header's (docs/fidelity.md).
    "fig7c": (dict(theta=5, steepness=30, spec_down=0.5, spec_up=1.5, delta_theta=0.01, theta_up=0),
              _FIG7.format(l="c", a=0.5, b=1.5, adapt="adaptation delta_theta = 0.01")),
    # theta = 10 in the original project's run of (d) (PrivVar8), though the caption says 5
    "fig7d": (dict(theta=10, steepness=30, spec_down=1, spec_up=1, delta_theta=0.01, theta_up=0),
              _FIG7.format(l="d", a=1, b=1, adapt="adaptation delta_theta = 0.01 (theta = 10)")),
    "fig9a": (dict(theta=5, steepness=INF, alpha=1, beta=0.1, delta_theta=0.01, search_delay=19),
              _FIG9.format(l="a", beta=0.1, adapt="adaptation delta_theta = 0.01")),
    "fig9b": (dict(theta=5, steepness=INF, alpha=1, beta=0.2, delta_theta=0.01, search_delay=19),
              _FIG9.format(l="b", beta=0.2, adapt="adaptation delta_theta = 0.01")),
    "fig9c": (dict(theta=5, steepness=INF, alpha=1, beta=0.1, search_delay=19),
              _FIG9.format(l="c", beta=0.1, adapt="no adaptation")),
    "fig9d": (dict(theta=5, steepness=INF, alpha=1, beta=0.2, search_delay=19),
              _FIG9.format(l="d", beta=0.2, adapt="no adaptation")),
}

PRESETS: dict[str, Preset] = {
    name: Preset(name, caption, Params(comm_range=0.4, **values), Config())
    for name, (values, caption) in _TABLE.items()
}
NAMES = tuple(PRESETS)
FIGURES = {
    "fig3_4": tuple(n for n in NAMES if n.startswith("fig3")),
    "fig5_6": tuple(n for n in NAMES if n.startswith("fig5")),
    "fig7_8": tuple(n for n in NAMES if n.startswith("fig7")),
    "fig9_10": tuple(n for n in NAMES if n.startswith("fig9")),
}


def get(name: str) -> Preset:
    """The preset called `name` (e.g. "fig5b")."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}: allowed {', '.join(NAMES)}") from None


def batch(names: Sequence[str] = NAMES) -> Params:
    """The named presets stacked as one batch of settings (S,)."""
    return Params.stack([get(n).params for n in names])


globals().update({name: p for name, p in PRESETS.items()})
