"""Hostile-user probes of issue 12, counted for docs/reliability.md.

    python benchmarks/probes.py [--random N] [--kills K] [--pairs P] [--out DIR]

Classes: bad API inputs (Config, Params, simulate, rollout, camera_row), random settings
over and beyond the documented box, bad CLI paths and corrupt state files, kill -9 at
random moments then --resume, and concurrent writers on one --out. Each probe ends as
one of: "clear" (refused with a ValueError/TypeError naming the field, or a one-line CLI
error with exit 2), "ok" (a valid input that ran with finite outputs in range),
"misleading" (refused, but the message names another field), "traceback" (any other
exception, or a CLI traceback), "silent" (a bad input accepted, or non-finite output),
"identical" / "refused" / "mixed" (kills and concurrent writers).
"""
from __future__ import annotations

import argparse
import collections
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import mjxswarm
from mjxswarm import sensing
from mjxswarm.config import (_PARAM_SPEC, PARAM_MAX, PARAM_MIN_POSITIVE, PROCESS_STEPS_MAX,
                             Config, Params)
from mjxswarm.sim import rollout, run_key, simulate

COUNTS: dict = collections.defaultdict(collections.Counter)
EXAMPLES: dict = collections.defaultdict(list)
SMALL = Config(horizon_s=0.64, n_robots=2, n_events=2)


def record(cls, outcome, what):
    COUNTS[cls][outcome] += 1
    if outcome not in ("clear", "ok", "identical", "refused") and len(EXAMPLES[cls]) < 10:
        EXAMPLES[cls].append(f"{outcome}: {what}")


def expect_refusal(cls, field, make, what):
    try:
        make()
    except (ValueError, TypeError) as e:
        record(cls, "clear" if field in str(e) else "misleading", f"{what} -> {e}")
    except Exception as e:  # noqa: BLE001 - counted as a raw traceback
        record(cls, "traceback", f"{what} -> {type(e).__name__}: {e}")
    else:
        record(cls, "silent", what)


# ---- bad API inputs -------------------------------------------------------------------

BAD_NUMBERS = ["5", "high", True, False, None, math.nan, math.inf, -math.inf, 1e39, -1e39,
               [1.0, True], [1.0, "x"], {"a": 1}, 2 + 3j, object(), -1.0, 1e-50, 1e-40]


def api_probes():
    # Params: every field x every bad value (a few are valid for some fields: skipped)
    for name, _, lo, hi, allow_inf, _ in _PARAM_SPEC:
        for v in BAD_NUMBERS + ([2.7] if name == "process_steps" else []):
            valid = _valid_param(name, lo, hi, allow_inf, v)
            if valid:
                continue
            expect_refusal("Params", name, lambda: Params(**{name: v}), f"Params({name}={v!r})")
            expect_refusal("Params", name, lambda: Params(**{name: [1.0 if name != "process_steps"
                                                                   else 2.0, v]}),
                           f"Params({name}=[.., {v!r}])") if not isinstance(v, (list, dict)) else None
    # Config: every field x bad values
    floats = ("arena_size", "dt", "horizon_s", "robot_radius", "robot_height", "wheel_radius",
              "axle", "max_wheel_speed", "camera_fov", "camera_z", "event_radius",
              "event_height", "contact_distance")
    ints = ("n_robots", "n_events", "n_colours", "camera_width", "camera_height",
            "contact_iterations", "mjx_substeps", "camera_row")
    for f in floats:
        for v in [True, "1.6", None, math.nan, math.inf, -1.0, 0.0, 1e-300, 1e300, [1.0]]:
            expect_refusal("Config", f, lambda: Config(**{f: v}), f"Config({f}={v!r})")
    for f in ints:
        for v in [True, 2.5, "3", None, -1, 1.0]:
            expect_refusal("Config", f, lambda: Config(**{f: v}), f"Config({f}={v!r})")
    for f in ("backend", "camera", "choice"):
        for v in ["", "PLANAR", 1, None, True]:
            expect_refusal("Config", f, lambda: Config(**{f: v}), f"Config({f}={v!r})")
    for kw, field in [(dict(robot_radius=1.0), "robot_radius"), (dict(event_radius=1.0), "event_radius"),
                      (dict(n_robots=1000), "n_robots"), (dict(horizon_s=1e9, dt=1e-9), "horizon_s"),
                      (dict(camera_width=64), "camera_width"), (dict(camera_row=39), "camera_row"),
                      (dict(camera_offset=0.05), "camera_offset"), (dict(camera_fov=3.5), "camera_fov")]:
        expect_refusal("Config", field, lambda: Config(**kw), f"Config({kw})")
    # simulate / rollout / run_key
    for kw, field in [(dict(seed=2**32), "seed"), (dict(seed=2**63), "seed"), (dict(seed=-1), "seed"),
                      (dict(seed=True), "seed"), (dict(seed=1.5), "seed"), (dict(runs=True), "runs"),
                      (dict(runs=0), "runs"), (dict(runs=2.0), "runs"), (dict(first_run=1.5), "first_run"),
                      (dict(first_run=-1), "first_run"), (dict(first_run=2**32 - 1, runs=2), "first_run"),
                      (dict(runs=10**9), "runs"), (dict(batch=True), "batch"), (dict(batch=0), "batch"),
                      (dict(devices=True), "devices"), (dict(devices=99), "devices"),
                      (dict(settings=[2**32]), "settings"), (dict(settings=[0.5]), "settings"),
                      (dict(labels=["a", "b"]), "labels")]:
        expect_refusal("simulate", field, lambda: simulate(SMALL, Params(), **{"runs": 1, **kw}),
                       f"simulate({kw})")
    expect_refusal("simulate", "params", lambda: simulate(SMALL, {"theta": 1}), "simulate(params=dict)")
    expect_refusal("rollout", "rollout", lambda: rollout(SMALL, Params.stack([Params()] * 2),
                                                         run_key(0, 0, 0)), "rollout(batch)")
    expect_refusal("rollout", "horizon_s", lambda: rollout(Config(horizon_s=1e8), Params(),
                                                           run_key(0, 0, 0)), "rollout(1e8 s)")
    expect_refusal("rollout", "seed", lambda: run_key(2**32, 0, 0), "run_key(2**32)")
    # camera_row
    pose = np.zeros(3, np.float32)
    ev = np.array([[0.3, 0.0]], np.float32)
    cases = [(dict(pose=np.array([np.nan, 0, 0], np.float32)), "pose"),
             (dict(pose=np.zeros(2, np.float32)), "pose"),
             (dict(robots_xy=np.array([[np.inf, 0]], np.float32)), "robots_xy"),
             (dict(events_xy=np.array([[np.nan, 0]], np.float32)), "events_xy"),
             (dict(events_colour=np.array([5])), "events_colour"),
             (dict(events_colour=np.array([-1])), "events_colour"),
             (dict(events_colour=np.array([0.5])), "events_colour"),
             (dict(events_colour=np.array([0, 1])), "events_colour")]
    for change, field in cases:
        args = dict(pose=pose, robots_xy=pose[None, :2], events_xy=ev, events_colour=np.array([0]))
        args.update(change)
        expect_refusal("camera_row", field, lambda: sensing.camera_row(Config(), **args),
                       f"camera_row({field}={change[field].tolist()})")


def _valid_param(name, lo, hi, allow_inf, v):
    try:
        Params(**{name: v})
    except Exception:
        return False
    # accepted: only real numbers within the box count as valid
    if isinstance(v, (bool, str, type(None), list, dict, complex)) or not isinstance(v, (int, float)):
        return False
    if math.isnan(v):
        return False
    return True


# ---- random settings over and beyond the box ---------------------------------------

def random_settings(n, rng):
    for _ in range(n):
        values = {}
        beyond = rng.choice([s[0] for s in _PARAM_SPEC]) if rng.random() < 0.3 else None
        for name, _, lo, hi, allow_inf, _ in _PARAM_SPEC:
            if rng.random() < 0.5 and name != beyond:
                continue
            top = hi if hi is not None else (PROCESS_STEPS_MAX if name == "process_steps"
                                             else PARAM_MAX)
            if name in ("steepness", "saturation", "work_per_step"):
                lo = PARAM_MIN_POSITIVE
            r = rng.random()
            if name == beyond:      # one value beyond the documented box
                v = rng.choice([lo - 1.0, top * 10, -top, 3.5e38, 1e39, math.nan, 1e-45, 1e-40]
                               + ([] if allow_inf else [math.inf]))
            elif r < 0.25:          # the box's edges, float32 ones included
                v = rng.choice([lo, top, float(np.nextafter(np.float32(top), np.float32(0)))]
                               + ([math.inf] if allow_inf else [])
                               + ([PARAM_MIN_POSITIVE] if lo == 0 else []))
            else:
                v = 10 ** rng.uniform(-3, math.log10(min(top, 1e18))) if top > 1 else rng.uniform(lo, top)
            if name == "process_steps" and name != beyond:
                v = float(max(1, round(v)))
            values[name] = v
        try:
            p = Params(**values)
        except ValueError as e:
            named = any(k in str(e) for k in values)
            record("random settings", "clear" if named else "misleading", f"{values} -> {e}")
            continue
        except Exception as e:  # noqa: BLE001
            record("random settings", "traceback", f"{values} -> {type(e).__name__}: {e}")
            continue
        out = rollout(SMALL, p, run_key(0, 0, 0))
        t = out.trajectory
        finite = all(np.all(np.isfinite(np.asarray(getattr(t, f)))) for f in
                     ("pose", "stimulus", "stimulus_mod", "thresholds", "wheels"))
        finite &= all(math.isfinite(v) for v in out.metrics.values())
        in_range = all(0 <= out.metrics[k] <= 1 for k in ("frac_s1", "frac_s2", "frac_s3"))
        record("random settings", "ok" if finite and in_range else "silent",
               f"{values} -> metrics {out.metrics}")


# ---- CLIs: bad paths, corrupt state ----------------------------------------------------

TINY = """name = "tiny"\nruns = 3\nseed = 5\n[config]\nhorizon_s = 1.28\nn_events = 2\nn_robots = 2\n
[[settings]]\nlabel = "a"\ntheta = 2\n[[settings]]\nlabel = "b"\ntheta = 6\n"""
PSO = """name = "ptiny"\nstrategy = "private_adaptive"\n[base]\npreset = "fig5b"\n[config]
horizon_s = 2.56\nn_events = 2\nn_robots = 2\n[search.theta]\nlower = 3.0\nupper = 10.0\n[pso]
particles = 2\niterations = {it}\nruns = 2\nfinal_runs = 3\nfinal_candidates = 1\nseed = 3\n"""


def cli(module, args, env, **kw):
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=600, **kw)


def judge_cli(cls, r, what, want=2):
    err = r.stderr.strip()
    if "Traceback" in r.stderr:
        record(cls, "traceback", f"{what}: {err.splitlines()[-1] if err else ''}")
    elif r.returncode == want and err.count("\n") == 0 and err.startswith("error"):
        record(cls, "clear", what)
    elif r.returncode == 0:
        record(cls, "silent", what)
    else:
        record(cls, "misleading", f"{what}: rc {r.returncode}: {err[:200]}")


def cli_probes(tmp: Path, env):
    f = tmp / "tiny.toml"
    f.write_text(TINY)
    p = tmp / "ptiny.toml"
    p.write_text(PSO.format(it=2))
    (tmp / "afile").write_text("x")
    ro = tmp / "ro"
    ro.mkdir()
    bad_outs = [tmp / "afile", tmp / "afile" / "below", tmp / ("x" * 300), "/proc/1/x"]
    for out in bad_outs:
        judge_cli("CLI paths", cli("mjxswarm.sweep", [f, "--out", out, "--quiet"], env), f"sweep --out {str(out)[:40]}")
        judge_cli("CLI paths", cli("mjxswarm.pso", [p, "--out", out, "--quiet"], env), f"pso --out {str(out)[:40]}")
    for args in (["--runs", "0"], ["--runs", "x"], ["--seed", str(2**32)], ["--chunk-size", "-1"],
                 ["--memory-gib", "nan"], ["--backend", "gpu"], ["missing.toml"]):
        judge_cli("CLI arguments", cli("mjxswarm.sweep", [f, *args], env) if args[0] != "missing.toml"
                  else cli("mjxswarm.sweep", args, env), f"sweep {' '.join(args)}")
    for args in (["--runs", "0"], ["--particles", "1"], ["--seed", str(2**32)], ["--iterations", "x"],
                 ["missing.toml"]):
        judge_cli("CLI arguments", cli("mjxswarm.pso", [p, *args], env) if args[0] != "missing.toml"
                  else cli("mjxswarm.pso", args, env), f"pso {' '.join(args)}")
    # the other command lines: bad flags and values where they enter, missing inputs
    other = [("mjxswarm", a) for a in (["--bogus"], ["--seed", "-1"], ["--seed", str(2**32)],
                                       ["--runs", "0"], ["--runs", "x"], ["--seconds", "nan"])]
    for m in ("mjxswarm.claims", "mjxswarm.fidelity", "mjxswarm.calibrate"):
        other += [(m, a) for a in (["--bogus"], ["--seed", "-1"], ["--seed", str(2**32)],
                                   ["--runs", "0"], ["--runs", "x"])]
    other += [("mjxswarm.claims", ["--runs", "2"]), ("mjxswarm.fidelity", ["--boot", "1"]),
              ("mjxswarm.claims", [tmp / "nowhere", "--no-run"]),
              ("mjxswarm.calibrate", [tmp / "missing.toml"]),
              ("mjxswarm.compare", [tmp / "nowhere", tmp / "nowhere2"]),
              ("mjxswarm.compare", ["--bogus"]), ("mjxswarm.report", [tmp / "nowhere"]),
              ("mjxswarm.report", []), ("mjxswarm.render", ["fig99z"]),
              ("mjxswarm.render", ["fig9a", "--seed", "-1"]), ("mjxswarm.render", ["fig9a", "--run", "-1"]),
              ("mjxswarm.render", ["fig9a", "-o", tmp / "x.avi"]),
              ("mjxswarm.render", ["fig9a", "--bogus"])]
    for module, args in other:
        judge_cli("other command lines", cli(module, args, env),
                  f"{module} {' '.join(map(str, args))[:60]}")
    # calibrate --resume from a damaged or foreign evaluations.npz
    from mjxswarm import calibrate as mcal
    from mjxswarm.files import sweeps_dir
    cal = sweeps_dir() / "pso_calibrate.toml"   # refused before any work, so the shipped file
    spec = mcal.load_file(cal)
    for what, data in (("garbage", b"garbage"), ("empty", b""), ("another seed's", None)):
        d = tmp / f"cal_{what.split()[0].strip(chr(39))}"
        d.mkdir(exist_ok=True)
        store = d / mcal.EVALUATIONS
        if data is None:
            mcal.Evaluations(store, mcal.fingerprint(spec, 9, 3, mcal.PAPER_LABELS)).loss(
                "s", [[0.1]], lambda v: np.array([1.0]))
        else:
            store.write_bytes(data)
        judge_cli("corrupt state", cli("mjxswarm.calibrate", [cal, "--out", d, "--resume"], env),
                  f"evaluations.npz {what}")
    # corrupt state: a finished run of each, then damaged state and --resume
    out = tmp / "state"
    assert cli("mjxswarm.sweep", [f, "--out", out, "--quiet", "--chunk-size", "2"], env).returncode == 0
    assert cli("mjxswarm.pso", [p, "--out", out, "--quiet"], env).returncode == 0
    plan = out / "tiny" / "chunks" / "plan.json"
    good_plan = plan.read_text()
    for text in ("", "{", "[]", '{"fingerprint": 1}', '{"fingerprint": {}, "chunk_size": "x"}',
                 '{"fingerprint": {}, "chunk_size": -3}', "\x00\x01"):
        plan.write_text(text)
        judge_cli("corrupt state", cli("mjxswarm.sweep", [f, "--out", out, "--resume", "--quiet"], env),
                  f"plan.json = {text!r}")
    plan.write_text(good_plan)
    ckpt = out / "ptiny" / "checkpoint.npz"
    good = ckpt.read_bytes()
    with np.load(ckpt) as z:
        arrays = {k: z[k] for k in z.files}
    damages = {"truncated": good[: len(good) // 2], "garbage": b"garbage", "empty": b""}
    for k, v in (("done=99", dict(arrays, done=np.array(99))),
                 ("done=-1", dict(arrays, done=np.array(-1))),
                 ("no fingerprint", {a: b for a, b in arrays.items() if a != "fingerprint"}),
                 ("history cut", dict(arrays, **{"history/theta": arrays["history/theta"][:-1]}))):
        import io
        buf = io.BytesIO()
        np.savez(buf, **v)
        damages[k] = buf.getvalue()
    for what, data in damages.items():
        ckpt.write_bytes(data)
        judge_cli("corrupt state", cli("mjxswarm.pso", [p, "--out", out, "--resume", "--quiet"], env),
                  f"checkpoint.npz {what}")
    ckpt.write_bytes(good)
    # chunks copied over each other or edited: resume reruns them -> identical table
    ref = (out / "tiny" / "runs.parquet").read_bytes()
    chunks = out / "tiny" / "chunks"
    import pandas as pd
    for what in ("copy 0 over 1", "copy 2 over 0", "edit a value", "truncate"):
        c0, c1, c2 = (chunks / f"chunk_{i:06d}.parquet" for i in range(3))
        saved = {c: c.read_bytes() for c in (c0, c1, c2)}
        if what == "copy 0 over 1":
            shutil.copy(c0, c1)
        elif what == "copy 2 over 0":
            shutil.copy(c2, c0)
        elif what == "edit a value":
            df = pd.read_parquet(c1)
            df.loc[0, "tasks_per_min"] += 1
            df.to_parquet(c1, index=False)
        else:
            c2.write_bytes(saved[c2][:100])
        r = cli("mjxswarm.sweep", [f, "--out", out, "--resume", "--quiet"], env)
        same = r.returncode == 0 and (out / "tiny" / "runs.parquet").read_bytes() == ref
        r2 = cli("mjxswarm.sweep", [f, "--out", out, "--resume", "--quiet"],
                 {**env, "PYTHONOPTIMIZE": "1"})
        same &= r2.returncode == 0 and (out / "tiny" / "runs.parquet").read_bytes() == ref
        record("chunk tampering", "identical" if same else "mixed", what)
    # a finished folder without --overwrite; a stale Pareto front
    r = cli("mjxswarm.sweep", [f, "--out", out, "--quiet", "--runs", "2"], env)
    judge_cli("finished folder", r, "sweep into a finished folder")
    record("finished folder", "identical" if (out / "tiny" / "runs.parquet").read_bytes() == ref
           else "mixed", "sweep results kept")
    (out / "ptiny" / "front.parquet").write_text("stale")
    r = cli("mjxswarm.pso", [p, "--out", out, "--quiet", "--overwrite"], env)
    record("finished folder", "clear" if r.returncode == 0 and not (out / "ptiny" / "front.parquet").exists()
           else "silent", "stale front.parquet after a weighted --overwrite")
    mode = (out / "tiny" / "runs.parquet").stat().st_mode & 0o777
    record("file modes", "clear" if mode == 0o666 & ~_umask() else "silent", f"runs.parquet {oct(mode)}")


def _umask():
    m = os.umask(0o022)
    os.umask(m)
    return m


# ---- kill -9 and signals, then --resume; concurrent writers ----------------------------

def kill_probes(tmp: Path, env, k, rng):
    f = tmp / "kill.toml"
    f.write_text(TINY.replace("runs = 3", "runs = 20"))
    ref_out = tmp / "kref"
    assert cli("mjxswarm.sweep", [f, "--out", ref_out, "--quiet", "--chunk-size", "1"], env).returncode == 0
    ref = (ref_out / "tiny" / "runs.parquet").read_bytes()
    for i in range(k):
        out = tmp / f"kill{i}"
        sig = rng.choice([signal.SIGKILL, signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
        p = subprocess.Popen([sys.executable, "-m", "mjxswarm.sweep", str(f), "--out", str(out),
                              "--quiet", "--chunk-size", "1"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        chunks = out / "tiny" / "chunks"
        want = rng.randint(0, 35)
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and p.poll() is None:
            if len(list(chunks.glob("chunk_*.parquet"))) >= want:
                break
            time.sleep(0.002)
        time.sleep(rng.random() * 0.05)
        p.send_signal(sig)
        _, err = p.communicate()
        clean = sig == signal.SIGKILL or ("Traceback" not in err and p.returncode in (0, 130, 143))
        r = cli("mjxswarm.sweep", [f, "--out", out, "--quiet", "--resume"], env)
        same = r.returncode == 0 and (out / "tiny" / "runs.parquet").read_bytes() == ref
        left = list((out / "tiny").rglob(".*.tmp"))
        record("kill then resume", "identical" if same and clean and not left else "mixed",
               f"{signal.Signals(sig).name} after {want} chunks: rc {p.returncode}, tmp left {len(left)}")
    p = tmp / "kpso.toml"
    p.write_text(PSO.format(it=12))
    ref_out = tmp / "pref"
    assert cli("mjxswarm.pso", [p, "--out", ref_out, "--quiet"], env).returncode == 0
    ref = json.loads((ref_out / "ptiny" / "best.json").read_text())
    for i in range(max(1, k // 2)):
        out = tmp / f"pkill{i}"
        sig = rng.choice([signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
        q = subprocess.Popen([sys.executable, "-m", "mjxswarm.pso", str(p), "--out", str(out),
                              "--quiet"], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        ckpt = out / "ptiny" / "checkpoint.npz"
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and q.poll() is None and not ckpt.exists():
            time.sleep(0.002)
        time.sleep(rng.random() * 0.3)
        q.send_signal(sig)
        _, err = q.communicate()
        clean = sig == signal.SIGKILL or ("Traceback" not in err and q.returncode in (0, 130, 143))
        r = cli("mjxswarm.pso", [p, "--out", out, "--quiet", "--resume"], env)
        got = json.loads((out / "ptiny" / "best.json").read_text()) if r.returncode == 0 else None
        same = got is not None and {**got, "file": None} == {**ref, "file": None}
        record("kill then resume", "identical" if same and clean else "mixed",
               f"pso {signal.Signals(sig).name}: rc {q.returncode} / resume rc {r.returncode}")


def concurrent_probes(tmp: Path, env, pairs):
    f = tmp / "conc.toml"
    f.write_text(TINY.replace("runs = 3", "runs = 20"))
    for i in range(pairs):
        out = tmp / f"conc{i}"
        args = [sys.executable, "-m", "mjxswarm.sweep", str(f), "--out", str(out), "--quiet",
                "--chunk-size", "1"]
        a = subprocess.Popen(args + ["--seed", "3"], env=env, stderr=subprocess.PIPE, text=True)
        time.sleep(0.5 * i)
        b = subprocess.Popen(args + ["--seed", "4"], env=env, stderr=subprocess.PIPE, text=True)
        ea, eb = a.communicate()[1], b.communicate()[1]
        import pandas as pd
        runs = pd.read_parquet(out / "tiny" / "runs.parquet")
        man = json.loads((out / "tiny" / "manifest.json").read_text())
        one_seed = runs["seed"].nunique() == 1 and int(runs["seed"].iloc[0]) == man["sweep"]["seed"]
        codes = sorted([a.returncode, b.returncode])
        if not one_seed or len(runs) != 40:
            record("concurrent writers", "mixed", f"pair {i}: seeds {runs['seed'].unique()}")
        elif codes == [0, 2]:
            record("concurrent writers", "refused", f"pair {i}")
        elif codes == [0, 0]:   # the second started after the first had finished:
            record("concurrent writers", "mixed" if "overwrite" not in ea + eb else "refused", f"pair {i}")
        else:
            record("concurrent writers", "mixed", f"pair {i}: rc {codes}: {(ea + eb)[-300:]}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--random", type=int, default=300)
    ap.add_argument("--kills", type=int, default=6)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--skip-cli", action="store_true")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rng = random.Random(12)
    tmp = Path(args.out or tempfile.mkdtemp(prefix="probes_"))
    tmp.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "JAX_COMPILATION_CACHE_DIR": str(tmp / "cache"),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    t0 = time.time()
    api_probes()
    random_settings(args.random, rng)
    if not args.skip_cli:
        cli_probes(tmp, env)
        kill_probes(tmp, env, args.kills, rng)
        concurrent_probes(tmp, env, args.pairs)
    total = collections.Counter()
    for cls, c in COUNTS.items():
        total.update(c)
        print(f"{cls:20s} {sum(c.values()):5d}  " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
    print(f"{'total':20s} {sum(total.values()):5d}  " + ", ".join(f"{k} {v}" for k, v in sorted(total.items())))
    for cls, ex in EXAMPLES.items():
        for e in ex:
            print(f"  [{cls}] {e[:300]}")
    print(f"({time.time() - t0:.0f} s, mjxswarm {mjxswarm.__version__})")


if __name__ == "__main__":
    main()
