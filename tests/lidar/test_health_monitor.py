"""One FrameMonitor judging a run of frames (issue 19, sixth pass): what it carries from frame to
frame — the last FrameHealth, its drop-count dict, the verdicts of healthy counts, the FrameDelta
base's compact copies, the one kernel call — never changes a verdict. Each frame's FrameHealth is
the one a fresh monitor gives (``repr``: every field, the drop counts in their order) and the
independent oracle's (tests/lidar/test_health_oracle.py).

Mutants tried, each failing here: the verdict cache keyed on (valid cells, dark run) without the
"no noise above the limit" condition (the noisy frame after a healthy one with the same counts
reads "ok"); the base's bits copied in cell order beside its returns in column-walk order (the
unchanged cells of a delta take another cell's judgement: the oracle disagrees); the last FrameHealth reused without comparing the drop counts' order;
the beam faults kept per number of failing beams instead of per counts (seventh pass: the second dead beam's frame
names the first one's row).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import synsimplex.lidar.health.monitor as monitor_module
from synsimplex.lidar.health import FrameMonitor
from tests.lidar.test_health_oracle import _base, _changed_columns, _derived, _must_row, _noisy, assert_agrees


def _with_noise(base, columns, sigma_m, seed):
    """The base with Gaussian range noise σ = ``sigma_m`` on the returns of ``columns`` (the same
    cells stay valid: the counts do not move, the noise estimate does)."""
    a, x = base.range_m.copy(), base.xyz.copy()
    noise = np.random.default_rng(seed).normal(0.0, sigma_m, a.shape).astype(np.float32)
    cols = np.asarray(columns)
    a[:, cols] = np.where(a[:, cols] > 0, a[:, cols] + np.abs(noise[:, cols]), 0.0)
    return a, x


def _frames(base):
    """Whole and derived frames: healthy, noisy with the same counts, back, other drop counts
    (and their order), a dead beam, a delta over every column (the full pass inside the delta
    pass), and one claiming unchanged columns (the base's judgement of their cells kept)."""
    n_cols = base.spec.n_cols
    ahead = [c % n_cols for c in range(-40, 41)]
    out = []
    for sigma, seed in ((0.002, 1), (0.4, 2), (0.002, 3), (0.003, 4), (0.5, 5)):
        a, x = _with_noise(base, ahead, sigma, seed)
        out.append(_derived(base, a, x, sorted(_changed_columns(base, a, x))))
        out.append(replace(base, range_m=a.copy(), xyz=x.copy(), delta=None))
    last = out[0]
    out.append(replace(last, dropped={**last.dropped, "too_close": 3}))
    out.append(replace(last, dropped=dict(reversed(list(last.dropped.items())))))
    out.append(last)
    a, x = _noisy(base)
    out.append(_derived(base, a, x, range(n_cols)))
    dead = base.range_m.copy(), base.xyz.copy()
    row = _must_row(base.spec)
    dead[0][row], dead[1][row] = 0.0, 0.0
    out.append(_derived(base, *dead, range(n_cols)))
    few = base.range_m.copy(), base.xyz.copy()
    few[0][row - 1:row + 1, 0] = 0.0
    out.append(_derived(base, *few, sorted(ahead[30:51])))  # a delta claiming unchanged columns: the base's bits kept
    out.append(out[0])
    return out


def _holey(base):
    """The base with 5 % of its returns missing (cells of unequal bits: a misplaced one shows)."""
    a, x = base.range_m.copy(), base.xyz.copy()
    gone = np.random.default_rng(7).random(a.shape) < 0.05
    a[gone], x[gone] = 0.0, 0.0
    return replace(base, range_m=a, xyz=x)


@pytest.mark.parametrize("spec_name, box_x, holes", [("carla-64", None, False), ("carla-64", None, True),
                                                     ("carla-64", 20.0, False), ("small", 8.0, False)])
def test_one_monitor_over_a_run_of_frames_gives_each_frames_own_health(spec_name, box_x, holes):
    base = _base(spec_name, box_x)
    base = _holey(base) if holes else base
    frames = _frames(base)
    for ground in (None, np.ones(base.range_m.shape, dtype=bool)):
        monitor = FrameMonitor(base.spec)
        verdicts = set()
        for frame in frames:
            got = monitor(frame, ground)
            fresh = FrameMonitor(base.spec)(replace(frame, delta=None), ground)
            assert repr(got) == repr(fresh), (got.reason, fresh.reason)
            assert assert_agrees(frame, ground) == got
            verdicts.add(got.verdict)
        assert {"ok", "noisy"} <= verdicts  # (not vacuous: the cache must tell them apart)


def test_a_delta_over_most_cells_is_one_kernel_call(monkeypatch):
    """A derived frame whose delta covers every column: delta_pass runs the full pass itself (no
    second kernel call from Python), with the whole frame's numbers."""
    base = _base("carla-64", None)  # (a base with a box reads "ground above the model" under an all-ground mask)
    a, x = _noisy(base)
    frame = _derived(base, a, x, range(base.spec.n_cols))
    monitor = FrameMonitor(base.spec)
    monitor(frame)  # (the base's state is made here, by a full pass of the base)
    calls = []
    real = monitor_module.frame_pass
    monkeypatch.setattr(monitor_module, "frame_pass", lambda *args: calls.append(1) or real(*args))
    got = monitor(frame)
    assert not calls
    assert repr(got) == repr(FrameMonitor(base.spec)(replace(frame, delta=None)))
    assert got == assert_agrees(frame)


def test_frames_failing_in_other_beams_get_their_own_faults():
    """Two frames each with one dead must-hit beam, another beam each (the same number of failing
    beams), then the first again: each FrameHealth is a fresh monitor's (the beam faults and their
    reason are kept per the kernel's per-beam counts, seventh pass), naming its own beam's row."""
    base = _base("carla-64", None)
    row = _must_row(base.spec)
    frames = []
    for dead in (row, row + 1, row):
        a, x = base.range_m.copy(), base.xyz.copy()
        a[dead], x[dead] = 0.0, 0.0
        frames.append(_derived(base, a, x, range(base.spec.n_cols)))
    monitor = FrameMonitor(base.spec)
    got = [monitor(f) for f in frames]
    for f, h, dead in zip(frames, got, (row, row + 1, row)):
        assert repr(h) == repr(FrameMonitor(base.spec)(replace(f, delta=None)))
        assert h.verdict == "dead_beam" and [b.row for b in h.beam_faults] == [dead], h.reason
    assert got[0].reason != got[1].reason
