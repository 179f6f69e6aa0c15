"""Output files (mjxswarm.io): atomic writes, manifests."""
from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
import pandas as pd
import pytest

from mjxswarm import io as mio


def test_atomic_writes_leave_whole_files_only(tmp_path):
    mio.atomic_write_text(tmp_path / "a" / "t.txt", "one")
    mio.atomic_write_text(tmp_path / "a" / "t.txt", "two")
    mio.atomic_write_json(tmp_path / "a" / "j.json", {"x": np.float32(1.5), "inf": math.inf})
    df = pd.DataFrame({"a": [1, 2]})
    mio.atomic_write_parquet(df, tmp_path / "a" / "d.parquet")
    assert (tmp_path / "a" / "t.txt").read_text() == "two"
    assert json.loads((tmp_path / "a" / "j.json").read_text()) == {"x": 1.5, "inf": math.inf}
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "a" / "d.parquet"), df)
    assert sorted(os.listdir(tmp_path / "a")) == ["d.parquet", "j.json", "t.txt"]

    class Boom(Exception):
        pass

    def bad(f):
        f.write(b"partial")
        raise Boom
    with pytest.raises(Boom):
        mio._atomic(tmp_path / "a" / "t.txt", bad)
    assert (tmp_path / "a" / "t.txt").read_text() == "two"       # old file intact
    assert sorted(os.listdir(tmp_path / "a")) == ["d.parquet", "j.json", "t.txt"]


def test_manifest_says_what_made_a_result():
    m = mio.manifest(extra_key=1)
    for k in ("version", "jax", "python", "platform", "devices", "git_revision", "created_utc"):
        assert k in m
    assert m["extra_key"] == 1 and m["devices"]


@pytest.mark.parametrize("signame, raised", [("SIGTERM", mio.Terminated),
                                              ("SIGINT", KeyboardInterrupt)])
def test_signal_swallowed_in_a_gc_callback_still_ends_the_command_without_a_traceback(
        signame, raised):
    """A SIGTERM's `Terminated` or a Ctrl-C's KeyboardInterrupt that lands inside a
    garbage-collector callback (JAX runs one) is swallowed by Python, which would print it
    as "Exception ignored ... Traceback" and, for Ctrl-C, run on. The command must still end
    with it at its next unit of work (`check_terminated`), or at the block's end, and print
    no traceback; other exceptions Python swallows still reach the hook in place before."""
    import gc
    import signal

    sig = getattr(signal, signame)
    seen, reported = [], []

    def callback(phase, info):
        if phase == "start" and not seen:
            seen.append(phase)
            os.kill(os.getpid(), sig)
            sum(range(1000))   # Python work inside the callback: the handler runs here

    class Broken:
        def __del__(self):
            raise ValueError("not a signal")

    old, old_int = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    old_hook = sys.unraisablehook
    signal.signal(signal.SIGINT, signal.default_int_handler)   # as in a terminal
    sys.unraisablehook = reported.append                         # what Python would print
    gc.callbacks.append(callback)
    try:
        with pytest.raises(raised):
            with mio.sigterm_raises():
                gc.collect()          # raised and swallowed in the callback
                assert seen == ["start"] and reported == []
                mio.check_terminated()
                pytest.fail("check_terminated did not raise")   # pragma: no cover
        seen.clear()
        with pytest.raises(raised):   # nothing checked: the block's end raises
            with mio.sigterm_raises():
                gc.collect()
        assert reported == []         # neither swallowed signal was printed
        with mio.sigterm_raises():    # no signal: nothing raised, state reset
            mio.check_terminated()
            Broken()                  # any other swallowed exception is still reported
        assert [type(r.exc_value) for r in reported] == [ValueError]
    finally:
        gc.callbacks.remove(callback)
        sys.unraisablehook = old_hook
        signal.signal(signal.SIGINT, old_int)
    assert signal.getsignal(signal.SIGTERM) == old   # the handler is put back
    assert sys.unraisablehook is old_hook


def test_plain_warnings_print_the_package_s_warnings_as_one_line():
    import warnings

    from mjxswarm import tables
    before = warnings.formatwarning
    with mio.plain_warnings():
        ours = warnings.formatwarning("too few runs", tables.SmallSampleWarning, "x.py", 3)
        other = warnings.formatwarning("old", DeprecationWarning, "x.py", 3, line="f()")
    assert ours == "\nwarning: too few runs\n"
    assert other.startswith("x.py:3: DeprecationWarning: old") and "f()" in other
    assert warnings.formatwarning is before


@pytest.mark.parametrize("signame, code, word", [("SIGINT", 130, "interrupted"),
                                                 ("SIGTERM", 143, "terminated")])
def test_short_command_lines_end_on_ctrl_c_and_sigterm_in_one_line(signame, code, word,
                                                                    capsys):
    """`io.one_line_on_signals` (the demo, compare, render and report command lines): a
    Ctrl-C or SIGTERM ends them with exit 130 / 143 and one line saying what is left, not
    a traceback or a kill."""
    import signal
    import time
    sig = getattr(signal, signame)
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)   # as in a terminal

    @mio.one_line_on_signals("nothing", "rerun it")
    def main(argv=None):
        os.kill(os.getpid(), sig)
        time.sleep(5)                                   # the signal lands here
        return 0                                        # pragma: no cover
    try:
        assert main([]) == code
    finally:
        signal.signal(signal.SIGINT, old_int)
    err = capsys.readouterr().err
    assert err.strip() == f"{word}: nothing; rerun it"


def test_the_short_command_lines_say_what_a_ctrl_c_leaves(monkeypatch, capsys):
    """Each of the demo, compare, render and report command lines, stopped by a Ctrl-C in
    its work: exit 130 and its own one line."""
    from mjxswarm import __main__ as demo, compare, render, report, results

    def stop(*a, **k):
        raise KeyboardInterrupt
    cases = [(demo, "compile_evaluate", ["--runs", "1", "--seconds", "0.64"],
              "the demo writes no files"),
             (results, "load", ["a", "b"], "an earlier figure of that name is left"),
             (render, "_episode_source", ["fig9a"], "an earlier file of that name is left"),
             (report, "write", ["somewhere"], "an earlier report.html is left")]
    for (where, name, argv, words), m in zip(cases, (demo, compare, render, report)):
        monkeypatch.setattr(where, name, stop)
        assert m.main(argv) == 130, m.__name__
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"interrupted: {words}") and "Traceback" not in err, err
        monkeypatch.undo()
