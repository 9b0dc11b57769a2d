"""FrameMonitor.__call__'s one-function path for the common frame (issue 19, fh9): the delta pass
from a known base only while the frame's FrameDelta still holds and names valid columns, else the
whole frame — each checked against the independent cell-by-cell oracle of
tests/lidar/test_health_oracle.py (``assert_agrees``), on a base the delta pass takes (no
obstacle: no cell of it can read "ground above the model")."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import synsimplex.lidar.health.monitor as monitor_module
from synsimplex.lidar.range_image import FrameDelta
from tests.lidar.test_health_oracle import _base, _derived, _must_row, assert_agrees


def _dead_beam(base):
    a, x = base.range_m.copy(), base.xyz.copy()
    r = _must_row(base.spec)
    a[r], x[r] = 0.0, 0.0
    return a, x


@pytest.fixture
def delta_calls(monkeypatch):
    """The results of every delta_pass call the monitor makes."""
    calls = []
    real = monitor_module.delta_pass
    monkeypatch.setattr(monitor_module, "delta_pass", lambda *args: calls.append(real(*args)) or calls[-1])
    return calls


def test_the_delta_pass_runs_from_a_known_base(delta_calls):
    """The premise of the tests below: a frame derived from this base takes the delta pass (on
    its second frame too: the base then known), with the oracle's numbers."""
    base = _base("carla-64", None)
    a, x = _dead_beam(base)
    whole = assert_agrees(replace(base, range_m=a.copy(), xyz=x.copy(), delta=None))
    assert whole.verdict == "dead_beam"
    for _ in range(2):
        assert assert_agrees(_derived(base, a.copy(), x.copy(), range(base.spec.n_cols))) == whole
    ok = assert_agrees(_derived(base, base.range_m.copy(), base.xyz.copy(), [0, 1]))
    assert ok.ok and delta_calls and all(c[0] >= 0 for c in delta_calls)


@pytest.mark.parametrize("how", ["writable arrays", "other arrays"])
def test_a_delta_that_no_longer_holds_is_not_followed(how):
    """A frame whose FrameDelta no longer describes it (its arrays made writable again, or a frame
    rebuilt around other arrays with the delta kept) is judged whole, though the delta claims no
    changed column: a dead beam the delta pass would never look at is seen (the mutant that drops
    the ``holds_for`` test reads the base's numbers and fails here)."""
    base = _base("carla-64", None)
    a, x = _dead_beam(base)
    whole = assert_agrees(replace(base, range_m=a.copy(), xyz=x.copy(), delta=None))
    assert whole.verdict == "dead_beam"
    frame = _derived(base, base.range_m.copy(), base.xyz.copy(), [])
    assert assert_agrees(frame).ok  # (the base's health: known to the monitor now)
    if how == "writable arrays":
        ra, xa = a.copy(), x.copy()
        frame = replace(base, range_m=ra, xyz=xa, delta=FrameDelta(base, np.zeros(0, dtype=np.int64), ra, xa))
    else:
        frame = replace(frame, range_m=a.copy(), xyz=x.copy())
    assert not frame.delta.holds_for(frame)
    assert assert_agrees(frame) == whole


@pytest.mark.parametrize("cols", [[3, 1000], [3, 3], [4, 3], [-1, 3]])
def test_invalid_delta_columns_from_a_known_base_take_the_full_pass(cols, delta_calls):
    """A FrameDelta from a base the delta pass takes, whose column list is out of range, repeated
    or unsorted: delta_pass refuses it (valid cells −1) and the whole frame is judged (the mutant
    that keeps delta_pass's refusal as the numbers fails here)."""
    base = _base("carla-64", None)
    a, x = _dead_beam(base)
    whole = assert_agrees(replace(base, range_m=a.copy(), xyz=x.copy(), delta=None))
    assert assert_agrees(_derived(base, base.range_m.copy(), base.xyz.copy(), [3])).ok  # (the base now known)
    frame = _derived(base, a.copy(), x.copy(), [3])
    frame = replace(frame, delta=FrameDelta(base, np.asarray(cols, dtype=np.int64), frame.range_m, frame.xyz))
    assert frame.delta.holds_for(frame)
    assert assert_agrees(frame) == whole
    assert any(c[0] < 0 for c in delta_calls)  # (the refusal happened: the case is exercised)
