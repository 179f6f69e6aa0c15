"""Device memory per arena and per device: how many arenas one compiled call may hold
(used by `sim.simulate_runs` and the sweep's chunking)."""
from __future__ import annotations

from .config import Config


def per_arena_bytes(config: Config) -> int:
    """Conservative device memory per arena in a chunk (bytes). The planar backend
    measured about 11.5 KB at the default config (XLA memory_analysis); this estimate, about
    280 KB there, allows some 25x for other backends' layouts and fusion choices; MJX's
    contact arrays get 50x more. The compiled program's real figure goes to the manifest."""
    camera = config.n_robots * (config.n_robots + config.n_events) * config.camera_width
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
