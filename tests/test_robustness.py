"""Reliability under hostile inputs and interleavings (issue 12, docs/reliability.md).

Property-based (hypothesis): every accepted Params, float32 edges included, gives finite
outputs in range; malformed Params and Config values are refused with a ValueError naming
the field; chunk files deleted, copied over each other, edited or cut off, and runs
interrupted at random points, then resumed, give exactly the uninterrupted table. Plus:
one writer per folder, stale locks, resume hashes, checked checkpoints, file modes,
--overwrite, one-line CLI errors and SIGTERM / Ctrl-C endings.

The default profile runs a few seconds of examples; `pytest -m slow` runs many more.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjxswarm import io as mio
from mjxswarm import sweep
from mjxswarm.config import (_PARAM_SPEC, PARAM_MAX, PARAM_MIN_POSITIVE, PROCESS_STEPS_MAX,
                             Config, Params)
from mjxswarm.sim import rollout, run_key, simulate

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}
ENV["XLA_FLAGS"] = os.environ.get("MJXSWARM_TEST_XLA_FLAGS", "")   # the session's only (conftest.py)
FAST = settings(max_examples=25, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
LONG = settings(max_examples=400, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

# 10 steps, 2 robots, 2 events: one compile for every Params value (values are traced)
SMALL = Config(horizon_s=0.64, n_robots=2, n_events=2)
F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).smallest_subnormal)


# ---- random Params over the whole accepted box ---------------------------------------

def _field_values(name, lo, hi, allow_inf):
    top = hi if hi is not None else (PROCESS_STEPS_MAX if name == "process_steps" else PARAM_MAX)
    strictly = name in ("steepness", "saturation", "work_per_step")
    if name == "process_steps":
        return st.integers(int(lo), int(top)).map(float)
    low = PARAM_MIN_POSITIVE if strictly and lo == 0 else lo
    edges = [low, top, float(np.nextafter(np.float32(top), np.float32(0))), 1.0]
    if not strictly:
        edges.append(lo)
    if lo <= 0 <= top and not strictly:
        edges += [0.0, F32_TINY]
    if allow_inf:
        edges.append(math.inf)
    return st.one_of(st.sampled_from(edges),
                     st.floats(low, top, allow_nan=False, allow_infinity=False),
                     st.floats(low, min(top, 100.0), allow_nan=False, allow_infinity=False))


PARAM_BOX = st.fixed_dictionaries(
    {}, optional={name: _field_values(name, lo, hi, inf)
                  for name, _, lo, hi, inf, _ in _PARAM_SPEC})


def _check_accepted_params_are_finite(values):
    p = Params(**values)                      # every value here is inside the box
    out = rollout(SMALL, p, run_key(0, 0, 0))
    traj = out.trajectory
    for field in ("pose", "stimulus", "stimulus_mod", "thresholds", "wheels", "events_xy"):
        a = np.asarray(getattr(traj, field))
        assert np.all(np.isfinite(a)), (field, values)
    assert np.all(np.abs(np.asarray(traj.wheels)) <= SMALL.max_wheel_speed)
    assert np.all(np.asarray(traj.stimulus_mod) >= 0)
    assert np.all(np.abs(np.asarray(traj.pose)[..., :2]) <= SMALL.arena_size / 2 + 1e-6)
    m = out.metrics
    assert all(math.isfinite(v) for v in m.values()), (m, values)
    assert m["tasks"] >= 0 and m["distance_m"] >= 0
    for k in ("frac_s1", "frac_s2", "frac_s3"):
        assert 0.0 <= m[k] <= 1.0


@FAST
@given(PARAM_BOX)
def test_every_accepted_params_gives_finite_outputs_in_range(values):
    _check_accepted_params_are_finite(values)


@pytest.mark.slow
@LONG
@given(PARAM_BOX)
def test_every_accepted_params_gives_finite_outputs_in_range_long(values):
    _check_accepted_params_are_finite(values)


def test_float32_edges_refused_with_the_users_value():
    with pytest.raises(ValueError, match=r"theta=1e\+39 \(float32: inf\) is out of range"):
        Params(theta=1e39)
    with pytest.raises(ValueError, match=r"saturation=1e-50 \(float32: 0.0\) is out of range"):
        Params(saturation=1e-50)
    # a subnormal float32 is flushed to 0 by XLA: saturation would give 0/0 = NaN
    with pytest.raises(ValueError, match=r"saturation=1e-40 \(float32: .*smallest normal"):
        Params(saturation=1e-40)
    with pytest.raises(ValueError, match="alpha=6.5e"):
        Params(alpha=6.5e36)                 # alpha * W would overflow: NaN stimuli before
    assert float(Params(alpha=PARAM_MAX).alpha) == np.float32(PARAM_MAX)


# ---- random malformed inputs ---------------------------------------------------------

def _bad_param_values(name, lo, hi, allow_inf):
    top = hi if hi is not None else (PROCESS_STEPS_MAX if name == "process_steps" else PARAM_MAX)
    bad = [math.nan, "5", "high", True, False, None, [1.0, True], [1.0, "x"], 1e39, -1e39,
           top * 4 if top < 1e30 else 1e39, lo - 1.0, {"a": 1}, 2 + 3j]
    if not allow_inf:
        bad += [math.inf, -math.inf]
    if name in ("steepness", "saturation", "work_per_step"):
        bad += [0.0, 1e-50, F32_TINY, 1e-39]      # zero, underflow, subnormals
    if name == "process_steps":
        bad += [2.7, 1.5]
    return st.sampled_from(bad)


BAD_PARAM = st.sampled_from(_PARAM_SPEC).flatmap(
    lambda s: st.tuples(st.just(s[0]), _bad_param_values(s[0], s[2], s[3], s[4])))


@FAST
@given(BAD_PARAM, st.booleans())
def test_malformed_params_value_is_refused_naming_the_field(bad, in_a_batch):
    name, value = bad
    if in_a_batch and not isinstance(value, (list, dict)):
        value = [1.0 if name != "process_steps" else 2.0, value]
    with pytest.raises(ValueError) as err:
        Params(**{name: value})
    assert name in str(err.value)


_CONFIG_FLOATS = ("arena_size", "dt", "horizon_s", "robot_radius", "robot_height",
                  "wheel_radius", "axle", "max_wheel_speed", "camera_fov", "camera_z",
                  "event_radius", "event_height", "contact_distance")
_CONFIG_INTS = ("n_robots", "n_events", "n_colours", "camera_width", "camera_height",
                "contact_iterations", "mjx_substeps", "camera_row")
BAD_CONFIG = st.one_of(
    st.tuples(st.sampled_from(_CONFIG_FLOATS),
              st.sampled_from([True, "1.6", None, math.nan, math.inf, -1.0, 0.0, 1e-300,
                               1e300, [1.0]])),
    st.tuples(st.sampled_from(_CONFIG_INTS),
              st.sampled_from([True, 2.5, "3", None, -1, 1.0, np.float64(2.0)])),
    st.tuples(st.sampled_from(("backend", "camera", "choice")),
              st.sampled_from(["", "PLANAR", 1, None, True])),
)


@FAST
@given(BAD_CONFIG)
def test_malformed_config_value_is_refused_naming_the_field(bad):
    name, value = bad
    try:
        Config(**{name: value})
    except ValueError as e:
        # the field itself, or the field whose limit it broke (camera_row vs camera_height)
        assert name in str(e) or (name == "camera_height" and "camera_row" in str(e)), str(e)
    else:
        pytest.fail(f"Config({name}={value!r}) accepted")


def test_geometry_names_the_right_field():
    with pytest.raises(ValueError, match="^robot_radius=1.0 "):
        Config(robot_radius=1.0)
    with pytest.raises(ValueError, match="^event_radius=1.0 .*arena_size/2"):
        Config(event_radius=1.0)
    with pytest.raises(ValueError, match="^n_robots=1000 .*at most"):
        Config(n_robots=1000)
    assert Config(arena_size=np.float32(1.6)).arena_size == float(np.float32(1.6))


@pytest.mark.parametrize("kw, words", [
    (dict(seed=2**32), "seed=4294967296 is out of range"),
    (dict(seed=2**63), "seed=9223372036854775808 is out of range"),
    (dict(seed=-1), "seed=-1 is out of range"),
    (dict(seed=True), "seed=True"),
    (dict(runs=True), "runs=True"),
    (dict(first_run=1.5), "first_run=1.5"),
    (dict(first_run=2**32 - 1, runs=2), "first_run \\+ runs - 1"),
    (dict(runs=10**9), "host memory"),
])
def test_simulate_refuses_wrapping_or_oversized_inputs(kw, words):
    with pytest.raises(ValueError, match=words):
        simulate(SMALL, Params(), **{"runs": 1, **kw})


def test_largest_seed_runs_and_differs_from_zero():
    a = rollout(SMALL, Params(), run_key(2**32 - 1, 0, 0))
    b = rollout(SMALL, Params(), run_key(0, 0, 0))     # 2**32 wrapped onto this before
    assert not np.array_equal(np.asarray(a.initial.pose), np.asarray(b.initial.pose))


def test_camera_row_refuses_nan_poses_and_unknown_colours():
    from mjxswarm import sensing
    pose = np.array([0.0, 0.0, 0.0], np.float32)
    ev = np.array([[0.3, 0.0]], np.float32)
    with pytest.raises(ValueError, match="pose"):
        sensing.camera_row(Config(), np.array([np.nan, 0, 0], np.float32), pose[None, :2], ev,
                           np.array([0]))
    with pytest.raises(ValueError, match="events_colour"):
        sensing.camera_row(Config(), pose, pose[None, :2], ev, np.array([5]))
    row = np.asarray(sensing.camera_row(Config(), pose, pose[None, :2], ev, np.array([1])))
    assert set(row.tolist()) <= {-1, 1} and (row == 1).any()


def test_huge_grid_refused_before_any_work():
    text = ('name = "big"\n[grid]\ntheta = [' + ", ".join(str(i) for i in range(1000))
            + ']\nsteepness = [' + ", ".join(str(i + 1) for i in range(1000)) + "]\n")
    t0 = time.perf_counter()
    with pytest.raises(sweep.SpecError, match="1000000 points .* limit of 100000"):
        sweep.loads(text, "big.toml")
    assert time.perf_counter() - t0 < 5


# ---- the sweep: chunks, resume, locks, files -----------------------------------------

TINY = """\
name = "tiny"
runs = 3
seed = 5

[config]
horizon_s = 1.28
n_events = 2
n_robots = 2

[[settings]]
label = "a"
theta = 2

[[settings]]
label = "b"
theta = 6
delta_theta = 0.1
"""
N_CHUNKS = 3          # 6 runs in chunks of 2


class _Ref(tuple):
    def __repr__(self):   # hypothesis prints fixtures of failing examples: keep it short
        return f"<reference sweep in {self[0]}>"


@pytest.fixture(scope="module", autouse=True)
def _no_ahead_of_time_compile():
    """sweep.run compiles ahead of the first chunk to time it apart (a fresh compile on
    every call); the jit cache serves every later call in this process, so skip it here
    to keep many examples fast. Rows do not depend on it."""
    from mjxswarm import sim
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sim, "compile_evaluate", lambda *a, **k: None)
        yield


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("robust")
    f = d / "tiny.toml"
    f.write_text(TINY)
    s = sweep.load(f)
    sweep.run(s, d / "ref", chunk_size=2, quiet=True)
    return _Ref((d, f, s, (d / "ref" / "tiny" / "runs.parquet").read_bytes()))


def _fresh_copy(reference, tmp_path):
    d = reference[0]
    shutil.copytree(d / "ref", tmp_path / "out")
    return tmp_path / "out" / "tiny" / "chunks"


TAMPER = st.lists(st.tuples(st.sampled_from(["delete", "copy", "edit", "truncate", "meta"]),
                            st.integers(0, N_CHUNKS - 1), st.integers(0, N_CHUNKS - 1)),
                  min_size=1, max_size=4)


def _tamper(chunks, ops):
    for op, i, j in ops:
        p, q = sweep._chunk_path(chunks, i), sweep._chunk_path(chunks, j)
        if not p.exists():
            continue
        if op in ("edit", "meta"):
            try:
                df = pd.read_parquet(p)
            except Exception:        # already cut off by an earlier op
                continue
        if op == "delete":
            p.unlink()
        elif op == "copy" and q.exists() and i != j:
            shutil.copy(q, p)                              # a chunk copied over another
        elif op == "edit":
            df.loc[0, "tasks_per_min"] = df.loc[0, "tasks_per_min"] + 1.0
            df.to_parquet(p, index=False)                  # values edited, fingerprint lost
        elif op == "truncate":
            p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])
        elif op == "meta":   # edited values under a copied fingerprint: the checksum fails
            meta = mio.read_parquet_metadata(p)
            df.loc[0, "distance_m"] = df.loc[0, "distance_m"] * 2
            mio.atomic_write_parquet(df, p, metadata=meta)


RUNS = settings(max_examples=8, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@RUNS
@given(ops=TAMPER)
def test_damaged_or_foreign_chunks_are_rerun_never_mixed(reference, tmp_path_factory, ops):
    tmp = tmp_path_factory.mktemp("tamper")
    chunks = _fresh_copy(reference, tmp)
    _tamper(chunks, ops)
    m = sweep.run(reference[2], tmp / "out", resume=True, quiet=True)
    assert m["execution"]["chunks_run"] + m["execution"]["chunks_resumed"] == N_CHUNKS
    assert (tmp / "out" / "tiny" / "runs.parquet").read_bytes() == reference[3]


class _Killed(BaseException):
    pass


@RUNS
@given(kill_at=st.integers(0, N_CHUNKS), partial=st.booleans())
def test_interrupted_at_any_chunk_then_resumed_equals_uninterrupted(
        reference, tmp_path_factory, monkeypatch, kill_at, partial):
    """A run dies (as by a signal) at a random chunk write, possibly with a temporary
    file half written; --resume gives the uninterrupted table, byte for byte."""
    tmp = tmp_path_factory.mktemp("kill")
    calls = {"n": 0}
    real = mio._atomic

    def dying(path, write):
        if Path(path).name.startswith("chunk_") or Path(path).name == "runs.parquet":
            if calls["n"] == kill_at:
                if partial:
                    (Path(path).parent / f".{Path(path).name}.dead.tmp").write_bytes(b"PAR1")
                raise _Killed()
            calls["n"] += 1
        return real(path, write)

    with monkeypatch.context() as mp:
        mp.setattr(mio, "_atomic", dying)
        with pytest.raises(_Killed):
            sweep.run(reference[2], tmp / "out", chunk_size=2, quiet=True)
    sweep.run(reference[2], tmp / "out", resume=True, quiet=True)
    folder = tmp / "out" / "tiny"
    assert (folder / "runs.parquet").read_bytes() == reference[3]
    assert not list(folder.rglob(".*.tmp"))            # leftovers removed at start


def test_second_writer_is_refused_naming_the_holder(reference, tmp_path, capsys):
    d, f, s, ref = reference
    with mio.output_lock(tmp_path / "tiny", command="test holder"):
        with pytest.raises(sweep.SweepError, match=f"pid {os.getpid()} on host"):
            sweep.run(s, tmp_path, chunk_size=2, quiet=True)
        assert sweep.main([str(f), "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is being written by" in err
    assert not (tmp_path / "tiny" / "runs.parquet").exists()
    sweep.run(s, tmp_path, chunk_size=2, quiet=True)   # released: the next writer runs
    assert (tmp_path / "tiny" / "runs.parquet").read_bytes() == ref


@pytest.mark.slow
def test_concurrent_cli_sweeps_one_runs_one_is_refused(reference, tmp_path):
    """Two CLI sweeps on one --out at once: never both (before: both exited 0 with a table
    mixing seeds); the refused one exits 2 in one line; the table is one seed's."""
    d, f, s, ref = reference
    env = {**ENV, "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "cache"),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    args = [sys.executable, "-m", "mjxswarm.sweep", str(f), "--out", str(tmp_path),
            "--chunk-size", "1", "--quiet"]
    a = subprocess.Popen(args + ["--seed", "3"], env=env, stderr=subprocess.PIPE, text=True)
    lock = tmp_path / "tiny" / ".lock"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and a.poll() is None and not (
            lock.exists() and lock.read_text()):
        time.sleep(0.01)
    b = subprocess.run(args + ["--seed", "4"], env=env, capture_output=True, text=True,
                       timeout=240)
    a_err = a.communicate(timeout=240)[1]
    codes = sorted([a.returncode, b.returncode])
    assert codes == [0, 2], (a_err, b.stderr)
    loser = b.stderr if b.returncode == 2 else a_err
    assert "is being written by pid" in loser and loser.strip().count("\n") == 0
    runs = pd.read_parquet(tmp_path / "tiny" / "runs.parquet")
    assert runs["seed"].nunique() == 1 and len(runs) == 6


def test_a_killed_holders_lock_is_taken_over(tmp_path):
    code = ("import sys, time; from mjxswarm import io; "
            "l = io.output_lock(sys.argv[1], command='holder').__enter__(); "
            "print('locked', flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "locked"
    with pytest.raises(mio.OutputLocked, match=f"pid {p.pid}"):
        mio.output_lock(tmp_path).__enter__()
    p.send_signal(signal.SIGKILL)
    p.wait()
    with mio.output_lock(tmp_path) as lock:
        assert lock.previous is not None and f"pid {p.pid}" in lock.previous
        assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()


def test_resume_refuses_a_python_change_the_file_text_does_not_show(reference, tmp_path):
    """Before: a sweep built in Python with another horizon, resumed, reused old chunks."""
    import dataclasses
    d, f, s, ref = reference
    shutil.copytree(d / "ref", tmp_path / "out")
    longer = dataclasses.replace(s, config=s.config.replace(horizon_s=2.56))
    assert longer.source == s.source
    with pytest.raises(sweep.SweepError, match="resolved sweep"):
        sweep.run(longer, tmp_path / "out", resume=True, quiet=True)
    other = dataclasses.replace(s, params=s.params.replace(theta=[2.0, 7.0]))
    with pytest.raises(sweep.SweepError, match="resolved sweep"):
        sweep.run(other, tmp_path / "out", resume=True, quiet=True)


def test_finished_folder_needs_overwrite_and_files_follow_the_umask(reference, tmp_path, capsys):
    d, f, s, ref = reference
    old = os.umask(0o022)
    try:
        shutil.copytree(d / "ref", tmp_path / "out")
        folder = tmp_path / "out" / "tiny"
        before = (folder / "runs.parquet").read_bytes()
        assert sweep.main([str(f), "--out", str(tmp_path / "out"), "--runs", "2",
                           "--chunk-size", "2", "--quiet"]) == 2
        assert "--overwrite" in capsys.readouterr().err
        assert (folder / "runs.parquet").read_bytes() == before      # left alone
        (folder / ".summary.csv.x1y2.tmp").write_text("left by a kill")
        assert sweep.main([str(f), "--out", str(tmp_path / "out"), "--runs", "2", "--quiet",
                           "--chunk-size", "2", "--overwrite", "--no-gif"]) == 0
        assert len(pd.read_parquet(folder / "runs.parquet")) == 4
        assert not (folder / ".summary.csv.x1y2.tmp").exists()
        for name in ("runs.parquet", "summary.csv", "manifest.json", "figure.png",
                     "chunks/plan.json", "chunks/chunk_000000.parquet"):
            assert (folder / name).stat().st_mode & 0o777 == 0o644, name
    finally:
        os.umask(old)


def test_damaged_plan_is_one_line_exit_2(reference, tmp_path, capsys):
    d, f, s, ref = reference
    shutil.copytree(d / "ref", tmp_path / "out")
    (tmp_path / "out" / "tiny" / "chunks" / "plan.json").write_text('{"fingerprint": [1]')
    assert sweep.main([str(f), "--out", str(tmp_path / "out"), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plan.json is damaged" in err


@pytest.mark.parametrize("make_out", [
    lambda t: (t / "afile").write_text("x") and t / "afile",     # a file, not a folder
    lambda t: t / ("x" * 300),                                   # a name too long
    lambda t: str(t / "a\0b"),                                   # a NUL byte
])
def test_bad_output_paths_are_one_line_exit_2(reference, tmp_path, capsys, make_out):
    d, f, s, ref = reference
    out = make_out(tmp_path)
    assert sweep.main([str(f), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err


def test_usage_errors_are_one_line(capsys):
    """Every command line: a bad flag is one line naming it, exit 2 (no usage block); the
    reports refuse fewer runs than a claim's test needs."""
    from mjxswarm import __main__ as demo, calibrate, claims, compare, fidelity, render, report
    from mjxswarm.pso import __main__ as pso
    cases = [(m.main, ["--bogus"], "--bogus") for m in (demo, calibrate, claims, fidelity, pso)]
    cases += [(compare.main, ["a", "b", "--bogus"], "--bogus"),
              (render.main, ["fig9a", "--bogus"], "--bogus"),
              (report.main, ["somewhere", "--bogus"], "--bogus"),
              (report.main, [], "required: DIR")]
    cases += [(sweep.main, ["--runs", "zero"], "--runs"),
              (claims.main, ["--runs", "2"], "--runs 2: allowed an integer >= 3"),
              (fidelity.main, ["--runs", "1"], "--runs 1: allowed an integer >= 3"),
              (fidelity.main, ["--boot", "1"], "--boot 1: allowed an integer >= 10"),
              (calibrate.main, ["--runs", "1"], "--runs 1: allowed an integer >= 2"),
              (demo.main, ["--seed", "-1"], "--seed -1: out of range"),
              (demo.main, ["--runs", "0"], "--runs 0: out of range"),
              (claims.main, ["--seed", str(2**32)], f"--seed {2**32}: out of range")]
    for main, argv, words in cases:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2, (main.__module__, argv)
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("error: ") and words in err, err


def _as_from_a_terminal(args, **kw) -> subprocess.Popen:
    """Popen(args, **kw) with SIGINT not ignored in the child, as in a terminal: a test
    run launched in the background (`nohup ... &`) inherits SIGINT ignored, which exec
    keeps (and Python then leaves it ignored), so the Ctrl-C these tests send would never
    reach the command. A handler in this process is reset to the default at exec instead
    (no preexec_fn: forking a multithreaded JAX process to run Python code can deadlock)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(args, **kw)
    finally:
        signal.signal(signal.SIGINT, old)


def _wait_for(path_glob, proc, n=1, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if len(path_glob()) >= n:
            return True
        time.sleep(0.01)
    return False


@pytest.mark.parametrize("sig, code", [
    (signal.SIGTERM, 143), pytest.param(signal.SIGINT, 130, marks=pytest.mark.slow)])
def test_sweep_cli_ends_cleanly_on_sigterm_and_ctrl_c_and_resumes(reference, tmp_path, sig, code):
    d, f, s, ref = reference
    slow = tmp_path / "tiny.toml"
    slow.write_text(TINY.replace("runs = 3", "runs = 12"))
    env = {**ENV, "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "cache"),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    chunks = tmp_path / "tiny" / "chunks"
    p = _as_from_a_terminal([sys.executable, "-m", "mjxswarm.sweep", str(slow), "--out",
                             str(tmp_path), "--chunk-size", "1", "--quiet"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: list(chunks.glob("chunk_*.parquet")), p, 2)
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert "Traceback" not in err and "--resume" in err
    assert sweep.main([str(slow), "--out", str(tmp_path), "--resume", "--quiet", "--no-gif"]) == 0
    man = json.loads((tmp_path / "tiny" / "manifest.json").read_text())
    assert man["execution"]["chunks_resumed"] >= 2
    whole = simulate(s.config, s.params, runs=12, seed=5, labels=list(s.labels), batch=1)
    got = pd.read_parquet(tmp_path / "tiny" / "runs.parquet")
    pd.testing.assert_frame_equal(got, whole[got.columns])


# ---- the PSO: checkpoints, stale outputs, signals ------------------------------------

PSO = """
name = "ptiny"
strategy = "private_adaptive"

[base]
preset = "fig5b"

[config]
horizon_s = 2.56
n_events = 2
n_robots = 2

[search.theta]
lower = 3.0
upper = 10.0
{extra}
[pso]
particles = 2
iterations = {iterations}
runs = 2
final_runs = 3
final_candidates = 1
seed = 3
"""


def _pso_file(tmp_path, extra="", iterations=2):
    path = tmp_path / "ptiny.toml"
    path.write_text(PSO.format(extra=extra, iterations=iterations))
    return path


# (--no-gif on successful runs: the report's episode GIF is checked in tests/test_outputs.py)
@pytest.fixture(scope="module")
def pso_done(tmp_path_factory):
    from mjxswarm.pso.__main__ import main
    tmp = tmp_path_factory.mktemp("pso")
    path = _pso_file(tmp)
    assert main([str(path), "--out", str(tmp / "out"), "--quiet", "--no-gif"]) == 0
    return tmp, path


@pytest.mark.parametrize("damage, words", [
    (lambda z: {**z, "done": np.array(99)}, "checksum"),
    (lambda z: {**z, "history/theta": z["history/theta"][:-1]}, "checksum"),
    (lambda z: {k: v for k, v in z.items() if k != "checksum"}, "checksum"),
    ("truncate", "damaged"),
    ("garbage", "damaged"),
])
def test_damaged_checkpoint_is_refused_in_one_line(pso_done, tmp_path, capsys, damage, words):
    from mjxswarm.pso.__main__ import main
    tmp, path = pso_done
    shutil.copytree(tmp / "out", tmp_path / "out")
    ckpt = tmp_path / "out" / "ptiny" / "checkpoint.npz"
    if damage == "truncate":
        ckpt.write_bytes(ckpt.read_bytes()[:200])
    elif damage == "garbage":
        ckpt.write_bytes(b"not a checkpoint")
    else:
        with np.load(ckpt) as z:
            arrays = damage({k: z[k] for k in z.files})
        np.savez(ckpt.with_suffix(""), **arrays)       # np.savez appends .npz
    assert main([str(path), "--out", str(tmp_path / "out"), "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "Traceback" not in err


def test_done_out_of_range_is_refused_even_with_a_valid_checksum(pso_done, tmp_path):
    from mjxswarm.pso import tune
    tmp, path = pso_done
    shutil.copytree(tmp / "out", tmp_path / "out")
    ckpt = tmp_path / "out" / "ptiny" / "checkpoint.npz"
    with np.load(ckpt) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["done"] = np.array(99)
    arrays["checksum"] = np.array(tune._arrays_checksum(arrays))
    np.savez(ckpt.with_suffix(""), **arrays)
    from mjxswarm.pso import tunespec
    with pytest.raises(tune.TuneError, match="done=.*99.*allowed an integer 0..2"):
        tune.run(tunespec.load(path), tmp_path / "out", resume=True, quiet=True)


def test_pso_finished_folder_needs_overwrite_and_no_stale_front(pso_done, tmp_path, capsys):
    from mjxswarm.pso.__main__ import main
    tmp, path = pso_done
    shutil.copytree(tmp / "out", tmp_path / "out")
    folder = tmp_path / "out" / "ptiny"
    (folder / "front.parquet").write_bytes(b"an old Pareto run's front")
    (folder / "front.png").write_bytes(b"an old Pareto run's figure")
    (folder / ".best.json.abc.tmp").write_text("left by a kill")
    before = (folder / "best.json").read_bytes()
    assert main([str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (folder / "best.json").read_bytes() == before
    assert main([str(path), "--out", str(tmp_path / "out"), "--quiet", "--overwrite", "--no-gif"]) == 0
    assert not (folder / "front.parquet").exists() and not (folder / "front.png").exists()
    assert not (folder / ".best.json.abc.tmp").exists()
    a, b = json.loads(before), json.loads((folder / "best.json").read_text())
    a["file"] = b["file"] = None
    assert a == b


def test_pso_resume_refuses_a_changed_resolved_spec(pso_done, tmp_path):
    import dataclasses

    from mjxswarm.pso import tune, tunespec
    tmp, path = pso_done
    shutil.copytree(tmp / "out", tmp_path / "out")
    spec = tunespec.load(path)
    changed = dataclasses.replace(spec, config=spec.config.replace(horizon_s=5.12))
    assert changed.text == spec.text
    with pytest.raises(tune.TuneError, match="refusing to resume"):
        tune.run(changed, tmp_path / "out", resume=True, quiet=True)


def test_pso_seed_beyond_32_bits_is_refused():
    from mjxswarm.pso import tunespec
    with pytest.raises(tunespec.SpecError, match="seed"):
        tunespec.loads(PSO.format(extra="", iterations=2).replace("seed = 3", "seed = 4294967303"))
    spec = tunespec.loads(PSO.format(extra="", iterations=2))
    with pytest.raises(ValueError, match="--seed 4294967296"):
        spec.with_overrides(seed=2**32)


@pytest.mark.parametrize("sig, code", [
    (signal.SIGTERM, 143), pytest.param(signal.SIGINT, 130, marks=pytest.mark.slow)])
def test_pso_cli_ends_cleanly_on_sigterm_and_ctrl_c_and_resumes(pso_done, tmp_path, sig, code):
    from mjxswarm.pso.__main__ import main
    tmp, _ = pso_done
    path = _pso_file(tmp_path, iterations=40)
    ckpt = tmp_path / "ptiny" / "checkpoint.npz"
    p = _as_from_a_terminal([sys.executable, "-m", "mjxswarm.pso", str(path), "--out",
                             str(tmp_path), "--quiet"], env=ENV, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: [ckpt] if ckpt.exists() else [], p)
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert "Traceback" not in err and "--resume" in err
    done = int(np.load(ckpt)["done"])
    assert 1 <= done < 40
    assert main([str(path), "--out", str(tmp_path), "--quiet", "--resume", "--no-gif"]) == 0
    assert json.loads((tmp_path / "ptiny" / "best.json").read_text())["budget"]["iterations"] == 40


def test_resume_without_state_never_replaces_finished_results(reference, pso_done, tmp_path):
    """--resume of a finished folder whose plan / checkpoint is gone would start over and
    replace the results: refused without --overwrite."""
    from mjxswarm.pso import tune, tunespec
    d, f, s, ref = reference
    shutil.copytree(d / "ref", tmp_path / "s")
    (tmp_path / "s" / "tiny" / "chunks" / "plan.json").unlink()
    with pytest.raises(sweep.SweepError, match="finished sweep"):
        sweep.run(s, tmp_path / "s", resume=True, quiet=True)
    assert (tmp_path / "s" / "tiny" / "runs.parquet").read_bytes() == ref
    tmp, path = pso_done
    shutil.copytree(tmp / "out", tmp_path / "p")
    (tmp_path / "p" / "ptiny" / "checkpoint.npz").unlink()
    with pytest.raises(tune.TuneError, match="no checkpoint"):
        tune.run(tunespec.load(path), tmp_path / "p", resume=True, quiet=True)
    assert (tmp_path / "p" / "ptiny" / "best.json").is_file()
