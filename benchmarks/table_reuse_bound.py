"""How far the grid's speed at 500 robots could rise if its neighbour tables were built
once every K steps instead of every step (issue 17, item 3: Verlet-style reuse), timed in
turn in one process against the 5-robot reference at the same total robot count per call.

    python benchmarks/table_reuse_bound.py [--every 1 10 100] [--plan FIELD=VALUE,...]
           [--robots 500] [--total 1000] [--horizon 6.4] [--reps 3] [--out FILE.json]

Each variant runs the episode as blocks of K steps: `neighbours.find` from the state at a
block's start, and the block's K steps (`sim.step`, unchanged) all reading those tables.
**Timings only: for K > 1 the tables are stale** (robots have moved, events respawned),
so the results are not the model's (`outputs = first's`: no). A real reuse would build
them with a skin and refilter each step, doing more work than this, never less: these rows
are an upper bound on what any table reuse could give. K = 1 is the model's own program
run through the same blocks (its outputs equal the plan's, bit for bit). The episode's
steps must be a multiple of every K. --part robots holds only the robot grid's tables
(IR, radio, contacts, the events' robots) for a block and builds the camera's every step,
--part camera the other way round: how the saving splits between them. --plan replaces Plan fields in every grid row (with
capacities below what runs need, `benchmarks/capacity_bound.py`'s, the rows bound both
savings at once). The first grid row, `the plan`, is the plan's program as it is.

Each program's best of --reps calls, robot-steps/s and the ratio to the 5-robot program
(all pairs, exact camera), as `benchmarks/plan_ab.py` (whose machinery this uses) prints
them.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import jax  # noqa: E402

import plan_ab  # noqa: E402
from mjxswarm import execution, neighbours, sim  # noqa: E402
from bench_scaling import config_for  # noqa: E402


def _fresh_part(find, part: str, held):
    """The `find` a block's steps call: its tables `held` (part "all"), or held with the
    camera's (part "robots": the robot grid's held, the camera's built every step) or the
    robot grid's (part "camera") built again from the step's own state."""
    if part == "all":
        return lambda *a, **kw: held

    def fresh(*a, **kw):
        now = find(*a, **kw)
        if part == "robots":
            return held._replace(cam_events=now.cam_events, cam_robots=now.cam_robots,
                                 overflow=held.overflow + now.overflow)
        return now._replace(cam_events=held.cam_events, cam_robots=held.cam_robots)
    return fresh


@contextlib.contextmanager
def tables_every(k: int, part: str = "all"):
    """While tracing: sim.run_from as blocks of k steps sharing one `neighbours.find`
    (or only its robot grid's or its camera's tables: `part`)."""
    run_from, find = sim.run_from, neighbours.find

    def blocks(config, params, state, unroll=None, length=None):
        length = config.n_steps if length is None else length
        plan = execution.current()

        def block(state, _):
            near = find(config, neighbours.layout(config, plan), state.pose, state.events_xy)

            def body(s, _):
                return sim.step(config, params, s)[0], None
            neighbours.find = _fresh_part(find, part, near)   # the step reads this block's tables
            try:
                return jax.lax.scan(body, state, None, length=k)[0], None
            finally:
                neighbours.find = find
        return jax.lax.scan(block, state, None, length=length // k)[0]

    sim.run_from = blocks
    try:
        yield
    finally:
        sim.run_from, neighbours.find = run_from, find


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--every", type=int, nargs="+", default=[1, 10, 100],
                    help="steps per table build, one variant each")
    ap.add_argument("--plan", default="", help="Plan FIELD=VALUE,... replaced in every grid "
                    "variant (as plan_ab.py's variants; e.g. capacity_bound.py's small ones)")
    ap.add_argument("--part", choices=("all", "robots", "camera"), default="all",
                    help="which tables a block holds: all (default), the robot grid's (IR, "
                    "radio, contacts, events; the camera's built every step) or the camera's")
    plan_ab.arguments(ap, 3)
    ap.set_defaults(horizon=6.4)
    a = ap.parse_args(argv)
    plan_ab.check(ap, a)
    steps = config_for(a.robots, 1.0, a.horizon).n_steps
    bad = [k for k in a.every if k < 1 or steps % k]
    if bad:
        ap.error(f"--every {bad}: allowed divisors of the episode's {steps} steps (--horizon "
                 f"{a.horizon} s)")
    try:
        fields = plan_ab.parse(a.plan)
    except ValueError as e:
        ap.error(str(e))
    names = {k: f"tables every {k} step{'s' if k > 1 else ''}" + (" (bound)" if k > 1 else "")
             for k in a.every}
    variants = {"the plan": fields, **{name: fields for name in names.values()}}
    if a.part != "all":
        names = {k: v.replace("tables", f"{a.part} tables") for k, v in names.items()}
        variants = {"the plan": fields, **{name: fields for name in names.values()}}
    traced = {name: functools.partial(tables_every, k, a.part) for k, name in names.items()}
    plan_ab.run(ap, a, variants, traced, dict(every=a.every, plan_fields=fields, part=a.part))


if __name__ == "__main__":
    main()
