"""Range-image projection: layout, drops, nearest return, consistency with the ray-caster."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.range_image import DROP_KEYS, column_of, project
from synsimplex.lidar.raycast import cast, ground_box, simulate
from synsimplex.lidar.sensors import LidarSpec, get_sensor

SMALL = LidarSpec(
    name="small",
    beam_inclinations_rad=tuple(math.radians(d) for d in (10.0, 5.0, 2.0, 0.0, -3.0, -8.0, -15.0, -25.0)),
    n_cols=64,
    mount_height_m=1.5,
    max_range_m=60.0,
    min_range_m=0.5,
)


def _expected_row(xyz: np.ndarray, spec: LidarSpec) -> np.ndarray:
    inc = np.arctan2(xyz[:, 2].astype(np.float64), np.hypot(xyz[:, 0].astype(np.float64), xyz[:, 1].astype(np.float64)))
    return np.argmin(np.abs(inc[:, None] - spec.inclinations[None, :]), axis=1)


coords = st.one_of(
    st.floats(-80, 80, width=32),
    st.sampled_from([0.0, float("nan"), float("inf"), -float("inf")]),
)


@st.composite
def random_clouds(draw, with_ring: bool):
    n = draw(st.integers(1, 300))
    xyz = draw(arrays(np.float32, (n, 3), elements=coords))
    if draw(st.booleans()):  # many points in few cells: exercises the nearest-return rule
        base = draw(arrays(np.float32, (3,), elements=st.floats(-30, 30, width=32)))
        scale = draw(arrays(np.float32, (n, 1), elements=st.floats(0.5, 2.0, width=32)))
        xyz = (base[None, :] * scale).astype(np.float32)
    ring = draw(arrays(np.int32, (n,), elements=st.integers(0, SMALL.n_beams - 1))) if with_ring else None
    order = draw(st.sampled_from(["bottom_up", "top_down"]))
    return PointCloud(xyz=xyz, ring=ring, ring_order=order, source="hyp")


@settings(max_examples=150, deadline=None)
@given(cloud=st.one_of(random_clouds(True), random_clouds(False)))
def test_projection_properties(cloud: PointCloud) -> None:
    ri = project(cloud, SMALL)
    n = len(cloud)
    # every point is either in the image or counted in exactly one drop reason
    assert set(ri.dropped) == set(DROP_KEYS)
    assert ri.n_valid + sum(ri.dropped.values()) == n
    valid = ri.valid
    assert np.array_equal(valid, ri.point_index >= 0)
    assert (ri.range_m[~valid] == 0).all() and (ri.xyz[~valid] == 0).all()
    rows, cols = np.nonzero(valid)
    idx = ri.point_index[rows, cols]
    assert len(np.unique(idx)) == idx.size
    p = cloud.xyz[idx].astype(np.float64)
    np.testing.assert_array_equal(ri.xyz[rows, cols], cloud.xyz[idx])
    r3 = np.linalg.norm(p, axis=1)
    np.testing.assert_allclose(ri.range_m[rows, cols], r3, rtol=1e-6)
    assert (r3 >= SMALL.min_range_m).all() and (r3 <= SMALL.max_range_m).all()
    # the right column and row
    assert np.array_equal(column_of(p, SMALL.n_cols), cols)
    if cloud.ring is None:
        assert np.array_equal(_expected_row(cloud.xyz[idx], SMALL), rows)
    else:
        ring = cloud.ring[idx]
        expect = SMALL.n_beams - 1 - ring if cloud.ring_order == "bottom_up" else ring
        assert np.array_equal(expect, rows)
    # nearest return kept: no in-range point of the same cell is closer
    fin = np.isfinite(cloud.xyz).all(axis=1)
    safe = np.where(fin[:, None], cloud.xyz.astype(np.float64), 0.0)
    all_r = np.where(fin, np.linalg.norm(safe, axis=1), np.inf)
    ok = fin & (all_r >= SMALL.min_range_m) & (all_r <= SMALL.max_range_m)
    if cloud.ring is None:
        inc = np.arctan2(cloud.xyz[:, 2], np.hypot(cloud.xyz[:, 0], cloud.xyz[:, 1]))
        ok &= (inc <= SMALL.inclinations[0] + 0.5 * (SMALL.inclinations[0] - SMALL.inclinations[1]) + 1e-9)
        ok &= (inc >= SMALL.inclinations[-1] - 0.5 * (SMALL.inclinations[-2] - SMALL.inclinations[-1]) - 1e-9)
    for i in np.flatnonzero(ok):
        q = cloud.xyz[i : i + 1].astype(np.float64)
        c = column_of(q, SMALL.n_cols)[0]
        if cloud.ring is None:
            r = _expected_row(cloud.xyz[i : i + 1], SMALL)[0]
        else:
            r = SMALL.n_beams - 1 - cloud.ring[i] if cloud.ring_order == "bottom_up" else cloud.ring[i]
        assert valid[r, c], "an in-range point's cell must not be empty"
        assert ri.range_m[r, c] <= np.float32(all_r[i]) * (1 + 1e-6)


def test_drop_reasons_are_counted() -> None:
    xyz = np.array(
        [
            [np.nan, 0, 0],  # nonfinite
            [np.inf, 0, 0],  # nonfinite
            [0.1, 0, 0],  # too close
            [0, 0, 0],  # range 0: too close (0 stays the empty marker)
            [100, 0, 0],  # out of range
            [5, 0, 5],  # 45° up: off the beam table (top beam 10°, half spacing 2.5°)
            [10, 0, 0],  # kept (row of 0°)
            [12, 0, 0],  # same cell, farther: duplicate
            [8, 0, 0],  # same cell, nearer: replaces, duplicate
        ],
        dtype=np.float32,
    )
    ri = project(PointCloud(xyz=xyz), SMALL)
    assert ri.dropped == {"nonfinite": 2, "too_close": 2, "out_of_range": 1, "off_beam": 1, "bad_ring": 0, "duplicate_cell": 2}
    assert ri.n_valid == 1
    assert ri.range_m[3, 0] == pytest.approx(8.0) and ri.point_index[3, 0] == 8


def test_ring_orders_map_to_rows() -> None:
    xyz = np.array([[10, 0, -1], [0, 10, -1]], dtype=np.float32)
    bottom = project(PointCloud(xyz=xyz, ring=np.array([0, 7]), ring_order="bottom_up"), SMALL)
    assert bottom.valid[7, 0] and bottom.valid[0, SMALL.n_cols // 4]
    top = project(PointCloud(xyz=xyz, ring=np.array([0, 7]), ring_order="top_down"), SMALL)
    assert top.valid[0, 0] and top.valid[7, SMALL.n_cols // 4]


def test_azimuth_convention() -> None:
    # column c covers [c, c+1)·2π/n from +x counter-clockwise; -y (az just below 2π) is the last quarter
    xyz = np.array([[10, 0, 0], [0, 10, 0], [-10, 0, 0], [0, -10, 0], [10, -1e-4, 0]], dtype=np.float32)
    ri = project(PointCloud(xyz=xyz), SMALL)
    n = SMALL.n_cols
    for i, c in enumerate([0, n // 4, n // 2, 3 * n // 4, n - 1]):
        assert ri.point_index[3, c] == i


def test_bad_ring_raises_or_drops() -> None:
    xyz = np.array([[10, 0, 0], [0, 10, 0]], dtype=np.float32)
    cloud = PointCloud(xyz=xyz, ring=np.array([3, 40]), ring_order="top_down", source="scan.pcd")
    with pytest.raises(PointCloudError, match=r"scan\.pcd: ring index 40 at point 1 .*'small' \(rings 0\.\.7\)"):
        project(cloud, SMALL)
    ri = project(cloud, SMALL, on_bad_ring="drop")
    assert ri.dropped["bad_ring"] == 1 and ri.n_valid == 1


def test_empty_cloud_and_wrong_types() -> None:
    with pytest.raises(PointCloudError, match="empty"):
        project(PointCloud(xyz=np.zeros((0, 3), np.float32), source="e"), SMALL)
    with pytest.raises(PointCloudError, match="needs a PointCloud"):
        project(np.zeros((3, 3)), SMALL)  # type: ignore[arg-type]
    with pytest.raises(PointCloudError, match="needs a LidarSpec"):
        project(PointCloud(xyz=np.ones((1, 3))), "hdl32")  # type: ignore[arg-type]


@pytest.mark.parametrize("sensor", ["hdl32", "hdl64", "waymo-top"])
@pytest.mark.parametrize("use_ring", [True, False])
def test_every_simulated_return_lands_in_its_own_ray_cell(sensor: str, use_ring: bool) -> None:
    spec = get_sensor(sensor)
    boxes = [ground_box(spec.mount_height_m, 8.0, 2.0, 4.0, 1.8, 1.5, yaw_rad=0.3), ground_box(spec.mount_height_m, -5.0, -6.0, 0.6, 0.6, 1.8)]
    rc = cast(spec, boxes)
    cloud = simulate(spec, boxes)
    if not use_ring:
        cloud = PointCloud(xyz=cloud.xyz, source="no ring")
    ri = project(cloud, spec)
    assert ri.dropped["duplicate_cell"] == 0 and ri.dropped["off_beam"] == 0
    np.testing.assert_array_equal(ri.valid, rc.hit_id != -1)
    np.testing.assert_allclose(ri.range_m, rc.range_m, rtol=1e-5, atol=1e-5)
