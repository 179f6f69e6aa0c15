"""TOML specs (mjxswarm.spec): line index and conversion errors."""
from __future__ import annotations

import pytest

from mjxswarm import spec
from mjxswarm.spec import SpecError


def test_spec_line_index_and_conversion():
    text = ('a = 1\n[t]\nx = 2\ninline = { p = 3, q = 4 }\n[[arr]]\nk = 5\n[[arr]]\nk = 6\n'
            'arr2 = [\n  { m = 1 },\n  { m = 2 },\n]\n')
    sp = spec.loads(text, "f.toml")
    assert sp.line_of(("a",)) == 1 and sp.line_of(("t", "x")) == 3
    assert sp.line_of(("t", "inline", "q")) == 4
    assert sp.line_of(("arr", 0, "k")) == 6 and sp.line_of(("arr", 1, "k")) == 8
    assert sp.line_of(("arr", 1, "arr2", 1, "m")) == 11
    assert sp.line_of(("t", "missing")) == 2
    with pytest.raises(SpecError) as e:
        with sp.converting(("t",)):
            raise ValueError("x=2 is out of range: allowed < 2")
    assert e.value.line == 3 and str(e.value).startswith("f.toml:3: t.x: x=2")
    assert isinstance(e.value, ValueError)
