"""How full the neighbour grid's fixed-capacity tables get in real runs (issue 17): for
each grid of the layout, the occupancy of its window rows (`span` consecutive cells of a
grid row, the unit a capacity covers) at every step of whole runs, against the capacity
the layout gives them; and the robots within the radio's reach and within IR reach
(`neighbours.near_reach`) against the kept ones.

    python benchmarks/grid_headroom.py [--robots 500] [--runs 4] [--horizon 6.4]
                                       [--presets fig9a fig3a] [--camera-candidates K]
                                       [--near-candidates K] [--out FILE.json]

Constant density (as bench_scaling.py: arena 1.6 m * sqrt(n / 5), 2 n events,
camera_range 1 m), the default plan (the grid from 50 robots). Full trajectories by
`mjxswarm.rollout` (the poses at each step's start: the initial poses, then each step's
result; the events before each step's respawns); occupancies by the grid's own tables
(`neighbours.build`, `neighbours.row_counts`), step by step. Prints, per grid: capacity, the largest occupancy seen, the 99.9th percentile of
each step's largest, the mean occupancy of a window row, and the headroom (capacity /
largest seen). A capacity is what a run needs to stay exact (no overflow); these numbers
say how much of it real runs use, not that less would never overflow.
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

import mjxswarm as mx  # noqa: E402
from mjxswarm import execution, neighbours, presets  # noqa: E402


def sources(config: mx.Config, plan: mx.Plan, lay: neighbours.Layout):
    """A jitted function of the poses (T, R, 3), events (T, M, 2) and colours (T, M) at
    each step's start: (T, 3) int32, the step's overflow by source, as sim.step counts
    them: the tables (window rows beyond capacity, robots within the radio's reach beyond
    the kept ones), the camera (objects passing the cheap in-view test beyond
    camera_keep); and the most objects any robot's camera kept or would have kept (the
    respawn's slots: from the trajectory's `completed`)."""
    def one(pose, ev, colour):
        near = neighbours.find(config, lay, pose, ev)
        _, dropped = neighbours.camera_masks(config, lay, pose, ev, colour, near.cam_events,
                                             near.cam_robots)
        # keeping 1: dropped + 1 is how many objects pass the cheap test (where any do)
        _, beyond_one = neighbours.camera_masks(config, lay._replace(camera_keep=1), pose, ev,
                                                colour, near.cam_events, near.cam_robots)
        return jnp.stack([near.overflow, jnp.sum(dropped), jnp.max(beyond_one) + 1])

    def run(poses, events, colours):
        with execution.active(plan):
            return jax.vmap(one)(poses, events, colours)
    return jax.jit(run)


def row_occupancy(grid: neighbours.Grid, xy) -> np.ndarray:
    """(side * (side - span + 1),) the objects at xy (N, 2) in each window row of the grid,
    as the step's tables count them (`neighbours.build`, `neighbours.row_counts`)."""
    return np.asarray(_row_counts(grid, jnp.asarray(xy)))


@functools.partial(jax.jit, static_argnums=0)
def _row_counts(grid, xy):
    return neighbours.row_counts(grid, neighbours.build(grid, xy))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, default=500)
    ap.add_argument("--runs", type=int, default=4, help="runs per preset")
    ap.add_argument("--horizon", type=float, default=6.4, help="episode length (s)")
    ap.add_argument("--presets", nargs="+", default=["fig9a", "fig3a"])
    ap.add_argument("--camera-candidates", type=int, default=0,
                    help="Plan.camera_candidates (0: the plan's, 24 on CPUs, 16 elsewhere)")
    ap.add_argument("--near-candidates", type=int, default=None,
                    help="Plan.near_candidates (default: the plan's, 8 on CPUs)")
    ap.add_argument("--out", default=None, help="JSON file of the rows")
    a = ap.parse_args(argv)
    if a.robots < 5 or a.runs < 1 or a.horizon <= 0 or a.camera_candidates < 0 \
            or (a.near_candidates is not None and a.near_candidates < 0):
        ap.error(f"--robots must be >= 5 (got {a.robots}), --runs >= 1 (got {a.runs}), "
                 f"--horizon > 0 (got {a.horizon}), --camera-candidates >= 0 "
                 f"(got {a.camera_candidates}), --near-candidates >= 0 (got {a.near_candidates})")
    n = a.robots
    config = mx.Config(n_robots=n, n_events=2 * n, arena_size=1.6 * math.sqrt(n / 5),
                       camera_range=1.0, horizon_s=a.horizon)
    plan = mx.plan_for(config, 1).replace(neighbours="grid")
    if a.camera_candidates:
        plan = plan.replace(camera_candidates=a.camera_candidates)
    if a.near_candidates is not None:
        plan = plan.replace(near_candidates=a.near_candidates)
    lay = neighbours.layout(config, plan)
    grids = {"robots (IR, contacts, events; 2 x 2)": (lay.robots, "robots"),
             "radio (3 x 3)": (lay.radio, "robots")}
    if lay.camera_merged:   # Plan.camera_grid "merged" (the CPU plan's): one cell list
        grids["camera events and robots (3 x 3)"] = (lay.camera_events, "both")
    else:
        grids["camera events (3 x 3)"] = (lay.camera_events, "events")
        grids["camera robots (3 x 3)"] = (lay.camera_robots, "robots")
    largest = {k: [] for k in grids}          # each step's largest window row
    mean = {k: [] for k in grids}
    radio = []                                # each step's most robots within reach
    near = []                                 # ... within IR reach (Plan.near_candidates)
    overflow = []
    by_source = {"tables (window rows, radio, near)": 0, "camera (in view beyond camera_keep)": 0,
                 "respawn (finishing beyond respawn_keep)": 0}
    count = sources(config, plan, lay)
    in_view = []                              # each step's most objects passing the cheap test
    t0 = time.perf_counter()
    for name in a.presets:
        params = presets.get(name).params
        for run in range(a.runs):
            out = mx.rollout(config, params, mx.run_key(0, 0, run), plan=plan)
            overflow.append(out.metrics["neighbour_overflow"])
            poses = np.concatenate([np.asarray(out.initial.pose)[None],
                                    np.asarray(out.trajectory.pose)[:-1]])
            events = np.asarray(out.trajectory.events_xy)
            per_step = np.asarray(count(jnp.asarray(poses), jnp.asarray(events),
                                        out.trajectory.events_colour))
            by_source["tables (window rows, radio, near)"] += int(per_step[:, 0].sum())
            by_source["camera (in view beyond camera_keep)"] += int(per_step[:, 1].sum())
            in_view.extend(int(v) for v in per_step[:, 2])
            by_source["respawn (finishing beyond respawn_keep)"] += int(np.maximum(
                np.asarray(out.trajectory.completed) - lay.respawn_keep, 0).sum())
            for t in range(poses.shape[0]):
                objects = {"robots": poses[t, :, :2], "events": events[t],
                           "both": np.concatenate([events[t], poses[t, :, :2]])}
                for k, (grid, what) in grids.items():
                    occ = row_occupancy(grid, objects[what])
                    largest[k].append(int(occ.max()))
                    mean[k].append(float(occ.mean()))
                tree = cKDTree(poses[t, :, :2])
                within = tree.query_ball_point(poses[t, :, :2], lay.radio.reach, return_length=True)
                radio.append(int(within.max()) - 1)          # less the robot itself
                within = tree.query_ball_point(poses[t, :, :2], neighbours.near_reach(config)
                                               * (1 + 1e-4), return_length=True)
                near.append(int(within.max()) - 1)
            print(f"{name} run {run}: overflow {overflow[-1]:g} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    rows = []
    for k, (grid, _) in grids.items():
        seen = np.asarray(largest[k])
        rows.append(dict(table=k, capacity=grid.capacity, largest=int(seen.max()),
                         p999_of_step_largest=float(np.percentile(seen, 99.9)),
                         mean_row=float(np.mean(mean[k])),
                         headroom=grid.capacity / max(int(seen.max()), 1)))
    seen = np.asarray(radio)
    rows.append(dict(table="radio: robots within reach", capacity=lay.radio_keep,
                     largest=int(seen.max()), p999_of_step_largest=float(np.percentile(seen, 99.9)),
                     mean_row=float("nan"), headroom=lay.radio_keep / max(int(seen.max()), 1)))
    seen = np.asarray(near)
    kept = lay.near_keep or 2 * lay.robots.capacity          # 0: the whole 2 x 2 window
    rows.append(dict(table="near: robots within IR reach", capacity=kept,
                     largest=int(seen.max()), p999_of_step_largest=float(np.percentile(seen, 99.9)),
                     mean_row=float("nan"), headroom=kept / max(int(seen.max()), 1)))
    seen = np.asarray(in_view)
    rows.append(dict(table="camera: objects passing the cheap in-view test", capacity=lay.camera_keep,
                     largest=int(seen.max()), p999_of_step_largest=float(np.percentile(seen, 99.9)),
                     mean_row=float("nan"), headroom=lay.camera_keep / max(int(seen.max()), 1)))
    steps = len(radio)
    print(f"\n{n} robots, {a.runs} runs x {a.presets}, {steps} steps in all, "
          f"neighbour_overflow per run: {overflow}; by source (all runs): {by_source}\n")
    print("| table | capacity | largest seen | 99.9th pct of step's largest | mean per row | capacity / largest |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['table']} | {r['capacity']} | {r['largest']} | {r['p999_of_step_largest']:.1f} | "
              f"{r['mean_row']:.2f} | {r['headroom']:.2f} |")
    if a.out:
        meta = dict(robots=n, runs=a.runs, camera_candidates=lay.camera_keep,
                    near_candidates=lay.near_keep, presets=a.presets, horizon_s=a.horizon, steps=steps,
                    overflow=overflow, overflow_by_source=by_source, date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
        with open(a.out + ".tmp", "w") as fh:
            json.dump(dict(meta=meta, rows=rows), fh, indent=1)
        os.replace(a.out + ".tmp", a.out)


if __name__ == "__main__":
    main()
