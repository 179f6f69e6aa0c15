"""The sweep's chunks (mjxswarm.sweep.plan): every run once, sizes within the budget."""
from __future__ import annotations

from pathlib import Path

from mjxswarm import sweep

SWEEPS = Path(__file__).resolve().parent.parent / "sweeps"


def test_plan_chunks_cover_every_run_once():
    for total, size in ((720, 90), (7, 3), (5, 10), (1, 1)):
        ch = sweep.plan_chunks(total, size)
        flat = [i for a, b in ch for i in range(a, b)]
        assert flat == list(range(total)) and all(b - a <= size for a, b in ch)


def test_auto_chunk_size():
    arena = sweep.per_arena_bytes(sweep.load(SWEEPS / "paper.toml").config)
    c = sweep.auto_chunk_size(720, 1, "cpu", arena, 4 * 2**30)
    assert c == 720                         # below the CPU's efficient batch: one call
    c = sweep.auto_chunk_size(40_000, 1, "cpu", arena, 4 * 2**30)
    assert c == 4000                        # a large grid: 10 balanced chunks of <= 4096
    assert sweep.auto_chunk_size(720, 1, "gpu", arena, 40 * 2**30) == 720   # one call
    c = sweep.auto_chunk_size(40_000, 1, "gpu", arena, 40 * 2**30)
    assert c == 20_000                      # balanced: two equal calls, little padding
    assert sweep.auto_chunk_size(40_000, 4, "cpu", arena, 4 * 2**30) % 4 == 0
    small = sweep.auto_chunk_size(40_000, 1, "gpu", arena, 100 * arena)
    assert small <= 100                     # the memory budget wins
    assert sweep.auto_chunk_size(3, 4, "cpu", arena, 2**30) == 4


def test_forced_cpu_devices_share_the_hosts_memory_budget():
    # CPU devices forced with XLA_FLAGS=--xla_force_host_platform_device_count live in the
    # host's one memory: the default CPU budget (4 GiB) is for all of them together, so a
    # chunk of a large config holds no more arenas on 4 forced devices than on one
    big = sweep.load(SWEEPS / "paper.toml").config.replace(n_robots=50, n_events=100,
                                                            arena_size=5.0)
    arena = sweep.per_arena_bytes(big)
    assert sweep.memory_budget("cpu", None, 4) * 4 <= 4 * 2**30
    one = sweep.auto_chunk_size(100_000, 1, "cpu", arena, sweep.memory_budget("cpu"))
    four = sweep.auto_chunk_size(100_000, 4, "cpu", arena, sweep.memory_budget("cpu", None, 4))
    assert four * arena <= 4 * 2**30 and four <= one + 3    # one + 3: rounding to 4 devices
    # an explicit budget stays per device, as --memory-gib says
    assert sweep.memory_budget("cpu", 2.0, 4) == 2 * 2**30
