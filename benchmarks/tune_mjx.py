"""Measure the MJX backend's tuning choices, physics only, all variants in one run.

Each variant advances B arenas (5 robots steering at full speed towards the arena
centre, with random noise on the wheels: a crowd that keeps pushing, the worst case for
contacts) for T control steps with `physics.mjx.step`, vmapped over
arenas and scanned over steps, and reports arena-steps/s (control steps, substeps
included), compile time, and the worst robot overlap / wall penetration it produced.

    python benchmarks/tune_mjx.py [--batch 256] [--steps 50] [--variants all]
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp

from mjxswarm import Config, reset, Params
from mjxswarm.physics import mjx as P

BASE = P.TUNING
VARIANTS = {
    "default": {},
    "iterations=2": dict(iterations=2),
    "iterations=4": dict(iterations=4),
    "ls_iterations=4": dict(ls_iterations=4),
    "ls_iterations=8": dict(ls_iterations=8),
    "warmstart off": dict(warmstart=False),
    "cylinder collision": dict(collision="cylinder"),
    "events in physics": dict(events=True),
    "unroll=substeps": dict(unroll=8),
    "implicitfast": dict(integrator="implicitfast"),
    "eulerdamp on": dict(eulerdamp=True),
}
SUBSTEP_VARIANTS = {"substeps=4": 4, "substeps=16": 16}


def build(config: Config, tuning: P.Tuning, batch: int, steps: int, seed: int = 0):
    """Compile one variant; returns (call, compile seconds)."""
    keys = jax.random.split(jax.random.PRNGKey(seed), batch)
    pose = jax.vmap(lambda k: reset(config.replace(backend="planar"), Params(), k).pose)(keys)
    noise = jax.random.uniform(jax.random.PRNGKey(seed + 1), (steps, batch, config.n_robots, 2),
                               minval=-300.0, maxval=300.0)

    def episode(pose0, w):                       # one arena: (R, 3), (T, R, 2)
        def body(carry, wk):
            ph, p = carry
            err = jnp.arctan2(-p[:, 1], -p[:, 0]) - p[:, 2]
            err = (err + jnp.pi) % (2 * jnp.pi) - jnp.pi
            turn = jnp.clip(400.0 * err, -400.0, 400.0)
            wk = jnp.clip(jnp.stack([600.0 - turn, 600.0 + turn], -1) + wk, -1000.0, 1000.0)
            ph, p = P.step(config, ph, wk, tuning)
            xy = p[:, :2]
            d = jnp.sqrt(jnp.sum((xy[:, None] - xy[None]) ** 2, -1)) + jnp.eye(config.n_robots)
            overlap = jnp.max(2 * config.robot_radius - d)
            beyond = jnp.max(jnp.abs(xy)) - (config.arena_size / 2 - config.robot_radius)
            return (ph, p), (overlap, beyond)
        _, (ov, be) = jax.lax.scan(body, (P.init(config, pose0, tuning), pose0), w)
        return jnp.max(ov), jnp.max(be)

    fn = jax.jit(jax.vmap(episode, in_axes=(0, 1)))  # noise (T, B, R, 2): arenas on axis 1
    t0 = time.perf_counter()
    compiled = fn.lower(pose, noise).compile()
    compile_s = time.perf_counter() - t0
    return (lambda: jax.block_until_ready(compiled(pose, noise))), compile_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=3, help="timed calls per variant, best kept")
    ap.add_argument("--variants", default="all", help="comma-separated names, or all")
    a = ap.parse_args()
    config = Config(backend="mjx")
    names = list(VARIANTS) + list(SUBSTEP_VARIANTS) if a.variants == "all" else a.variants.split(",")
    print(f"device {jax.devices()[0].device_kind}, batch {a.batch}, {a.steps} control steps, "
          f"best of {a.repeats} (variants timed round-robin, so load on a shared machine "
          "hits them alike)", flush=True)
    calls, info = {}, {}
    for name in names:
        cfg, tun = config, BASE
        if name in SUBSTEP_VARIANTS:
            cfg = config.replace(mjx_substeps=SUBSTEP_VARIANTS[name])
        else:
            tun = dataclasses.replace(BASE, **VARIANTS[name])
        calls[name], comp = build(cfg, tun, a.batch, a.steps)
        ov, be = calls[name]()                       # warm-up, and the contact figures
        info[name] = (comp, float(jnp.max(ov)), float(jnp.max(be)))
    best = {n: float("inf") for n in names}
    for _ in range(a.repeats):
        for name in names:
            t0 = time.perf_counter()
            calls[name]()
            best[name] = min(best[name], time.perf_counter() - t0)
    print(f"{'variant':20s} {'arena-steps/s':>14s} {'vs default':>10s} {'compile s':>10s} "
          f"{'overlap mm':>11s} {'wall mm':>8s}")
    ref = best.get("default")
    for name in names:
        rate = a.batch * a.steps / best[name]
        rel = f"{ref / best[name]:.2f}x" if ref else ""
        comp, ov, be = info[name]
        print(f"{name:20s} {rate:14.0f} {rel:>10s} {comp:10.1f} {ov * 1e3:11.2f} {be * 1e3:8.2f}")


if __name__ == "__main__":
    main()
