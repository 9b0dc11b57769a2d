"""Clusters → obstacles: hulls contain every return, degenerate hulls, closest point, JSON record,
and the annotated-box matching used on real scans."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from synsimplex.lidar.obstacles import (
    AnnotatedBox,
    AnnotationError,
    covering_obstacle,
    extract_obstacles,
    load_annotations,
)
from synsimplex.lidar.range_image import RangeImage
from synsimplex.lidar.sensors import LidarSpec

SPEC = LidarSpec(
    name="t", beam_inclinations_rad=(0.1, 0.0, -0.1, -0.2), n_cols=32, mount_height_m=1.5, max_range_m=100.0
)


def _ri(xyz: np.ndarray) -> RangeImage:
    rng = np.linalg.norm(xyz, axis=2).astype(np.float32)
    idx = np.where(rng > 0, np.arange(rng.size).reshape(rng.shape), -1).astype(np.int32)
    return RangeImage(range_m=rng, xyz=xyz.astype(np.float32), point_index=idx, spec=SPEC, dropped={})


@settings(max_examples=150, deadline=None)
@given(
    xyz=arrays(
        np.float32,
        (4, 32, 3),
        elements=st.one_of(st.floats(-30, 30, width=32), st.sampled_from([0.0, 1.0, 2.0])),  # duplicates, collinear
    ),
    labels=arrays(np.int32, (4, 32), elements=st.integers(0, 5)),
)
def test_obstacle_invariants(xyz: np.ndarray, labels: np.ndarray) -> None:
    present = np.unique(labels[labels > 0])
    remap = np.zeros(6, np.int32)
    remap[present] = np.arange(1, present.size + 1)
    labels = remap[labels]  # consecutive 1..K, as label_clusters returns them
    obstacles = extract_obstacles(_ri(xyz), labels)
    assert [o.label for o in obstacles] == list(range(1, present.size + 1))
    for o in obstacles:
        pts = xyz[labels == o.label]
        assert o.n_points == len(pts) == len(o.points)
        assert sorted(map(tuple, o.points.tolist())) == sorted(map(tuple, pts.tolist()))
        fp = o.footprint
        assert fp.geom_type == "Polygon" and fp.is_valid and fp.area > 0
        # every return lies in (or on) its footprint
        assert shapely.contains_xy(fp.buffer(1e-4), pts[:, 0].astype(float), pts[:, 1].astype(float)).all()
        # and the hull is not larger than needed: its vertices are returns (or the degenerate buffer)
        if shapely.MultiPoint(pts[:, :2].astype(float)).convex_hull.area > 1e-9:
            assert fp.area == pytest.approx(shapely.MultiPoint(pts[:, :2].astype(float)).convex_hull.area, rel=1e-6, abs=1e-9)
        rho = np.hypot(pts[:, 0].astype(float), pts[:, 1].astype(float))
        assert o.distance_m == pytest.approx(rho.min())
        assert math.hypot(o.closest_point[0], o.closest_point[1]) == pytest.approx(rho.min())
        assert o.z_min_m == pytest.approx(float(pts[:, 2].min())) and o.z_max_m == pytest.approx(float(pts[:, 2].max()))


def test_degenerate_hulls_are_buffered() -> None:
    xyz = np.zeros((4, 32, 3), np.float32)
    labels = np.zeros((4, 32), np.int32)
    for k, c in enumerate(range(3)):  # collinear points (a thin pole seen edge-on)
        xyz[k, c] = (5.0 + k, 1.0, -1.0)
    labels[0, 0] = labels[1, 1] = labels[2, 2] = 1
    xyz[3, 10] = xyz[2, 10] = (2.0, 2.0, 0.0)  # two returns at one spot
    labels[3, 10] = labels[2, 10] = 2
    obs = extract_obstacles(_ri(xyz), labels)
    for o in obs:
        assert o.footprint.is_valid and o.footprint.area > 0
        assert shapely.contains_xy(o.footprint, o.points[:, 0], o.points[:, 1]).all()
    assert obs[0].footprint.area == pytest.approx(2.0 * 2 * 0.05, rel=0.05)  # 2 m line, 5 cm either side


def test_json_record_and_errors() -> None:
    xyz = np.zeros((4, 32, 3), np.float32)
    labels = np.zeros((4, 32), np.int32)
    for k, (x, y) in enumerate([(5, 0), (6, 0), (6, 1), (5, 1)]):
        xyz[1, k] = (x, y, -1.0 + 0.1 * k)
        labels[1, k] = 1
    (o,) = extract_obstacles(_ri(xyz), labels)
    d = o.to_dict()
    assert list(d) == ["footprint", "z_min", "z_max", "points", "distance"]
    assert len(d["footprint"]) == 4 and d["footprint"][0] != d["footprint"][-1]
    assert shapely.Polygon(d["footprint"]).exterior.is_ccw
    assert d["points"] == 4 and d["distance"] == pytest.approx(5.0) and d["z_max"] == pytest.approx(-0.7)
    json.dumps(d)
    gap = labels * 2  # label 1 missing
    with pytest.raises(ValueError, match="consecutive"):
        extract_obstacles(_ri(xyz), gap)
    with pytest.raises(ValueError, match="shape"):
        extract_obstacles(_ri(xyz), labels[:, :5])
    assert extract_obstacles(_ri(xyz), np.zeros_like(labels)) == []
    negative = labels.copy()
    negative[2, 7] = -3
    with pytest.raises(ValueError, match=">= 0, got -3"):
        extract_obstacles(_ri(xyz), negative)
    # any integer dtype is accepted (the kernel runs on int32 / int64)
    assert [o.n_points for o in extract_obstacles(_ri(xyz), labels.astype(np.uint8))] == [4]


def test_annotated_box_geometry() -> None:
    box = AnnotatedBox("car", (10.0, 0.0, -1.0), (4.0, 2.0, 1.5), math.pi / 2)
    # rotated 90°: 4 m along y, 2 m along x
    assert box.footprint().bounds == pytest.approx((9.0, -2.0, 11.0, 2.0))
    assert box.distance_m == pytest.approx(9.0)
    assert box.apparent_width_m() == pytest.approx(4.0)
    pts = np.array([[10.0, 1.9, -1.0], [10.0, 2.1, -1.0], [10.0, 0.0, -0.2], [11.05, 0.0, -1.0]])  # z -0.2: 5 cm above the top
    np.testing.assert_array_equal(box.contains(pts), [True, False, False, False])
    np.testing.assert_array_equal(box.contains(pts, margin_m=0.15), [True, True, True, True])


def test_covering_obstacle_needs_points_inside() -> None:
    box = AnnotatedBox("car", (10.0, 0.0, -1.0), (4.0, 2.0, 1.5), 0.0)
    xyz = np.zeros((4, 32, 3), np.float32)
    labels = np.zeros((4, 32), np.int32)
    for k in range(4):  # obstacle 1: 4 returns on the box's rear face
        xyz[k, 0] = (8.0, -0.5 + 0.3 * k, -1.2 + 0.2 * k)
        labels[k, 0] = 1
    for k in range(4):  # obstacle 2: a wall beside the box (footprint touches, no return inside)
        xyz[k, 5] = (8.0 + k, 1.2, -1.0)
        labels[k, 5] = 2
    obs = extract_obstacles(_ri(xyz), labels)
    assert covering_obstacle(box, obs).label == 1
    assert covering_obstacle(box, obs[1:]) is None
    assert covering_obstacle(box, obs[:1], min_points=5) is None


def test_load_annotations(nuscenes_annotations: Path, tmp_path: Path) -> None:
    boxes, meta = load_annotations(str(nuscenes_annotations))
    assert len(boxes) == 69 and "lidar_frame" in meta
    assert {b.label for b in boxes} >= {"car", "pedestrian", "truck", "barrier"}
    bad = tmp_path / "a.json"
    bad.write_text('{"boxes": [{"center_xyz": [1, 2], "size_xyz": [1, 1, 1], "yaw": 0}]}')
    with pytest.raises(AnnotationError, match=r"boxes\[0\]"):
        load_annotations(str(bad))
    bad.write_text("{not json")
    with pytest.raises(AnnotationError, match="not valid JSON"):
        load_annotations(str(bad))
    bad.write_text('{"boxes": [{"center_xyz": [1, 2, 3], "size_xyz": [1, 0, 1], "yaw": 0}]}')
    with pytest.raises(AnnotationError, match="must be > 0"):
        load_annotations(str(bad))


def test_hull_of_a_face_seen_head_on() -> None:
    """A noise-free ray-cast box returns long runs of points at one x (its rear face) plus its
    side; the hull must still be exact (the x-tie order once was an insertion sort)."""
    rows, cols = 48, 64
    xyz = np.zeros((rows, cols, 3), np.float32)
    labels = np.ones((rows, cols), np.int32)
    ys = np.linspace(-0.9, 0.9, cols - 8)
    for r in range(rows):
        xyz[r, : cols - 8, 0] = 20.0  # rear face: one x
        xyz[r, : cols - 8, 1] = ys[::-1] if r % 2 else ys
        xyz[r, cols - 8:, 0] = 20.0 + np.linspace(0.2, 4.5, 8)  # side face: one y
        xyz[r, cols - 8:, 1] = 0.9
        xyz[r, :, 2] = -1.5 + 0.03 * r
    (o,) = extract_obstacles(_ri(xyz), labels)
    expected = shapely.MultiPoint(xyz[..., :2].reshape(-1, 2).astype(float)).convex_hull
    assert o.footprint.symmetric_difference(expected).area < 1e-9
    assert o.footprint.area == pytest.approx(0.5 * 1.8 * 4.5, rel=1e-6)


@settings(max_examples=200, deadline=None)
@given(
    xy=st.lists(st.tuples(st.sampled_from([0.0, -0.0, 1.5, -1.5, 2.25, 1e-30, -1e-30, 3e5]) | st.floats(-100, 100, width=32),
                          st.sampled_from([0.0, -0.0, 1.5, -2.0]) | st.floats(-100, 100, width=32)), max_size=300),
)
def test_lexicographic_order_is_the_two_stable_sorts(xy) -> None:
    """The hull's one-sort (x, y) order equals a stable sort by x of a stable sort by y, ties
    (−0.0 = +0.0, duplicates) in index order, for float32-valued coordinates; up to 300 points,
    so that the hand-written sort's insertion runs and several merge widths are exercised."""
    from synsimplex.lidar.obstacles import _lexicographic_order

    pts = np.asarray(xy, dtype=np.float32).reshape(-1, 2).astype(np.float64)
    xs, ys = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    by_y = np.argsort(ys, kind="stable")
    np.testing.assert_array_equal(_lexicographic_order(xs, ys), by_y[np.argsort(xs[by_y], kind="stable")])
