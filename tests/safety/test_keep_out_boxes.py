"""Ver's keep-out box pre-filter (issue 19, sixth pass): ``keep_out_boxes`` is an outer bound of
every keep-out, and the layer's batched plan check (``_plan_clear_each``, which skips the keep-outs
whose box is far from the sweep) gives the verdict of the public ``verify_plan`` on each keep-out
built by GEOS alone (``keep_out_polygon``), the oracle. Mutants tried: the box without the margin's
reach (test_a_box_without_the_margin_misses_the_buffer fails it, and so does the containment
test), the box without the shadow copies (the containment test fails), "far" without Ver's slack
and tolerance (the verdict test fails on touching keep-outs)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control
from synsimplex.safety import keep_out
from synsimplex.safety.keep_out import BOX_MIN_MARGIN_M, keep_out_boxes, keep_out_polygon
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import FakeDetector, footprint_lists, ego_state, lane_change_plan, proposal, straight_plan


footprints = footprint_lists(5)


def _inside(inner, outer) -> bool:
    return outer[0] <= inner[0] and outer[1] <= inner[1] and inner[2] <= outer[2] and inner[3] <= outer[3]


@settings(max_examples=200, deadline=None)
@given(fps=footprints, margin=st.floats(0.0, 2.0), shadow=st.floats(0.0, 10.0))
def test_every_keep_out_lies_inside_its_box(fps, margin, shadow):
    boxes = keep_out_boxes(fps, margin, shadow)
    if 0.0 < margin < BOX_MIN_MARGIN_M:  # (GEOS may buffer to an empty polygon: no box)
        assert np.isnan(boxes).all()
        return
    for fp, b in zip(fps, boxes):
        ko = keep_out_polygon(fp, margin, shadow)
        assert _inside(ko.bounds, b)
        # and the box is not loose: the hull's box grown by the margin and the slack
        hull = keep_out_polygon(fp, 0.0, shadow).bounds
        reach = margin * (1 + 1e-6) + 1e-6
        assert _inside(b, (hull[0] - reach, hull[1] - reach, hull[2] + reach, hull[3] + reach))


def test_a_box_without_the_margin_misses_the_buffer():
    """The containment check has the power to fail: boxes made without the margin's reach do not
    contain the buffered keep-outs."""
    fp = box(10.0, -1.0, 14.0, 1.0)
    ko = keep_out_polygon(fp, 0.2, 5.0)
    assert _inside(ko.bounds, keep_out_boxes([fp], 0.2, 5.0)[0])
    assert not _inside(ko.bounds, keep_out_boxes([fp], 0.0, 5.0)[0])
    assert not _inside(ko.bounds, keep_out_boxes([fp], 0.2, 0.0)[0])


def test_a_tiny_margin_gives_no_box_because_geos_may_buffer_to_nothing():
    """The reason for BOX_MIN_MARGIN_M: such a keep-out is empty, so Ver refuses it (not clear)."""
    fp = box(0.0, -0.5, 1.0, 0.5)
    assert keep_out_polygon(fp, 1e-299, 0.0).is_empty
    assert np.isnan(keep_out_boxes([fp], 1e-299, 0.0)).all()


def test_an_empty_or_non_finite_footprint_gets_a_nan_box():
    with np.errstate(invalid="ignore"):  # (shapely warns of the NaN vertex)
        nan_ring = Polygon([(0, 0), (1, math.nan), (1, 1)])
    boxes = keep_out_boxes([Polygon(), nan_ring, box(0, 0, 1, 1)], 0.2, 5.0)
    assert np.isnan(boxes[0]).all() and np.isnan(boxes[1]).all() and np.isfinite(boxes[2]).all()


SPEC = get_sensor("apollo-32")


def _layer() -> SafetyLayer:
    return SafetyLayer(SPEC, SafetyConfig.for_architecture("ss", speed_cap_mps=40.0, h_min_m=None),
                       detector=FakeDetector([]), clock=None)


class _Obstacle:
    """What the plan check reads of an obstacle: its footprint."""

    def __init__(self, footprint: Polygon) -> None:
        self.footprint = footprint


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fps=footprints, v=st.floats(1.0, 25.0), turn=st.booleans(), dy=st.floats(-4.0, 4.0))
def test_the_batched_plan_check_is_verify_plan_on_each_geos_keep_out(fps, v, turn, dy):
    lay = _layer()
    ego = ego_state(v)
    plan = lane_change_plan(v, dy=dy) if turn else straight_plan(v)
    prop = proposal(control=Control(throttle=0.3), plan=plan)
    lay._begin_tick(0.0, ego)
    got = lay._plan_clear_each(prop, ego, [_Obstacle(fp) for fp in fps])
    cfg = lay.config
    want = [lay._plan_clear_public(prop, ego, [keep_out_polygon(fp, cfg.keep_out_margin_m, cfg.keep_out_shadow_m)])
            for fp in fps]
    assert got == want


def test_at_the_edge_of_the_pre_filter_the_verdict_is_ver_s():
    """Keep-outs just beside the straight sweep's sides (the ego is 2.0 m wide; the keep-out adds
    its 0.2 m margin, Ver its 0.1 m contact tolerance): the filter reaches as far as Ver's own
    pre-filter, so the verdict flips where Ver's does, and both verdicts occur."""
    lay = _layer()
    cfg = lay.config
    v = 10.0
    ego = ego_state(v)
    prop = proposal(control=Control(throttle=0.3), plan=straight_plan(v))
    seen = set()
    for gap_m in (-0.05, -1e-6, -1e-9, 0.0, 1e-9, 1e-6, 1e-3, 0.05):
        side = 1.0 + cfg.keep_out_margin_m + cfg.contact_tolerance_m + gap_m
        fps = [box(5.0, side, 7.0, side + 1.0), box(5.0, -side - 1.0, 7.0, -side)]
        lay._begin_tick(0.0, ego)
        got = lay._plan_clear_each(prop, ego, [_Obstacle(fp) for fp in fps])
        want = [lay._plan_clear_public(prop, ego, [keep_out_polygon(fp, cfg.keep_out_margin_m, cfg.keep_out_shadow_m)])
                for fp in fps]
        assert got == want, gap_m
        seen.update(got)
    assert seen == {True, False}


def test_a_far_keep_out_is_not_built(monkeypatch):
    """The point of the filter: an obstacle far beside the plan costs no keep-out; one on the path
    still gets its keep-out and is not clear."""
    built = []
    real = keep_out.keep_out_batch

    def counting(fps, margin, shadow):
        built.extend(fps)
        return real(fps, margin, shadow)

    import synsimplex.safety.verification as verification

    monkeypatch.setattr(verification, "keep_out_batch", counting)
    lay = _layer()
    ego = ego_state(10.0)
    prop = proposal(control=Control(throttle=0.3), plan=straight_plan(10.0))
    far, on_path = box(6.0, 30.0, 10.0, 32.0), box(6.0, -1.0, 10.0, 1.0)
    lay._begin_tick(0.0, ego)
    assert lay._plan_clear_each(prop, ego, [_Obstacle(far), _Obstacle(on_path)]) == [True, False]
    assert built == [on_path]
