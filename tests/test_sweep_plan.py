"""The sweep's chunks (mjxswarm.sweep.plan): every run once, sizes within the budget."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

import mjxswarm as mx
from mjxswarm import sim, sweep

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


def _swarm(n: int):
    return sweep.load(SWEEPS / "paper.toml").config.replace(
        n_robots=n, n_events=2 * n, arena_size=1.6 * (n / 5) ** 0.5, camera_range=1.0)


def test_memory_per_arena_follows_the_neighbour_path():
    """On the neighbour grid a robot's camera looks at a bounded set of objects, so the
    estimate grows as n, not n (n + m) (which held 500-robot sweeps to one arena per CPU
    device, and refused them on two); still at least the compiled program's memory."""
    grid = [sweep.per_arena_bytes(_swarm(n)) for n in (50, 500, 2000)]
    assert 8 < grid[1] / grid[0] < 12 and 3 < grid[2] / grid[1] < 5, grid
    pairs = [sweep.per_arena_bytes(_swarm(n), "all_pairs") for n in (50, 500)]
    assert pairs[1] / pairs[0] > 50 and pairs[0] > grid[0]
    assert sweep.per_arena_bytes(mx.Config()) == sweep.per_arena_bytes(mx.Config(), "all_pairs")
    # a 500-robot sweep on two forced CPU devices, 2000 robots on half an H100's memory
    assert sweep.auto_chunk_size(400, 2, "cpu", grid[1], sweep.memory_budget("cpu", None, 2)) >= 32
    assert sweep.auto_chunk_size(400, 1, "gpu", grid[2], 39 * 2**30) >= 64
    with pytest.raises(ValueError, match="neighbours='cells'"):
        sweep.per_arena_bytes(_swarm(50), "cells")


def test_memory_estimate_covers_the_compiled_grid_program():
    # the program of tests/test_neighbours.py::test_fifty_robot_episode_runs_on_the_grid
    # (the session's persistent compilation cache holds it once)
    config = mx.Config(n_robots=50, n_events=100, arena_size=1.6 * math.sqrt(10),
                       camera_range=1.0, horizon_s=0.64)
    m = sim.compile_evaluate(config, 2, devices=1)
    if m is None:
        pytest.skip("this backend reports no memory analysis")
    used = (m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes) / 2
    est = sweep.per_arena_bytes(config)
    assert used < est < 80 * used, (used, est)     # conservative, but not by orders
