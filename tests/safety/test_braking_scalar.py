"""D_b on a downhill in plain floats (braking._graded_ramp_float, issue 19's fourth pass) is the
same float as the numpy form it replaced on the layer's hot path (braking._graded_ramp) and as
the public braking_distance: in both branches (standstill after the ramp and inside it), with and
without a ramp."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.safety.braking import _db, _graded_ramp, _graded_ramp_float, braking_distance


def _cases(n: int = 20_000):
    rng = np.random.default_rng(19)
    for i in range(n):
        a = float(rng.uniform(0.5, 10.0))
        g = float(rng.uniform(1e-6, 0.95 * a))
        ramp = 0.0 if i % 7 == 0 else float(rng.uniform(1e-3, 1.5))
        # a third of the speeds small enough to stop inside the ramp
        v = float(rng.uniform(0.0, 0.6)) if i % 3 == 0 else float(rng.uniform(0.0, 45.0))
        yield v, a, ramp, g
    yield 0.0, 6.0, 0.3, 0.5
    yield 1e-300, 6.0, 0.3, 0.5


def test_float_form_equals_numpy_form_bit_for_bit():
    bad = [(v, a, r, g) for v, a, r, g in _cases() if _graded_ramp_float(v, a, r, g) != float(_graded_ramp(v, a, r, g))]
    assert not bad, f"{len(bad)} mismatches, first {bad[0]}"


def test_both_branches_are_exercised():
    # v1 = v + g·T − a·T/2 ≤ 0: standstill inside the ramp; > 0: after it
    signs = {(v + g * r - a * r / 2.0) > 0.0 for v, a, r, g in _cases(2_000) if r > 0.0}
    assert signs == {True, False}


@pytest.mark.parametrize("v", [0.0, 0.4, 5.0, 20.5, 33.3])
def test_db_on_a_downhill_equals_braking_distance(v):
    a, tau, ramp, g = 6.0, 0.27, 0.35, 0.42
    assert _db(v, a, tau, ramp, g) == float(braking_distance(v, a, tau, ramp, downhill_mps2=g))
    assert math.isfinite(_db(v, a, tau, ramp, g))


@pytest.mark.parametrize("v", [1e154, 1e200, 1.7e308])
def test_db_past_the_float_range_equals_braking_distance(v):
    # the float form's ** overflows (OverflowError) where numpy's gives inf: _db takes numpy's value
    a, tau, ramp, g = 6.0, 0.27, 0.35, 0.42
    with np.errstate(all="ignore"):
        want = float(braking_distance(v, a, tau, ramp, downhill_mps2=g))
        assert _db(v, a, tau, ramp, g) == want
