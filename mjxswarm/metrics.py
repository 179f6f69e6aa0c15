"""Per-run metrics from a final state (the paper's N/T and 1 - d/N, and more)."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .config import Config
from .numerics import int_sum, pairwise_sum
from .state import SimState

METRICS = ("tasks", "tasks_per_min", "distance_m", "distance_per_task", "one_minus_d_per_n",
           "frac_s1", "frac_s2", "frac_s3", "specialisation", "workload_gini")
COLOURS = ("red", "green", "blue")
# Metric of runs on the neighbour grid only (Plan.neighbours = "grid"): table entries
# dropped over the run, 0 for a run that equals the all-pairs one (neighbours.py).
OVERFLOW = "neighbour_overflow"
# The paper's two metrics (both maximised): what tables, figures and comparisons show by
# default. One list, used everywhere.
PAPER_METRICS = ("tasks_per_min", "one_minus_d_per_n")


# The per-robot counts as arrays, as the traced programs return them (`run_metrics`,
# `evaluate_fn`): tasks credited to each robot (..., R) and of those each colour's
# (..., R, C). `columns` expands them into the table columns robot_tasks_<i> and
# robot_tasks_<i>_<colour> (one column per robot would make the program, and its compile
# time, grow with the robot count).
PER_ROBOT = "robot_tasks"
PER_ROBOT_COLOUR = "robot_tasks_by_colour"
ARRAYS = (PER_ROBOT, PER_ROBOT_COLOUR)


def metric_names(config: Config) -> tuple[str, ...]:
    """Column names of `simulate`'s metrics: METRICS, robot_tasks_<i> (tasks credited to
    robot i) and robot_tasks_<i>_<colour> (of those, the ones of each colour)."""
    per_robot = tuple(f"robot_tasks_{i}" for i in range(config.n_robots))
    per_colour = tuple(f"robot_tasks_{i}_{COLOURS[c]}" for i in range(config.n_robots)
                       for c in range(config.n_colours))
    return METRICS + per_robot + per_colour


def columns(config: Config, out: dict) -> dict:
    """The table columns of `run_metrics` / `evaluate_fn` output `out`: every name of
    `metric_names(config)` (the per-robot ones sliced from the arrays PER_ROBOT and
    PER_ROBOT_COLOUR), then neighbour_overflow where `out` has it, each with `out`'s
    leading axes. Works on numpy arrays (the host side of `evaluate` and `simulate`) and
    on JAX arrays (inside a user's jit: one slice per column)."""
    table = {k: out[k] for k in METRICS}
    per_robot, per_colour = out[PER_ROBOT], out[PER_ROBOT_COLOUR]
    for i in range(config.n_robots):
        table[f"robot_tasks_{i}"] = per_robot[..., i]
    for i in range(config.n_robots):
        for c in range(config.n_colours):
            table[f"robot_tasks_{i}_{COLOURS[c]}"] = per_colour[..., i, c]
    if OVERFLOW in out:
        table[OVERFLOW] = out[OVERFLOW]
    return table


def specialisation_index(counts: jax.Array) -> jax.Array:
    """Division-of-labour index of Gorelick, Bertram, Killeen & Fewell (2004):
    I(robot; colour) / H(colour) over a run's processed events.

    counts (..., R, C) events of colour c credited to robot r. 0 when every robot does
    the colours in the same proportions (no specialisation), 1 when each colour is done by
    one robot only; 0 for runs with fewer than one event or one colour. It is positively
    biased for few events (a robot with 2 events has done at most 2 colours), so compare
    settings with similar N. Float sums in a fixed order (batch-invariant).
    """
    n = counts.astype(jnp.float32)
    total = jnp.maximum(pairwise_sum(pairwise_sum(n, axis=-1), axis=-1), 1.0)     # (...)
    p = n / total[..., None, None]
    p_robot = pairwise_sum(p, axis=-1)                                           # (..., R)
    p_colour = pairwise_sum(p, axis=-2)                                          # (..., C)
    expected = p_robot[..., :, None] * p_colour[..., None, :]
    safe = jnp.where(p > 0, p, 1.0)
    mutual = pairwise_sum(pairwise_sum(
        jnp.where(p > 0, p * jnp.log(safe / jnp.where(p > 0, expected, 1.0)), 0.0),
        axis=-1), axis=-1)
    safe_c = jnp.where(p_colour > 0, p_colour, 1.0)
    entropy = -pairwise_sum(jnp.where(p_colour > 0, p_colour * jnp.log(safe_c), 0.0), axis=-1)
    return jnp.where(entropy > 1e-6, jnp.clip(mutual / jnp.maximum(entropy, 1e-6), 0.0, 1.0),
                     0.0)


def workload_gini(tasks: jax.Array) -> jax.Array:
    """Gini coefficient of the tasks per robot, tasks (..., R) integers: 0 when every
    robot processed as many events, (R-1)/R when one robot processed them all; 0 for a
    run with no events. Exact integer sums, then one division."""
    r = tasks.shape[-1]
    diff = int_sum(int_sum(jnp.abs(tasks[..., :, None] - tasks[..., None, :]), axis=-1),
                   axis=-1)
    total = int_sum(tasks, axis=-1)
    return diff.astype(jnp.float32) / (2.0 * r * jnp.maximum(total, 1).astype(jnp.float32))


def run_metrics(config: Config, state: SimState) -> dict:
    """Metrics of one run (or a batch, leading axes kept) from its final SimState.

    N = 0 counts as N = 1 in d/N (DESIGN.md), so a run that processes nothing scores
    1 - d rather than dividing by zero. Returns METRICS (each with the state's leading
    axes), neighbour_overflow on the grid path, and the per-robot counts as two arrays,
    PER_ROBOT (..., R) and PER_ROBOT_COLOUR (..., R, C): `columns` expands them into
    the table's robot_tasks_<i> and robot_tasks_<i>_<colour>.
    """
    n = state.completed
    # N / T as N times (60 / dt) / t, with 60 / dt a host constant: one division. XLA turns a
    # division by a constant into a product with its reciprocal (other bits), and the
    # whole-episode program knows t where a segmented one does not; a constant divided by
    # t is the same correctly rounded quotient either way.
    per_minute = np.float32(60.0 / config.dt) / state.t.astype(jnp.float32)
    distance = pairwise_sum(state.distance, axis=-1)   # same bits for any batch
    d_per_n = distance / jnp.maximum(n, 1)
    steps = jnp.sum(state.state_steps, axis=-2)                      # (..., 3)
    frac = steps / jnp.maximum(jnp.sum(steps, axis=-1, keepdims=True), 1)
    per_robot = int_sum(state.tasks, axis=-1)                        # (..., R)
    out = {
        "tasks": n,
        "tasks_per_min": n.astype(jnp.float32) * per_minute,
        "distance_m": distance,
        "distance_per_task": d_per_n,
        "one_minus_d_per_n": 1.0 - d_per_n,
        "frac_s1": frac[..., 0],
        "frac_s2": frac[..., 1],
        "frac_s3": frac[..., 2],
        "specialisation": specialisation_index(state.tasks),
        "workload_gini": workload_gini(per_robot),
    }
    if state.overflow is not None:   # Plan.neighbours = "grid": entries dropped (neighbours.py)
        out[OVERFLOW] = state.overflow
    out[PER_ROBOT] = per_robot
    out[PER_ROBOT_COLOUR] = state.tasks
    return out
