"""The command check every returned command passes (safety/response.control_problem) against the
field-by-field oracle below, on hostile values set behind the constructor's back (NaN, ±inf, out of
range, ints, bools, numpy floats, strings, None). Mutants tried on control_problem: the finiteness
test left out, and the steer bound widened to 9: both fail this test."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.safety.interface import Control
from synsimplex.safety.response import control_problem
from synsimplex.validation import is_finite_real


def _oracle(control: object) -> str | None:
    if not isinstance(control, Control):
        return f"control is a {type(control).__name__}, not a Control"
    for name, lo, hi in (("throttle", 0.0, 1.0), ("brake", 0.0, 1.0), ("steer", -1.0, 1.0)):
        v = getattr(control, name, None)
        if not is_finite_real(v) or not lo <= v <= hi:
            return f"invalid control: {name} = {v!r} (must be finite in [{lo:g}, {hi:g}])"
    return None


def _raw(throttle, brake, steer) -> Control:
    c = object.__new__(Control)
    for name, v in (("throttle", throttle), ("brake", brake), ("steer", steer)):
        object.__setattr__(c, name, v)
    return c


values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 1.0 + 1e-16, 1.0000000000000002, -1.0000000000000002, 5e-324, math.nan,
                     math.inf, -math.inf]),
    st.integers(-2, 2), st.booleans(), st.floats(-2, 2).map(np.float64), st.floats(-2, 2).map(np.float32),
    st.just("0.5"), st.none())


@settings(max_examples=600, deadline=None)
@given(t=values, b=values, s=values)
def test_control_problem_answers_as_the_field_by_field_check(t, b, s):
    assert control_problem(_raw(t, b, s)) == _oracle(_raw(t, b, s))


def test_edges_and_non_controls():
    for c in (_raw(0.0, 0.0, -1.0), _raw(1.0, 1.0, 1.0), Control(throttle=0.3), _raw(0.0, 0.0, -1.0000000000000002),
              _raw(math.nan, 0.0, 0.0), _raw(0.0, 0.0, math.inf), "brake", None):
        assert control_problem(c) == _oracle(c)
    assert control_problem(_raw(1.0, 1.0, -1.0)) is None
    assert control_problem(_raw(0.0, 0.0, -1.0000000000000002)) is not None
