"""The search space: which `Params` fields move, and how a particle's coordinate u maps to
a parameter value x.

Scales (each dimension independently):

- "linear":  x = u, box [lower, upper].
- "log":     x = 10^u, box [log10 lower, log10 upper]; lower > 0. With upper = inf (only
             for fields that allow inf, i.e. steepness n) the box is
             [log10 lower, log10 inf_above + INF_BAND] and every u above log10 inf_above
             means x = inf: the top quarter-decade of the box is "deterministic".
- "inverse": u = 1/x, x = 1/u, box [1/upper, 1/lower] with 1/inf = 0, so upper = inf is
             reached at u = 0. Natural for n: the sigmoid's width in log-stimulus is ~1/n.

`Space.encode` / `decode` convert between (E, D) coordinates and value arrays; `params`
builds a batch of `Params` over a base setting.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..config import PARAM_NAMES, Params

SCALES = ("linear", "log", "inverse")
INF_BAND = 0.25   # decades above log10(inf_above) that decode to inf on the "log" scale


@dataclasses.dataclass(frozen=True)
class Dimension:
    """One searched field. lower/upper in the field's units (upper may be inf for n)."""
    name: str
    lower: float
    upper: float
    scale: str = "linear"
    inf_above: float | None = None   # "log" with upper = inf: values above it are inf

    def __post_init__(self) -> None:
        def bad(field, value, allowed):
            raise ValueError(f"{field}={value!r} is out of range for {self.name}: allowed {allowed}")
        if self.name not in PARAM_NAMES:
            raise ValueError(f"unknown Params field {self.name!r}: allowed {list(PARAM_NAMES)}")
        if self.scale not in SCALES:
            bad("scale", self.scale, f"one of {SCALES}")
        lo, hi = self.lower, self.upper
        if not math.isfinite(lo):
            bad("lower", lo, "a finite number")
        if not hi >= lo:
            bad("upper", hi, f">= lower={lo}")
        if self.scale == "linear" and not math.isfinite(hi):
            bad("upper", hi, "finite on the linear scale (use scale = \"log\" or \"inverse\" to reach inf)")
        if self.scale in ("log", "inverse") and not lo > 0:
            bad("lower", lo, f"> 0 on the {self.scale} scale")
        if self.scale == "log" and math.isinf(hi):
            if self.inf_above is None or not (math.isfinite(self.inf_above) and self.inf_above > lo):
                bad("inf_above", self.inf_above,
                    f"a finite number > lower={lo} (needed on the log scale with upper = inf)")
        elif self.inf_above is not None:
            bad("inf_above", self.inf_above, "only with scale = \"log\" and upper = inf")

    @property
    def box(self) -> tuple[float, float]:
        """(lower, upper) of the coordinate u."""
        if self.scale == "linear":
            return (self.lower, self.upper)
        if self.scale == "log":
            top = (math.log10(self.inf_above) + INF_BAND if math.isinf(self.upper)
                   else math.log10(self.upper))
            return (math.log10(self.lower), top)
        return (0.0 if math.isinf(self.upper) else 1.0 / self.upper, 1.0 / self.lower)

    def decode(self, u) -> np.ndarray:
        """Values (float64) of coordinates u (any shape)."""
        u = np.asarray(u, np.float64)
        if self.scale == "linear":
            x = u
        elif self.scale == "log":
            x = np.power(10.0, u)
            if math.isinf(self.upper):
                x = np.where(u > math.log10(self.inf_above), np.inf, x)
        else:
            with np.errstate(divide="ignore"):
                x = np.where(u > 0, 1.0 / np.where(u > 0, u, 1.0), np.inf)
        # the box was rounded to float32: keep decoded values inside the declared bounds
        return np.clip(x, self.lower, self.upper)

    def encode(self, x) -> np.ndarray:
        """Coordinates of values x, clipped into the box."""
        x = np.clip(np.asarray(x, np.float64), self.lower, self.upper)
        lo, hi = self.box
        if self.scale == "linear":
            u = x
        elif self.scale == "log":
            with np.errstate(divide="ignore"):
                u = np.where(np.isinf(x), hi, np.log10(np.maximum(x, 1e-300)))
        else:
            u = np.where(np.isinf(x), 0.0, 1.0 / x)
        return np.clip(u, lo, hi)

    def describe(self) -> dict:
        out = {"lower": self.lower, "upper": self.upper, "scale": self.scale}
        if self.inf_above is not None:
            out["inf_above"] = self.inf_above
        return out


@dataclasses.dataclass(frozen=True)
class Space:
    """The searched dimensions over a base setting (one unbatched Params)."""
    dims: tuple[Dimension, ...]
    base: Params

    def __post_init__(self) -> None:
        if not self.dims:
            raise ValueError("search space is empty: at least one field must move")
        names = [d.name for d in self.dims]
        if len(set(names)) != len(names):
            raise ValueError(f"search fields {names} repeat a field")
        if self.base.batch_size is not None:
            raise ValueError("the base setting must be one unbatched Params")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dims)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (D,), upper (D,)) of the coordinates."""
        boxes = np.array([d.box for d in self.dims], np.float64)
        return boxes[:, 0], boxes[:, 1]

    def decode(self, u) -> np.ndarray:
        """(E, D) coordinates -> (E, D) values."""
        u = np.atleast_2d(np.asarray(u, np.float64))
        return np.stack([d.decode(u[:, i]) for i, d in enumerate(self.dims)], axis=1)

    def encode(self, values) -> np.ndarray:
        """(E, D) values -> (E, D) coordinates."""
        v = np.atleast_2d(np.asarray(values, np.float64))
        return np.stack([d.encode(v[:, i]) for i, d in enumerate(self.dims)], axis=1)

    def base_values(self) -> np.ndarray:
        """(D,) values of the searched fields in the base setting."""
        return np.array([float(getattr(self.base, n)) for n in self.names])

    def params(self, values) -> Params:
        """A batch (E,) of Params: the base setting with the searched fields set to the
        rows of values (E, D)."""
        v = np.atleast_2d(np.asarray(values, np.float64))
        fields = {k: np.full(v.shape[0], a, np.float64) for k, a in self.base.to_dict().items()}
        for i, n in enumerate(self.names):
            fields[n] = v[:, i]
        return Params(**fields)
