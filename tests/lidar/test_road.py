"""Roads with a grade change (lidar/road.py): the flat-ground guarantee is not claimed there; the
ray-cast sweep measures how much margin a stated slope needs (docs/detectability.md)."""

from __future__ import annotations

import numpy as np
import pytest

from synsimplex.lidar import detectability as D
from synsimplex.lidar.pipeline import LidarDetector
from synsimplex.lidar.raycast import RaycastError, cast, ground_box
from synsimplex.lidar.road import GradeChange, box_on_road, cast_on_road, simulate_on_road
from synsimplex.lidar.sensors import get_sensor

#: the stated envelope: |slope| <= 5 % (2.9 deg) beyond a grade change, obstacles this much above the
#: flat-ground h_req (empirical, from this sweep; not derived)
SLOPE_MAX = 0.05
GRADE_MARGIN_M = 0.4


def _missed(spec, slope, margin_m, change_at=8.0):
    det = LidarDetector(spec)
    road = GradeChange(change_at, slope)
    out = []
    for x in np.linspace(5.0, 35.0, 16):
        for w in (1.0, 1.8):
            h = float(D.required_height(spec, x, width_m=w))
            if not np.isfinite(h):
                continue
            box = box_on_road(spec, road, x, 0.0, 2.0, w, h + 0.001 + margin_m)
            fp = box.footprint().buffer(0.02)
            if not any(o.footprint.intersects(fp) for o in det.detect(simulate_on_road(spec, [box], road)).obstacles):
                out.append((round(float(x), 2), w))
    return out


def test_zero_slope_is_the_flat_caster():
    spec = get_sensor("hdl64")
    boxes = [ground_box(spec.mount_height_m, 12.0, 1.0, 4.0, 1.8, 1.5)]
    a, b = cast(spec, boxes), cast_on_road(spec, boxes, GradeChange(10.0, 0.0))
    np.testing.assert_array_equal(a.hit_id, b.hit_id)
    np.testing.assert_allclose(a.range_m, b.range_m, atol=1e-9)


@pytest.mark.parametrize("name", ["hdl64", "hdl32"])
@pytest.mark.parametrize("slope", [-SLOPE_MAX, SLOPE_MAX])
def test_grade_change_needs_the_stated_margin(name, slope):
    spec = get_sensor(name)
    assert _missed(spec, slope, GRADE_MARGIN_M) == []
    # mutant: the flat-ground curve used as is on the graded road misses obstacles
    assert len(_missed(spec, slope, 0.0)) > 0


def test_empty_graded_road_has_no_obstacle():
    for name in ("hdl64", "hdl32"):
        spec = get_sensor(name)
        for slope in (-SLOPE_MAX, SLOPE_MAX):
            assert LidarDetector(spec).detect(simulate_on_road(spec, [], GradeChange(8.0, slope))).obstacles == []


def test_bad_profile_names_the_field():
    with pytest.raises(RaycastError, match="slope"):
        GradeChange(5.0, 1.5)
    with pytest.raises(RaycastError, match="change_at_m"):
        GradeChange(-1.0, 0.01)
