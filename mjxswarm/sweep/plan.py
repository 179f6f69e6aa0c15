"""The sweep's chunks: runs per compiled call, from the device count, the platform and
the memory budget (`budget.py`)."""
from __future__ import annotations

import math


# Arenas per device from which a call is no longer overhead-bound, and the most worth
# putting in one chunk (larger gives no speed, only coarser progress and resume).
# Measured (docs/performance.md): the planar backend on the 2-core CPU runs 8.8e4
# arena-steps/s at a batch of 256, 1.1e5 at 1024, 1.26e5 at 4096; on an H100 it needs
# tens of thousands of arenas.
_EFFICIENT = {"cpu": (1024, 4096)}
_EFFICIENT_ACCEL = (32768, 65536)


def auto_chunk_size(total: int, n_devices: int, platform: str, arena_bytes: int,
                    budget_bytes: int, target_chunks: int = 8) -> int:
    """Runs per chunk: about total/target_chunks, at least the efficient batch and at most
    the worthwhile one (per device), within the memory budget, a multiple of the device
    count, and balanced so the padded last chunk wastes little."""
    lo, hi = _EFFICIENT.get(platform, _EFFICIENT_ACCEL)
    want = min(max(lo * n_devices, math.ceil(total / target_chunks)), hi * n_devices)
    cap = max(1, budget_bytes // max(arena_bytes, 1)) * n_devices
    size = max(1, min(want, cap, total))
    n_chunks = math.ceil(total / size)
    size = math.ceil(total / n_chunks)
    return math.ceil(size / n_devices) * n_devices


def plan_chunks(total: int, chunk_size: int) -> list[tuple[int, int]]:
    """[start, stop) ranges of the flat run index, chunk_size each but the last."""
    return [(s, min(s + chunk_size, total)) for s in range(0, total, chunk_size)]


