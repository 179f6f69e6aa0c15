"""Device memory per arena and per device: how many arenas one compiled call may hold
(used by `sim.simulate_runs` and the sweep's chunking)."""
from __future__ import annotations

from .config import Config
from .execution import default_neighbours

# Objects one robot's camera looks at on the neighbour grid: its window rows' slots and the
# candidates it keeps are set by the plan's capacities, not by the swarm (docs/model.md
# §12). A generous bound: the CPU plan's windows hold about 40, its camera keeps 24.
GRID_CAMERA_OBJECTS = 64


def per_arena_bytes(config: Config, neighbours: str | None = None) -> int:
    """Conservative device memory per arena in a chunk (bytes). The planar backend
    measured about 11.5 KB at the default config (XLA memory_analysis); this estimate, about
    280 KB there, allows some 25x for other backends' layouts and fusion choices; MJX's
    contact arrays get 50x more. neighbours: the plan's path ("all_pairs" or "grid";
    default: the one `plan_for` picks, `execution.default_neighbours`). All pairs,
    each robot's camera spans every robot and event, so memory grows as n (n + m); on the
    grid at most `GRID_CAMERA_OBJECTS` each, so it grows as n (measured against the
    compiled programs in docs/sweeps.md). The compiled program's real figure goes to the
    manifest."""
    if neighbours is None:
        neighbours = default_neighbours(config)
    if neighbours not in ("all_pairs", "grid"):
        raise ValueError(f"neighbours={neighbours!r} is not allowed: one of 'all_pairs', "
                         "'grid' or None (the plan's default)")
    objects = config.n_robots + config.n_events
    if neighbours == "grid":
        objects = min(objects, GRID_CAMERA_OBJECTS)
    camera = config.n_robots * objects * config.camera_width
    est = 4 * 16 * (camera + 64 * config.n_robots + 8 * config.n_events) + 4096
    return est * (50 if config.backend == "mjx" else 1)


def memory_budget(platform: str, override_gib: float | None = None, devices: int = 1) -> int:
    """Bytes per device a chunk may use: the override; on an accelerator, half its
    memory (bytes_limit); on CPU 4 GiB for the host (holds on a 24 GiB machine beside other
    work), shared by its `devices` (CPU devices forced with
    XLA_FLAGS=--xla_force_host_platform_device_count all live in the host's one memory):
    4 GiB / devices each."""
    if override_gib is not None:
        return int(override_gib * 2**30)
    if platform != "cpu":
        import jax
        try:
            limit = jax.local_devices()[0].memory_stats()["bytes_limit"]
            return int(limit * 0.5)
        except Exception:
            return 8 * 2**30
    return 4 * 2**30 // max(1, int(devices))
