"""The planner's path samples from one numba pass (issue 19, eighth pass: the loop).

``planner._hermite_path`` leaves the sample positions to numpy and computes the blend — its plain
arithmetic, the cube and the heading's arctan, those two through libm — in ``_hermite_blend_kernel``. The
oracle is the path law written as plain numpy expressions with ``math.pow`` / ``math.atan`` per
element (``tests/mission/test_planner.py``'s reference, every power recomputed per term): the
samples, headings, polyline and length must be the same floats, byte for byte, over random poses,
on both sides of the blend's end and at signed zeros.

Mutants this catches (each tried by hand): ``u**3`` as ``u * u * u`` (another rounding); ``e``
with ``h10 * (l_lc * -m)``, ``y`` as ``c + (m x + e)``, ``3u² − 4u + 1`` as ``1 + 3u² − 4u``
(other associations). Equivalent, so not caught: the end test ``x < l_lc`` as ``<=`` and the
masked derivative as a plain 0.0 (past the blend u = 1, where both derivative terms are zeros
already and ``m + de`` is ``m`` for either sign).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.mission.planner import _hermite_path
from tests.mission.test_planner import _reference_hermite_path

_signed = st.one_of(st.sampled_from([0.0, -0.0]), st.floats(-6.0, 6.0, allow_nan=False))


def _assert_law(length, step, c, m, l_lc):
    want_xy, want_heads = _reference_hermite_path(length, step, c, m, l_lc)
    got = _hermite_path.__wrapped__(length, step, c, m, l_lc, math.copysign(1.0, c), math.copysign(1.0, m))
    assert got.xy.tobytes() == want_xy.tobytes()
    assert got.headings.tobytes() == want_heads.tobytes()
    assert got.polyline == tuple((float(px), float(py)) for px, py in want_xy)
    assert got.length_m == (float(np.hypot(*(want_xy[-1] - want_xy[0]))) if len(want_xy) > 1 else 0.0)


@settings(max_examples=300, deadline=None)
@given(length=st.floats(0.0, 150.0), step=st.sampled_from([0.5, 1.0, 2.0, 2.5]), c=_signed,
       m=st.one_of(st.sampled_from([0.0, -0.0]), st.floats(-0.3, 0.3)), l_lc=st.floats(0.5, 160.0))
def test_path_samples_are_the_numpy_law_bit_for_bit(length, step, c, m, l_lc):
    _assert_law(length, step, c, m, l_lc)


def test_the_blend_end_on_a_sample_and_signed_zero_poses():
    # l_lc on a sample point (x == l_lc: the derivative is masked there), and the four zero signs
    for c in (0.0, -0.0, 1.75, -1.75):
        for m in (0.0, -0.0, 0.02, -0.02):
            for l_lc in (12.0, 13.0, 40.0):
                _assert_law(40.0, 2.0, c, m, l_lc)
