"""The paper's strategies against swarm size at constant density (issue 17, item 4).

    python benchmarks/scaling_strategies.py [--sizes 5 20 50] [--runs 8] [--horizon 60]
        [--range 1.0] [--out benchmarks/data/scaling_strategies.json]

n robots, 2 n events, arena side 1.6 m * sqrt(n / 5), Config.camera_range = RANGE for
every size (the same model at every size; the neighbour grid where plan_for picks it).
For private fixed (fig3a), private adaptive (fig5a) and public (fig9a), per run:
N/T per robot (tasks/min/robot), 1 - d/N, and the share of duplicated effort: of the
robot-steps in S2, the share whose target event (the nearest event of the chosen colour
inside the camera's field of view and range: what the robot steers to) is also the target
of another robot in S2 at that step. Prints mean ± std over runs with n, and a Mann-Whitney
test of public vs private fixed per size.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

import mjxswarm as mx  # noqa: E402
from mjxswarm import presets  # noqa: E402

STRATEGIES = {"private fixed": "fig3a", "private adaptive": "fig5a", "public": "fig9a"}


def duplicated_share(config: mx.Config, traj) -> np.ndarray:
    """(B,) share of S2 robot-steps whose target event another S2 robot targets too."""
    b = np.asarray(traj.fsm).shape[0]
    return np.concatenate([_dup(config, *(np.asarray(a)[i:i + 1] for a in (
        traj.pose, traj.fsm, traj.chosen, traj.events_xy, traj.events_colour)))
        for i in range(b)])


def _dup(config, pose, fsm, chosen, ev, col):
    """One run: pose (1, T, R, 3) after each step, fsm and chosen (1, T, R) of the state
    that drove the step, events (1, T, M, 2) and colours before the step's respawns."""
    # the pose the step started from: the previous step's pose (the first step: its own)
    start = np.concatenate([pose[:, :1], pose[:, :-1]], axis=1)
    hx = start[..., 0] + config.camera_offset * np.cos(start[..., 2])
    hy = start[..., 1] + config.camera_offset * np.sin(start[..., 2])
    dx = ev[:, :, None, :, 0] - hx[..., None]
    dy = ev[:, :, None, :, 1] - hy[..., None]                                    # (B,T,R,M)
    dist = np.hypot(dx, dy)
    bearing = np.arctan2(dy, dx) - start[..., 2][..., None]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    half = config.camera_fov / 2 + np.arcsin(np.minimum(config.event_radius / np.maximum(dist, 1e-9), 1))
    ok = (np.abs(bearing) <= half) & (col[:, :, None, :] == chosen[..., None]) \
        & (dist - config.event_radius <= config.camera_range)
    target = np.where(ok.any(-1), np.argmin(np.where(ok, dist, np.inf), axis=-1), -1)
    going = (fsm == 1) & (target >= 0)                                            # (B,T,R)
    tgt = np.where(going, target, -1)
    same = (tgt[..., :, None] == tgt[..., None, :]) & going[..., :, None] & going[..., None, :]
    same &= ~np.eye(tgt.shape[-1], dtype=bool)
    dup = same.any(-1) & going
    return dup.sum((1, 2)) / np.maximum(going.sum((1, 2)), 1)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[5, 20, 50])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--horizon", type=float, default=60.0)
    ap.add_argument("--range", type=float, default=1.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    rows = []
    for n in a.sizes:
        config = mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5),
                           camera_range=a.range, horizon_s=a.horizon)
        names = list(STRATEGIES.values())
        params = mx.Params.stack([presets.get(p).params for p in names for _ in range(a.runs)])
        keys = jnp.stack([mx.run_key(0, s, r) for s in range(len(names)) for r in range(a.runs)])
        plan = mx.plan_for(config, len(keys))
        ro = mx.rollouts(config, params, keys, plan=plan)
        dup = duplicated_share(config, ro.trajectory)
        m = {k: np.asarray(v) for k, v in ro.metrics.items()}
        over = np.asarray(ro.final.overflow) if ro.final.overflow is not None else np.zeros(len(keys))
        for i, (label, name) in enumerate(STRATEGIES.items()):
            sl = slice(i * a.runs, (i + 1) * a.runs)
            rows.append(dict(robots=n, strategy=label, preset=name, runs=a.runs,
                             plan=plan.neighbours,
                             tasks_per_min_per_robot=(m["tasks_per_min"][sl] / n).tolist(),
                             one_minus_d_per_n=m["one_minus_d_per_n"][sl].tolist(),
                             duplicated=dup[sl].tolist(), overflow=over[sl].tolist()))
        print(f"{n} robots done ({plan.neighbours})", flush=True)
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(dict(horizon_s=a.horizon, camera_range=a.range, rows=rows), fh, indent=1)
        os.replace(tmp, a.out)
    print(f"\n{a.runs} runs of {a.horizon:g} s per cell, seed 0, camera_range {a.range} m\n")
    print("| robots | strategy | N/T per robot (tasks/min) | 1 − d/N | duplicated effort | overflow |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        def ms(v):
            return f"{np.mean(v):.3f} ± {np.std(v, ddof=1):.3f}"
        print(f"| {r['robots']} | {r['strategy']} | {ms(r['tasks_per_min_per_robot'])} | "
              f"{ms(r['one_minus_d_per_n'])} | {ms(r['duplicated'])} | {np.sum(r['overflow']):g} |")
    print()
    for n in a.sizes:
        by = {r["strategy"]: r for r in rows if r["robots"] == n}
        for metric in ("tasks_per_min_per_robot", "duplicated"):
            x, y = by["public"][metric], by["private fixed"][metric]
            p = stats.mannwhitneyu(x, y).pvalue
            print(f"{n} robots, {metric}: public - private fixed = {np.mean(x) - np.mean(y):+.3f} "
                  f"(Mann-Whitney p = {p:.3g}, n = {len(x)} + {len(y)})")


if __name__ == "__main__":
    main()
