"""Ver's one-call sweep (safety/sweep_kernels.py) against the numpy forms it replaces, bit for bit:
the oracle below is the former ``plan_sweep`` / ``fallback_parts`` (numpy cumsum, searchsorted,
linspace, cos / sin, column_stack, concatenate), an independent formulation of the same steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.safety.footprint import _swept_pairs, ego_poses_along_path, ego_rectangles
from synsimplex.safety.plan_verifier import FALLBACK_HEADING_STEP_RAD, fallback_parts, plan_sweep


def _fallback_numpy(poses, horizon_m, from_m, length_m, width_m, front_overhang_m):
    """The former fallback_parts (numpy)."""
    rest = float(horizon_m) - float(from_m)
    if not rest > 0.0:
        return np.empty((0, 8, 2))
    xy = poses[:, :2]
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T)))) if len(poses) > 1 else np.zeros(1)
    i = int(np.searchsorted(arc, from_m, side="right")) - 1
    i = min(max(i, 0), len(poses) - 1)
    j = min(i + 1, len(poses) - 1)
    span = arc[j] - arc[i]
    t = 0.0 if span <= 0.0 else min(max((from_m - arc[i]) / span, 0.0), 1.0)
    start = xy[i] + t * (xy[j] - xy[i])
    heading = float(poses[j, 2] if t > 0.0 else poses[i, 2])
    length, width = float(length_m), float(width_m)
    reach = rest + float(front_overhang_m) + length + width
    step = min(width / reach, FALLBACK_HEADING_STEP_RAD)
    n = int(math.ceil(abs(heading) / step - 1e-12)) + 1 if heading != 0.0 else 1
    grow = 0.0
    if n > 1:
        delta = abs(heading) / (n - 1)
        grow = (length + width) * delta / 2.0 + reach * delta * delta / 8.0
    psi = np.linspace(0.0, heading, n)
    begin = np.column_stack((np.full(n, start[0]), np.full(n, start[1]), psi))
    end = begin + np.column_stack((rest * np.cos(psi), rest * np.sin(psi), np.zeros(n)))
    both = ego_rectangles(np.concatenate([begin, end]), length + 2.0 * grow, width + 2.0 * grow,
                          float(front_overhang_m) + grow)
    return np.concatenate([both[:n], both[n:]], axis=1)


def _sweep_numpy(pts, horizon_m, step_m, length_m, width_m, front_overhang_m, fallback=None):
    """The former plan_sweep (numpy)."""
    poses = ego_poses_along_path(pts, horizon_m, step_m)
    pairs = _swept_pairs(poses, length_m, width_m, front_overhang_m)
    if fallback is None:
        return poses, pairs
    from_m, stop_m = fallback
    extra = _fallback_numpy(poses, min(stop_m, horizon_m), from_m, length_m, width_m, front_overhang_m)
    return poses, pairs if not len(extra) else np.concatenate([pairs if pairs.shape[1] == 8 else
                                                               np.concatenate([pairs, pairs], axis=1), extra])


def _same_or_same_error(got, want, *args):
    """got(*args) is want(*args) bit for bit, or both raise the same error type (a zero-width body:
    a zero heading step)."""
    try:
        expected = want(*args)
    except ZeroDivisionError:
        with pytest.raises(ZeroDivisionError):
            got(*args)
        return None
    actual = got(*args)
    if isinstance(expected, tuple):
        for a, b in zip(actual, expected):
            _same(a, b)
    else:
        _same(actual, expected)
    return expected


def _same(a, b):
    assert a.shape == b.shape
    assert a.tobytes() == b.tobytes()  # (bit for bit, signed zeros included)


def _path(headings, lengths):
    pts = [(0.0, 0.0)]
    h = 0.0
    for dh, length in zip(headings, lengths):
        h += dh
        pts.append((pts[-1][0] + length * math.cos(h), pts[-1][1] + length * math.sin(h)))
    return np.array(pts)


@settings(max_examples=400, deadline=None)
@given(
    headings=st.lists(st.one_of(st.floats(-0.5, 0.5), st.sampled_from([0.0, math.pi / 2, -math.pi / 2, 1e-9])),
                      min_size=0, max_size=6),
    seg=st.floats(0.0, 30.0),
    horizon=st.one_of(st.floats(0.0, 120.0), st.sampled_from([0.0, 0.5, 30.0])),
    step=st.sampled_from([0.25, 0.5, 1.0, 3.7]),
    body=st.tuples(st.floats(0.1, 6.0), st.one_of(st.just(0.0), st.floats(0.05, 3.0)), st.floats(0.0, 3.0)),
    fallback=st.one_of(st.none(), st.tuples(st.floats(0.0, 40.0), st.floats(0.0, 130.0)),
                       st.tuples(st.sampled_from([0.0, 0.5, 15.0]), st.sampled_from([0.0, 30.0]))),
)
def test_the_sweep_is_the_numpy_sweep_bit_for_bit(headings, seg, horizon, step, body, fallback):
    """Turns up to ±90° a vertex, zero-length and zero-width cases, a fallback begun on a vertex,
    beyond the horizon, at 0."""
    pts = _path(headings, [seg] * len(headings))
    length, width, oh = body
    _same_or_same_error(plan_sweep, _sweep_numpy, pts, horizon, step, length, width, oh, fallback)


@settings(max_examples=400, deadline=None)
@given(
    n=st.integers(1, 40),
    turn=st.one_of(st.floats(-1.6, 1.6), st.sampled_from([0.0, -0.0, math.pi / 2, -math.pi / 2, 1e-13, -3e-300])),
    rest=st.floats(-5.0, 90.0),
    frac=st.one_of(st.floats(0.0, 1.2), st.sampled_from([0.0, 0.5, 1.0])),
    body=st.tuples(st.floats(0.1, 6.0), st.one_of(st.just(0.0), st.floats(0.05, 3.0)), st.floats(0.0, 3.0)),
    seed=st.integers(0, 2**31 - 1),
)
def test_the_fallback_stops_are_the_numpy_ones_bit_for_bit(n, turn, rest, frac, body, seed):
    """Random poses (repeated points: zero spans), headings up to ±90° and beyond, tiny and signed-zero
    headings (one stop, the linspace's denormal branch), a start on a sample (frac × the arc)."""
    rng = np.random.default_rng(seed)
    xy = np.cumsum(rng.choice([0.0, 0.5, 1.0], size=(n, 2)) * rng.uniform(0.0, 2.0, (n, 2)), axis=0)
    poses = np.column_stack((xy, np.linspace(0.0, turn, n) * rng.uniform(0.5, 1.0, n)))
    poses[-1, 2] = turn
    arc = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if n > 1 else 0.0
    from_m = frac * arc if frac != 0.5 else float(np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T)))
                                                                 )[n // 2]) if n > 1 else 0.0
    length, width, oh = body
    _same_or_same_error(fallback_parts, _fallback_numpy, poses, from_m + rest, from_m, length, width, oh)


def test_a_wrong_kernel_fails_the_oracle():
    """The comparison has teeth: one heading sample fewer (the growth too small) is not the same."""
    poses = np.array([[0.0, 0.0, 0.3], [50.0, 15.0, 0.3]])
    got = fallback_parts(poses, 40.0, 0.0, 4.8, 2.0, 2.4)
    want = _fallback_numpy(poses, 40.0, 0.0, 4.8, 2.0, 2.4)
    _same(got, want)
    assert len(want) > 2
    with pytest.raises(AssertionError):
        _same(got[:-1], want)
    with pytest.raises(AssertionError):
        _same(fallback_parts(poses, 40.0, 0.0, 4.8, 2.0 + 1e-15, 2.4), want)
