"""synsimplex.validation: the one definition of "a number" (booleans are not numbers, numpy scalars
are) and the checkers built on it, against an oracle written from the numbers ABCs."""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.errors import Error
from synsimplex.validation import (
    check_integer,
    check_positive_fields,
    check_probability,
    check_real,
    is_finite_real,
    is_integer,
    is_real,
)

#: anything a config file, a CLI or a caller may hand over
ANYTHING = st.one_of(
    st.booleans(),
    st.builds(np.bool_, st.booleans()),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.builds(np.float32, st.floats(width=32)),
    st.builds(np.float64, st.floats()),
    st.builds(np.int64, st.integers(min_value=-(2**63), max_value=2**63 - 1)),
    st.builds(np.uint8, st.integers(min_value=0, max_value=255)),
    st.text(max_size=3),
    st.none(),
    st.lists(st.integers(), max_size=2),
    st.builds(complex, st.floats(allow_nan=False), st.floats(allow_nan=False)),
)


def _oracle_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _oracle_integer(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


@settings(max_examples=300, deadline=None)
@given(v=ANYTHING)
def test_is_real_integer_and_finite_match_the_numbers_abcs(v):
    assert is_real(v) == _oracle_real(v)
    assert is_integer(v) == _oracle_integer(v)
    assert is_finite_real(v) == (_oracle_real(v) and not math.isnan(float(v)) and not math.isinf(float(v)))


@pytest.mark.parametrize("v", [True, False, np.True_, "1", None, 1j, [1.0]])
def test_booleans_and_non_numbers_are_not_numbers(v):
    assert not is_real(v) and not is_finite_real(v) and not is_integer(v)


@settings(max_examples=200, deadline=None)
@given(v=ANYTHING, lo=st.floats(-10, 10), width=st.floats(0, 10))
def test_check_real_accepts_exactly_the_finite_numbers_in_range(v, lo, width):
    hi = lo + width
    inside = is_finite_real(v) and lo <= float(v) <= hi
    if inside:
        assert check_real("x", v, lo=lo, hi=hi) == float(v)
    else:
        with pytest.raises(Error, match=r"^x must be") as exc:
            check_real("x", v, lo=lo, hi=hi)
        assert repr(v) in str(exc.value)


@settings(max_examples=200, deadline=None)
@given(v=ANYTHING)
def test_check_probability_and_integer(v):
    if is_finite_real(v) and 0.0 <= float(v) <= 1.0:
        assert check_probability("p", v) == float(v)
    else:
        with pytest.raises(Error, match=r"^p must be a number in \[0, 1\]"):
            check_probability("p", v)
    if is_integer(v) and int(v) >= 0:
        assert check_integer("n", v, lo=0) == int(v)
    else:
        with pytest.raises(Error, match=r"^n must be an integer"):
            check_integer("n", v, lo=0)


@dataclasses.dataclass(frozen=True)
class _Sizes:
    gain: object = 1.0
    offset_m: object = 0.0
    name: str = "skipped"


@settings(max_examples=200, deadline=None)
@given(gain=ANYTHING, offset=ANYTHING)
def test_check_positive_fields_names_the_field_and_the_value(gain, offset):
    obj = _Sizes(gain, offset)
    ok_gain = is_finite_real(gain) and gain > 0
    ok_offset = is_finite_real(offset) and offset >= 0  # zero allowed for offset_m only
    if ok_gain and ok_offset:
        check_positive_fields(obj, "cfg", zero_ok=("offset_m",), skip=("name",))
        return
    with pytest.raises(ValueError) as exc:
        check_positive_fields(obj, "cfg", zero_ok=("offset_m",), skip=("name",))
    field, value = ("gain", gain) if not ok_gain else ("offset_m", offset)  # fields in order
    kind = "a finite number" if not is_finite_real(value) else "> 0"
    assert str(exc.value) == f"cfg.{field} must be {kind}, got {value!r}"


def test_check_positive_fields_at_the_edges():
    check_positive_fields(_Sizes(1e-300, 0.0), "cfg", zero_ok=("offset_m",), skip=("name",))
    with pytest.raises(ValueError, match=r"^cfg\.gain must be > 0, got 0\.0$"):
        check_positive_fields(_Sizes(0.0, 0.0), "cfg", zero_ok=("offset_m",), skip=("name",))
    with pytest.raises(ValueError, match=r"^cfg\.offset_m must be > 0, got -5e-324$"):
        check_positive_fields(_Sizes(1.0, -5e-324), "cfg", zero_ok=("offset_m",), skip=("name",))
    with pytest.raises(ValueError, match=r"^cfg\.name must be a finite number"):  # not skipped: checked
        check_positive_fields(_Sizes(1.0, 0.0), "cfg", zero_ok=("offset_m",))


# --- the configs that use them keep their messages (issue 14) ---------------------------------
@pytest.mark.parametrize(
    "build, message",
    [
        ("ControllerConfig(wheelbase_m=True)", "control.wheelbase_m must be a finite number, got True"),
        ("ControllerConfig(coast_decel_mps2=-0.1)", "control.coast_decel_mps2 must be > 0, got -0.1"),
        ("ControllerConfig(max_accel_mps2=0.0)", "control.max_accel_mps2 must be > 0, got 0.0"),
        ("PlannerConfig(horizon_s=float('inf'))", "planner.horizon_s must be a finite number, got inf"),
        ("PlannerConfig(horizon_s=0)", "planner.horizon_s must be > 0, got 0"),
        ("PlannerConfig(evasive_lane_change_times_s=(2.0, 0.0))", "planner.evasive_lane_change_times_s must hold positive durations"),
        ("ObstacleDetectorConfig(miss_probability=True)", "perception.miss_probability must be a finite number in [0.0, 1.0]"),
        ("DetectorConfig(ground_angle_deg=True)", "DetectorConfig.ground_angle_deg must be a number of degrees, got True"),
        ("DetectorConfig(min_cluster_size=2.0)", "DetectorConfig.min_cluster_size must be a positive integer, got 2.0"),
        ("DetectorConfig(lowest_ground_tol_m=float('nan'))", "DetectorConfig.lowest_ground_tol_m must be finite and >= 0, got nan"),
        ("SafetyConfig(a_brake_mps2=True)", "SafetyConfig.a_brake_mps2 must be a number, got True"),
        ("SafetyConfig(brake_latch_clear_frames=1.0)", "SafetyConfig.brake_latch_clear_frames must be an integer >= 0, got 1.0"),
        ("SafetyConfig(health_max_dark_columns=False)", "SafetyConfig.health_max_dark_columns must be an integer >= 0, got False"),
        ("get_sensor('hdl32').with_(n_cols=True)", "LidarSpec.n_cols must be an integer >= 8, got True"),
        ("get_sensor('hdl32').with_(rotation_hz=False)", "LidarSpec.rotation_hz must be a number, got False"),
    ],
)
def test_configs_keep_their_messages(build, message):
    from synsimplex.lidar.pipeline import DetectorConfig  # noqa: F401 - used by eval
    from synsimplex.lidar.sensors import get_sensor  # noqa: F401
    from synsimplex.mission.control import ControllerConfig  # noqa: F401
    from synsimplex.mission.perception import ObstacleDetectorConfig  # noqa: F401
    from synsimplex.mission.planner import PlannerConfig  # noqa: F401
    from synsimplex.safety.config import SafetyConfig  # noqa: F401

    with pytest.raises(ValueError) as exc:
        eval(build)
    assert message in str(exc.value)
