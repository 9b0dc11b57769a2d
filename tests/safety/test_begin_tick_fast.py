"""The safety layer's per-tick shortcuts outside detection (issue 19, as10) against independent
oracles: ``ego_problem``'s and ``time_problem``'s plain-float paths against the rules of their
docstrings, the begin-tick speed cap kept per (config, overhang) against ``safe_speed`` worked out
afresh, and the latch's zone test (``SafetyLayer._update_latch``'s ``in_zone``, now ``AssessmentMixin._bands``)
against ``critical_bands`` at the latch speed.

Mutants caught (each patched in by hand, then removed): the plain path's sum without the
heading (``test_ego_problem_edges``: an infinite heading accepted), the cap memo
without the overhang in its key (``test_cap_follows_the_overhang``: the first ego's cap kept),
the latch zone at the tick's own speed instead of the latch speed
(``test_latch_zone_is_critical_bands_at_the_latch_speed``), ``time_problem``'s plain path without
the comparison with the last time (``test_time_problem_edges``: a decreasing time accepted)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.safety.braking import critical_bands
from synsimplex.safety.interface import EgoState
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from synsimplex.safety.step_types import ego_problem, time_problem
from synsimplex.safety.tracking import TrackedObstacle
from tests.safety.helpers import FakeDetector, ego_state

_FIELDS = ("x_m", "y_m", "heading_rad", "speed_mps", "length_m", "width_m", "front_overhang_m")


def _oracle(ego) -> str | None:
    """The rule of ego_problem's docstring, field by field (the reference, written apart)."""
    for name in _FIELDS:
        v = getattr(ego, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
            return f"EgoState.{name} must be a finite number, got {v!r}"
    if ego.speed_mps < 0:
        return f"EgoState.speed_mps must be >= 0, got {ego.speed_mps!r}"
    if ego.length_m <= 0 or ego.width_m <= 0:
        return f"EgoState length_m/width_m must be > 0, got {ego.length_m!r}/{ego.width_m!r}"
    if ego.front_overhang_m < 0:
        return f"EgoState.front_overhang_m must be >= 0, got {ego.front_overhang_m!r}"
    return None


_number = st.one_of(
    st.floats(-50.0, 50.0), st.sampled_from([0.0, -0.0, math.inf, -math.inf, math.nan, 1e308, -1e308]),
    st.integers(-3, 3), st.floats(-5.0, 5.0).map(np.float64),
)


@settings(max_examples=600, deadline=None)
@given(st.fixed_dictionaries({name: _number for name in _FIELDS}))
def test_ego_problem_is_the_field_rule(values):
    ego = EgoState(**values)
    assert ego_problem(ego) == _oracle(ego)


def test_ego_problem_edges():
    base = ego_state(10.0)
    assert ego_problem(base) is None
    for name in _FIELDS:  # every field non-finite, alone
        for bad in (math.inf, -math.inf, math.nan):
            assert ego_problem(replace(base, **{name: bad})) == _oracle(replace(base, **{name: bad}))
    # a sum that overflows although every term is finite: the field checks accept it
    assert ego_problem(replace(base, x_m=1e308, y_m=1e308)) is None
    assert ego_problem(replace(base, speed_mps=-0.0)) is None
    assert ego_problem(replace(base, front_overhang_m=-1e-300)) is not None
    assert ego_problem("not an ego") == "ego must be an EgoState, got str"


def _time_oracle(t, last) -> str | None:
    if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or not math.isfinite(t):
        return f"t_s must be a finite number, got {t!r}"
    if last is not None and float(t) < last:
        return f"t_s must not decrease (got {t!r} after {last!r})"
    return None


@settings(max_examples=400, deadline=None)
@given(st.one_of(_number, st.booleans(), st.just("1.0")), st.one_of(st.none(), st.floats(-50.0, 50.0)))
def test_time_problem_is_the_rule(t, last):
    assert time_problem(t, last) == _time_oracle(t, last)


def test_time_problem_edges():
    assert time_problem(1.0, None) is None and time_problem(1.0, 1.0) is None
    assert time_problem(0.5, 1.0) == _time_oracle(0.5, 1.0) is not None  # a decreasing time
    assert time_problem(-0.0, 0.0) is None
    assert time_problem(math.nan, None) is not None and time_problem(math.inf, 0.0) is not None


def _layer(**kw) -> SafetyLayer:
    from synsimplex.lidar.sensors import get_sensor

    return SafetyLayer(get_sensor("apollo-32"), SafetyConfig(**kw), FakeDetector([]), clock=None)


def test_cap_follows_the_overhang():
    """The begin-tick cap is safe_speed's for each tick's own overhang, whatever came before."""
    layer = _layer()
    fresh = _layer()
    for oh in (2.4, 0.5, 2.4, 3.9, 3.9, 0.0, -0.0, 1.2):
        ego = replace(ego_state(8.0), front_overhang_m=oh)
        s = fresh.safe_speed(oh)
        want = float(s) if isinstance(s, (int, float)) else float(s.v_max_mps)
        assert layer._cap_for(ego) == want


def test_cap_follows_the_config():
    layer = _layer()
    ego = ego_state(8.0)
    first = layer._cap_for(ego)
    layer.config = replace(layer.config, speed_cap_mps=first / 2)
    assert layer._cap_for(ego) == first / 2


def _obstacle(d: float, ahead: bool) -> TrackedObstacle:
    from shapely.geometry import box

    return TrackedObstacle(box(d, -1, d + 1, 1), d, 0.0, False, ahead, 1, True, True, 1.0, 10, 1)


#: road grades of the latch-zone test: flat, one inside, the default bound (0.06) and beyond it (each distinct
#: grade costs a graded v_max_safe derivation, ~1 s: a float per example made this test 84 s)
_GRADES = (0.0, 0.02, 0.06, 0.08)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 80.0), st.booleans()), min_size=1, max_size=4), st.floats(0.5, 20.0),
       st.floats(0.0, 20.0), st.floats(0.0, 3.0), st.sampled_from(_GRADES))
def test_latch_zone_is_critical_bands_at_the_latch_speed(obstacles, v_latch, v_now, oh, grade):
    layer = _layer(road_grade_max=grade)
    layer.latch.footprints_world, layer.latch.v_latch_mps = (_obstacle(1.0, True).footprint,), v_latch
    ego = replace(ego_state(v_now), front_overhang_m=oh)
    layer.speed_cap_mps = layer._cap_for(ego)
    seen = []

    def update(ego_, new_frame, verified, in_zone, *rest):
        seen.extend(in_zone(o, v_latch) for o in verified)
        return None

    layer.latch.update = update
    tracked = tuple(_obstacle(d, ahead) for d, ahead in obstacles)
    from types import SimpleNamespace

    from synsimplex.safety.step_types import Tick

    layer._update_latch(Tick(0.0, ego, {}), SimpleNamespace(tracked=tracked))
    cfg = layer.config
    zs = layer._zone_speed(v_latch)
    want = [ahead and bool(critical_bands([d], zs, cfg.a_brake_mps2, layer.latency_s, oh, 0.0, cfg.adjust_scale,
                                          cfg.adjust_offset_m, cfg.brake_ramp_s, layer._downhill_mps2())[0][0])
            for d, ahead in obstacles]
    assert [bool(x) for x in seen] == want
