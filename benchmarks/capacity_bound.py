"""How far the grid's speed at 500 robots could rise if its tables held no padding (issue 17,
item 3): the same program with ever smaller capacities, timed alternately in one process
against the 5-robot reference at the same total robot count per call.

    python benchmarks/bench_scaling.py ...          # the real figures
    python benchmarks/capacity_bound.py [--robots 500] [--total 1000] [--horizon 1.28]
                                        [--reps 5] [--out FILE.json]

The grid reads fixed-capacity windows sized for the fullest window of any robot in any
step (robots gather at events; `benchmarks/grid_headroom.py`), so most slots hold nothing
(at 500 robots a robot's 2 x 2 cells hold 2.6 robots on average in 22 slots). A layout
without that padding (one pool of candidate pairs per arena, say) cannot do less work than
this program with capacities far below what real runs need: **the rows marked `bound`
overflow (their `overflow` column: entries dropped per run) and their results are not the
model's**; they are timings only, an upper bound on what removing the padding alone could
give. Variants (`Plan` fields; cell_capacity is per cell, a window row holds span x it):

- default: the plan's capacities (exact: overflow 0 in these runs);
- cap2: cell_capacity 2 (window rows of 4 and 6 slots), 16 camera candidates (the CPU
  plan's default until git bd98f11, when the rows in docs/performance.md were measured);
- cap2 small keeps: also camera, radio and near candidates 8, 8, 4;
- cap1 tiny keeps: cell_capacity 1 and keeps 4, 4, 2.

Each program's best of --reps calls, the programs timed in turn (so load changes hit all
alike); robot-steps/s and the ratio to the 5-robot program (all pairs, exact camera), as
`benchmarks/plan_ab.py` (whose machinery this uses) prints them.
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plan_ab import arguments, run  # noqa: E402

VARIANTS = {
    "default": {},
    "cap2 (bound)": dict(cell_capacity=2, camera_candidates=16),
    "cap2 small keeps (bound)": dict(cell_capacity=2, camera_candidates=8, radio_candidates=8,
                                     near_candidates=4),
    "cap1 tiny keeps (bound)": dict(cell_capacity=1, camera_candidates=4, radio_candidates=4,
                                    near_candidates=2),
}

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    arguments(ap, 5)
    run(ap, ap.parse_args(), VARIANTS)
