"""Full backend agreement (issue 4): fig3a, fig5b, fig9a, 40 runs of 180 s, planar vs MJX.

Prints, per setting and metric, both means, their difference, the combined standard
error and z = diff / combined SE; exits non-zero if any |z| >= 2.

    python benchmarks/mjx_agreement.py [--runs 40] [--seconds 180] [--seed 0] [--csv out.csv]
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "disable")  # physics only: no OpenGL needed (or wanted)

import argparse  # noqa: E402
import sys
import time

import jax

from mjxswarm import Config
from mjxswarm.compare import agreement


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--seconds", type=float, default=180.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", default=None)
    a = ap.parse_args()
    t0 = time.perf_counter()
    table = agreement(Config(horizon_s=a.seconds), runs=a.runs, seed=a.seed)
    dev = jax.devices()[0]
    print(f"# {a.runs} runs x {a.seconds:g} s, seed {a.seed}, {dev.platform} {dev.device_kind}, "
          f"{time.perf_counter() - t0:.0f} s")
    print(table.to_string(index=False, float_format=lambda x: f"{x:.4f}"))
    if a.csv:
        table.to_csv(a.csv, index=False)
    return int((table.z.abs() >= 2).any())


if __name__ == "__main__":
    sys.exit(main())
