"""Test-wide settings (before JAX is imported, so that they reach every process the tests
start too: the sweep and PSO command lines, notebook kernels, `python -c` programs).

- The command-line tools' persistent compilation cache (on by default,
  mjxswarm/compile_cache.py) goes to a temporary folder of this session, not the user's.
- JAX's own persistent compilation cache is on for the whole session in that folder, for
  every program (JAX_* variables are read by JAX at import): the tests compile the same
  simulator programs many times over (in-process, in subprocesses, in notebooks), and a
  program compiled once is loaded from disk afterwards. The cache gives the same compiled
  program, so results are unchanged. MJXSWARM_TEST_CACHE=0 turns it off.
"""
import atexit
import os
import shutil
import tempfile

if "MJXSWARM_CACHE_DIR" not in os.environ:   # (pytest-xdist's workers inherit the session's)
    os.environ["MJXSWARM_CACHE_DIR"] = tempfile.mkdtemp(prefix="mjxswarm-test-cache-")
    atexit.register(shutil.rmtree, os.environ["MJXSWARM_CACHE_DIR"], ignore_errors=True)
_cache = os.environ["MJXSWARM_CACHE_DIR"]
if os.environ.get("MJXSWARM_TEST_CACHE", "1") != "0":
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _cache)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

# XLA's CPU backend at optimisation level 0 instead of 2 (MJXSWARM_TEST_FAST_COMPILE=0
# turns the test flags off, MJXSWARM_TEST_XLA_LEVEL=1 or 2 picks another level): most of
# the suite's time is XLA compiling small simulator programs, and level 0 compiles them
# with about half the CPU time of level 1 (the whole suite's CPU 1,323 -> 871 s, the 2-core
# CPU under the same load, 2026-12-17). Every test passes at level 0 but those that compare
# two programs bit for bit (GPU against CPU forms, the neighbour grid against all pairs,
# two batch sizes, the unrolled episode loop):
# without XLA's optimising passes the two programs round differently in the last bit, so
# they are marked `xla_optimised` and run in a pytest process of their own at level 1, as
# before (pytest_pyfunc_call below). tests/test_guard.py computes its table, and the held-out
# claims test its report, in a process without any test flag, as users' programs are
# compiled (`users_env`): they compare with numbers measured outside the tests. Processes the tests start get
# the flags too (MJXSWARM_TEST_XLA_FLAGS, for the tests that set XLA_FLAGS themselves).
# Where a CUDA plugin of JAX is installed (a GPU machine) the flags stay off: they would
# reach the GPU compiler too, and the `gpu` tests time and compare what users compile.
#
# And XLA's CPU backend without its (MLIR) fusion emitters, the older elemental emitter
# instead: about 30 % less CPU again for the same programs (the guard's mini-sweep 42.5 s
# -> 29.5 s user at level 1, 2026-12-16, the 2-core CPU under load), and the stored guard
# table bit for bit with both flags (0 of its cells different). MJXSWARM_TEST_FUSION_EMITTERS=1
# keeps the emitters; an XLA that does not know the flag (older jaxlib: it would abort on
# it) is asked once per session, in a small process, and keeps them too.
_NO_EMITTERS = "--xla_cpu_use_fusion_emitters=false"


def _xla_knows(flag: str) -> bool:
    import subprocess
    import sys
    probe = "import jax.numpy as jnp; jnp.zeros(2).block_until_ready()"
    env = {**os.environ, "XLA_FLAGS": flag}
    try:
        return subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                              timeout=300).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def _cuda_plugin() -> bool:
    import pkgutil
    return any(m.name.startswith(("jax_cuda", "jax_plugins.xla_cuda")) for m in pkgutil.iter_modules())


if "MJXSWARM_TEST_FAST_COMPILE" not in os.environ and _cuda_plugin():
    os.environ["MJXSWARM_TEST_FAST_COMPILE"] = "0"
FAST_COMPILE = os.environ.get("MJXSWARM_TEST_FAST_COMPILE", "1") != "0"
XLA_LEVEL = int(os.environ.get("MJXSWARM_TEST_XLA_LEVEL", "0")) if FAST_COMPILE else 2

if os.environ.get("MJXSWARM_TEST_FUSION_EMITTERS") not in ("0", "1") and FAST_COMPILE:
    # asked once: pytest-xdist's workers inherit the answer
    os.environ["MJXSWARM_TEST_FUSION_EMITTERS"] = "0" if _xla_knows(_NO_EMITTERS) else "1"
TEST_XLA_FLAGS = (f"--xla_backend_optimization_level={XLA_LEVEL}"
                  + ("" if os.environ["MJXSWARM_TEST_FUSION_EMITTERS"] == "1" else f" {_NO_EMITTERS}")
                  if FAST_COMPILE else "")
os.environ["MJXSWARM_TEST_XLA_FLAGS"] = TEST_XLA_FLAGS
if TEST_XLA_FLAGS and TEST_XLA_FLAGS not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_XLA_FLAGS}".strip()


# MJXSWARM_TEST_CPU_REPORT=FILE: per test (its setup, call and teardown, so a module
# fixture counts in the first test that uses it), the CPU seconds of the test process and
# of the subprocesses it waited for, and the XLA compiles of the test process (count,
# seconds, the functions of those of 2 s or more, loads from the persistent cache; and the
# seconds tracing and lowering to XLA), written to FILE (JSON lines, one file per xdist worker) to find what the
# suite's time goes to. Off by default.
_CPU_REPORT = os.environ.get("MJXSWARM_TEST_CPU_REPORT")
if _CPU_REPORT:
    import json
    import resource

    import pytest

    _compiles = [0, 0.0, 0.0]   # XLA compiles, their seconds, seconds tracing and lowering
    _long: list = []        # (function, seconds) of each compile of 2 s or more
    _hits = [0]             # programs loaded from the persistent compilation cache

    def _on_compile(event, duration, fun_name="?", **_):
        if event == "/jax/core/compile/backend_compile_duration":
            _compiles[0] += 1
            _compiles[1] += duration
            if duration >= 2.0:
                _long.append((fun_name, round(duration, 1)))
        elif event in ("/jax/core/compile/jaxpr_trace_duration",
                       "/jax/core/compile/jaxpr_to_mlir_module_duration"):
            _compiles[2] += duration

    def _on_event(event, **_):
        if event == "/jax/compilation_cache/cache_hits":
            _hits[0] += 1

    import jax.monitoring
    jax.monitoring.register_event_duration_secs_listener(_on_compile)
    jax.monitoring.register_event_listener(_on_event)

    def _cpu():
        s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return s.ru_utime + s.ru_stime, c.ru_utime + c.ru_stime

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        (s0, c0), n0, t0 = _cpu(), list(_compiles), __import__("time").perf_counter()
        h0 = _hits[0]
        _long.clear()
        yield
        (s1, c1), t1 = _cpu(), __import__("time").perf_counter()
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(f"{_CPU_REPORT}.{worker}", "a") as f:
            f.write(json.dumps(dict(test=item.nodeid, cpu_s=round(s1 - s0, 3),
                                    children_cpu_s=round(c1 - c0, 3), wall_s=round(t1 - t0, 3),
                                    compiles=_compiles[0] - n0[0],
                                    compile_s=round(_compiles[1] - n0[1], 3),
                                    trace_s=round(_compiles[2] - n0[2], 3),
                                    cache_hits=_hits[0] - h0, long_compiles=list(_long))) + "\n")


# The order in which the two xdist workers take the test files (pyproject.toml: `--dist
# loadfile --no-loadscope-reorder`): the most expensive first, so that the last files
# handed out are short ones and both workers finish together (xdist's default order,
# by the number of tests per file, left files of one or two long tests, e.g. the guard's
# and the notebooks', for the end: a tail with one worker idle). CPU seconds per file,
# rounded, from the meter above (MJXSWARM_TEST_CPU_REPORT, 2026-12-16 23:10 UTC, git
# 074def1, the 2-core CPU under load); files not listed come after, in their usual
# order. Only the order changes: a file's tests still run in one worker, in their order.
FILE_COST = {
    "test_robustness.py": 77, "test_outputs.py": 72, "test_model_options.py": 50,
    "test_numerics.py": 49, "test_segments.py": 48, "test_guard.py": 47,
    "test_extending.py": 46, "test_notebook.py": 45, "test_pso_core.py": 44,
    "test_sweep_run.py": 44, "test_neighbours.py": 41, "test_pso_cli.py": 35,
    "test_camera_kernel.py": 35, "test_sim.py": 33, "test_webots_kinematic.py": 24,
    "test_macro.py": 20, "test_tuners_notebook.py": 20, "test_tuners.py": 18,
    "test_compile_cache.py": 18, "test_calibrate.py": 16, "test_camera.py": 12,
    "test_mjx.py": 10, "test_policy.py": 9, "test_events.py": 9, "test_render.py": 8,
    "test_controller.py": 8, "test_prng.py": 6, "test_ir.py": 5, "test_physics.py": 4,
    "test_claims.py": 4,
}


def pytest_collection_modifyitems(config, items):
    files = {}
    for item in items:
        files.setdefault(item.path.name, len(files))
    items.sort(key=lambda item: (-FILE_COST.get(item.path.name, 0), files[item.path.name]))


def users_env() -> dict:
    """This process's environment without the session's test XLA flags: for a process that
    must compile as users' programs are (a result compared with a number measured
    outside the tests: the guard table, docs/fidelity.md's agreement counts)."""
    env = dict(os.environ)
    test_flags = env.get("MJXSWARM_TEST_XLA_FLAGS", "").split()
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split() if f not in test_flags)
    return env


# Tests marked `xla_optimised` compare two programs bit for bit, which holds only where XLA
# runs its optimising passes (level >= 1): at a lower session level each runs in a pytest
# process of its own at level 1 (a few seconds of start-up each), and passes, fails or
# skips with it.
def pytest_pyfunc_call(pyfuncitem):
    if pyfuncitem.get_closest_marker("xla_optimised") is None or XLA_LEVEL >= 1:
        return None
    import subprocess
    import sys

    import pytest
    env = {k: v for k, v in users_env().items()
           if not k.startswith("PYTEST_XDIST") and k != "MJXSWARM_TEST_CPU_REPORT"}
    env["MJXSWARM_TEST_XLA_LEVEL"] = "1"
    cmd = [sys.executable, "-m", "pytest", pyfuncitem.nodeid, "-o", "addopts=", "-p", "no:cacheprovider",
           "-q", "-rs"]
    run = subprocess.run(cmd, cwd=pyfuncitem.config.rootpath, env=env, capture_output=True, text=True)
    out = run.stdout + run.stderr
    if run.returncode == 0 and " passed" in out:
        return True
    if run.returncode == 0 and " skipped" in out:
        why = [line for line in out.splitlines() if line.startswith("SKIPPED")] or [out.strip()]
        pytest.skip(f"at XLA level 1: {why[0]}")
    raise AssertionError(f"at XLA level 1 in a process of its own ({' '.join(cmd)}), "
                         f"exit {run.returncode}:\n{out[-6000:]}")
