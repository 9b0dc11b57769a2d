"""synsimplex.Error (one base for every input error) and synsimplex.validation (one number check)."""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given

import synsimplex
from synsimplex import validation
from synsimplex.core.faultgraph import GraphError
from synsimplex.errors import Error
from synsimplex.integrations.carla_agent import CarlaAgentError
from synsimplex.integrations.gym_shield import ShieldError


class FieldError(Error, ValueError):
    pass


@pytest.mark.parametrize("cls", [GraphError, ShieldError, CarlaAgentError])
def test_module_errors_share_the_base_and_stay_value_errors(cls):
    assert synsimplex.Error is Error
    assert issubclass(cls, Error) and issubclass(cls, ValueError)
    with pytest.raises(synsimplex.Error):
        raise cls("x")


@given(st.booleans())
def test_booleans_are_never_numbers(b):
    for value in (b, np.bool_(b)):
        assert not validation.is_real(value) and not validation.is_integer(value)
        with pytest.raises(FieldError, match=r"speed_mps must be a number, got (np\.)?(True|False)_? \(a bool_?\)"):
            validation.check_real("speed_mps", value, error=FieldError)
        with pytest.raises(FieldError, match="must be an integer"):
            validation.check_integer("n", value, error=FieldError)
        with pytest.raises(FieldError, match="in \\[0, 1\\]"):
            validation.check_probability("p", value, error=FieldError)


@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(-10, 10), st.floats(0, 10))
def test_check_real_returns_the_value_exactly_inside_and_names_it_outside(v, lo, width):
    hi = lo + width
    inside = math.isfinite(v) and lo <= v <= hi
    if inside:
        assert validation.check_real("x_m", v, lo=lo, hi=hi, error=FieldError) == v
    else:
        with pytest.raises(FieldError, match="x_m must be"):
            validation.check_real("x_m", v, lo=lo, hi=hi, error=FieldError)


def test_open_bounds_and_messages_at_the_edge():
    with pytest.raises(FieldError, match=r"a_mps2 must be > 0, got 0.0"):
        validation.check_real("a_mps2", 0.0, lo=0.0, lo_open=True, error=FieldError)
    assert validation.check_real("a_mps2", 1e-300, lo=0.0, lo_open=True, error=FieldError) == 1e-300
    with pytest.raises(FieldError, match=r"dropout must be in \[0, 1\), got 1.0"):
        validation.check_real("dropout", 1.0, lo=0.0, hi=1.0, hi_open=True, error=FieldError)
    assert validation.check_real("v", math.inf, allow_inf=True, error=FieldError) == math.inf
    with pytest.raises(FieldError, match="finite"):
        validation.check_real("v", math.inf, error=FieldError)
    assert validation.check_integer("n", np.int64(3), lo=1, error=FieldError) == 3
    with pytest.raises(FieldError, match=r"n must be an integer >= 2, got 1"):
        validation.check_integer("n", 1, lo=2, error=FieldError)
    with pytest.raises(FieldError, match=r"a float"):
        validation.check_integer("n", 2.0, error=FieldError)
    assert validation.check_bool("flag", np.bool_(True), error=FieldError) is True
    with pytest.raises(FieldError, match="true or false"):
        validation.check_bool("flag", 1, error=FieldError)
    with pytest.raises(Error):  # the default error class is the common base
        validation.check_real("x", "1")
