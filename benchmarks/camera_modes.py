"""How far the cheap `camera="interval"` stimuli differ from the occluding camera's, in
random scenes and in the experiment's runs, and what that does to the paper's metrics
(the tables of docs/model.md, section 2). Usage: python benchmarks/camera_modes.py"""
import jax
import jax.numpy as jnp
import numpy as np

import mjxswarm as mx
from mjxswarm import presets, sensing

CFG = mx.Config()


@jax.jit
def both(poses, events_xy, events_colour):
    """(occlusion, interval) stimuli (size, centre) of every robot, (R, C) each."""
    occl = sensing.all_stimuli(CFG, poses, events_xy, events_colour)
    intv = sensing.all_stimuli(CFG.replace(camera="interval"), poses, events_xy, events_colour)
    return occl, intv


def compare(label, poses, events_xy, events_colour):
    (so, co), (si, ci) = jax.vmap(both)(poses, events_xy, events_colour)       # (N, R, C)
    so, co, si, ci = (np.asarray(a).reshape(-1, CFG.n_colours) for a in (so, co, si, ci))
    diff = (so != si) | (co != ci)
    big = (np.abs(so - si) > 1) | (np.abs(co - ci) > 1)
    either = (so > 0) | (si > 0)
    print(f"| {label} | {len(so):,} | {diff.any(1).mean():.1%} | {big.any(1).mean():.1%} | "
          f"{np.abs(so - si).mean():.2f} px | {np.abs(so - si)[either].mean():.2f} px |")
    return so, si


def main():
    print(f"device: {jax.devices()[0].platform}; jax {jax.__version__}")
    print("| scenes | robot views | views with any colour different | ... by more than 1 px "
          "| mean abs. difference, all colours | ... where either camera sees the colour |")
    print("|---|---|---|---|---|---|")
    keys = jax.vmap(lambda r: mx.run_key(1, 0, r))(jnp.arange(4000, dtype=jnp.uint32))
    start = jax.vmap(lambda k: mx.reset(CFG, presets.get("fig3a").params, k))(keys)
    compare("4000 random starts (5 robots on the reset grid, 10 uniform events)",
            start.pose, start.events_xy, start.events_colour)
    extra = {}
    for name in ("fig3a", "fig9a"):
        params = presets.get(name).params
        poses, xy, colour = [], [], []
        for run in range(5):
            ro = mx.rollout(CFG, params, mx.run_key(0, 0, run))
            # the scene each step sensed: poses before the step, events before respawns
            poses.append(jnp.concatenate([ro.initial.pose[None], ro.trajectory.pose[:-1]]))
            xy.append(ro.trajectory.events_xy)
            colour.append(ro.trajectory.events_colour)
        so, si = compare(f"{name}, 5 runs of 180 s", jnp.concatenate(poses), jnp.concatenate(xy),
                         jnp.concatenate(colour))
        extra[name] = ((si > 0) & (so == 0)).mean(), ((so > 0) & (si == 0)).mean(), so.mean(), si.mean()
    for name, (only_i, only_o, mo, mi) in extra.items():
        print(f"{name}: (view, colour) pairs seen by interval only {only_i:.1%}, by occlusion only "
              f"{only_o:.1e}; mean stimulus {mo:.2f} px (occlusion) vs {mi:.2f} px (interval)")
    print("\n| setting | camera | N/T (tasks/min) | 1 - d/N | N | d (m) |\n|---|---|---|---|---|---|")
    for name in ("fig3a", "fig9a"):
        for camera in ("occlusion", "interval"):
            df = mx.simulate(CFG.replace(camera=camera), presets.get(name).params, runs=40, seed=0)
            cell = lambda c, f: f"{df[c].mean():{f}} ± {df[c].std():{f}}"  # noqa: E731
            print(f"| {name} | {camera} | {cell('tasks_per_min', '.2f')} | {cell('one_minus_d_per_n', '.3f')} "
                  f"| {cell('tasks', '.1f')} | {cell('distance_m', '.2f')} |")


if __name__ == "__main__":
    main()
