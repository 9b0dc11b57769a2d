"""The assess stage's cheaper forms (issue 19, safety/assessment.py) against independent oracles:
criticality on plain floats (braking.bands_of with the tick's D_b) against the numpy is_critical,
the validated critical_bands' errors kept, and the memoised coverage tolerance against
budget_depth_tolerance_m at every tick."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.safety.assessment import AssessmentMixin, _plain_nonnegative
from synsimplex.safety.braking import critical_bands, is_critical
from synsimplex.safety.coverage import COVERAGE_BUDGET, budget_depth_tolerance_m
from synsimplex.safety.layer import SafetyConfig
from tests.safety.helpers import ego_state


class _Assess(AssessmentMixin):
    def __init__(self, config: SafetyConfig, latency_s: float, cap: float) -> None:
        self.config, self.latency_s, self.speed_cap_mps = config, latency_s, cap


def _config(**kw) -> SafetyConfig:
    return SafetyConfig(h_min_m=None, **kw)


pos = st.floats(0.0, 60.0)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 120.0), st.booleans()), max_size=6), pos, st.floats(0.0, 4.0),
       st.floats(0.5, 1.0), st.floats(0.0, 0.5), st.one_of(st.just(0.0), st.floats(0.01, 0.4)), st.floats(0.0, 0.08),
       st.booleans(),
       st.floats(0.0, 0.3))
def test_criticality_is_is_critical(obstacles, v, oh, scale, offset, ramp, grade, s2m, latency):
    cfg = _config(adjust_scale=scale, adjust_offset_m=offset, brake_ramp_s=ramp, road_grade_max=grade, use_s2m=s2m)
    layer = _Assess(cfg, latency, 30.0)
    ego = replace(ego_state(v), front_overhang_m=oh)
    fields = [SimpleNamespace(distance_m=d, ahead=ahead) for d, ahead in obstacles]
    got = layer._criticality(ego, fields)
    zs, g = layer._zone_speed(v), layer._downhill_mps2()
    la = cfg.s2m_lookahead_s * v if s2m else 0.0
    want = [(bool(is_critical(d, zs, cfg.a_brake_mps2, latency, oh, 0.0, scale=scale, offset_m=offset, ramp_s=ramp,
                              downhill_mps2=g)),
             bool(is_critical(d, zs, cfg.a_brake_mps2, latency, oh, la, scale=scale, offset_m=offset, ramp_s=ramp,
                              downhill_mps2=g)))
            if ahead else (False, False) for d, ahead in obstacles]
    assert got == want
    assert all(type(c) is bool and type(b) is bool for c, b in got)


@pytest.mark.parametrize("bad", [float("nan"), -1.0, float("inf")])
def test_criticality_bad_distance_raises_as_critical_bands(bad):
    """A distance critical_bands rejects is rejected with its message (the layer then brakes)."""
    layer = _Assess(_config(), 0.1, 30.0)
    fields = [SimpleNamespace(distance_m=10.0, ahead=True), SimpleNamespace(distance_m=bad, ahead=True)]
    with pytest.raises(ValueError) as want:
        critical_bands([10.0, bad], 5.0, 7.0, 0.1, 0.0, 0.0, 0.95, 0.1)
    with pytest.raises(ValueError, match="distance_m\\[1\\]") as got:
        layer._criticality(ego_state(5.0), fields)
    assert str(got.value).split(",")[0] == str(want.value).split(",")[0]


def test_criticality_non_float_numbers_take_the_validated_path():
    """An int adjust scale or a numpy distance: critical_bands decides (its booleans)."""
    import numpy as np

    cfg = _config(adjust_scale=1, adjust_offset_m=0.0)
    layer = _Assess(cfg, 0.1, 30.0)
    fields = [SimpleNamespace(distance_m=np.float64(8.0), ahead=True), SimpleNamespace(distance_m=80.0, ahead=True)]
    got = layer._criticality(ego_state(10.0), fields)
    zs, g = layer._zone_speed(10.0), layer._downhill_mps2()
    assert got == critical_bands([8.0, 80.0], zs, cfg.a_brake_mps2, 0.1, 0.0, 0.0, 1, 0.0, cfg.brake_ramp_s,
                                 downhill_mps2=g)


def test_plain_nonnegative():
    import numpy as np

    assert _plain_nonnegative([0.0, 3.5], 0.0, 2.0)
    assert _plain_nonnegative([], 1.0)
    for bad in (-0.5, float("nan"), float("inf"), 1, np.float64(1.0), True):
        assert not _plain_nonnegative([1.0, bad])
        assert not _plain_nonnegative(bad)


def test_coverage_tolerance_memo_follows_its_inputs():
    """Speeds (some capped, so the zone speed repeats), an overhang and a latency change, a new
    config: every answer is budget_depth_tolerance_m's of that tick."""
    cfg = _config(coverage_depth_tolerance_m=COVERAGE_BUDGET, adjust_scale=0.9, adjust_offset_m=0.2, brake_ramp_s=0.2,
                  road_grade_max=0.05)
    layer = _Assess(cfg, 0.15, 12.0)
    for step, (v, oh) in enumerate([(5.0, 1.0), (5.0, 1.0), (11.9, 1.0), (12.0, 1.0), (12.0, 1.0), (12.0, 1.4),
                                    (3.0, 1.4), (3.0, 1.4)]):
        if step == 5:
            layer.latency_s = 0.2
        if step == 7:
            layer.config = cfg = replace(cfg, adjust_offset_m=0.5)
        ego = replace(ego_state(v), front_overhang_m=oh)
        want = budget_depth_tolerance_m(layer._zone_speed(v), cfg.a_brake_mps2, layer.latency_s, oh, cfg.adjust_scale,
                                        cfg.adjust_offset_m, cfg.brake_ramp_s, downhill_mps2=layer._downhill_mps2())
        assert layer._coverage_tolerance(ego) == want
