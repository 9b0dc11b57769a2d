"""LidarDetector and DetectorConfig: validation, a simulated street scene, random clouds never crash."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.annotated_boxes import AnnotatedBox, covering_obstacle
from synsimplex.lidar.pipeline import STAGES, ConfigError, DetectorConfig, LidarDetector, time_detector
from synsimplex.lidar.raycast import GROUND_HIT, cast, ground_box, simulate
from synsimplex.lidar.sensors import get_sensor

HDL64 = get_sensor("hdl64")
HDL32 = get_sensor("hdl32")


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("ground_angle_deg", 0.0, r"ground_angle_deg must be in \(0, 90\) degrees, got 0.0"),
        ("ground_angle_deg", 90, "ground_angle_deg"),
        ("ground_angle_deg", float("nan"), "ground_angle_deg"),
        ("beta_deg", -5, "beta_deg"),
        ("beta_deg", "10", "beta_deg must be a number"),
        ("ground_method", "prbonn", "ground_method must be one of.*'prbonn'"),
        ("smooth_window", 4, "smooth_window must be odd and >= 3, got 4"),
        ("smooth_window", 1, "smooth_window"),
        ("min_cluster_size", 0, "min_cluster_size must be a positive integer, got 0"),
        ("max_cluster_size", 10.5, "max_cluster_size must be a positive integer"),
        ("min_cluster_size", True, "min_cluster_size"),
        ("lowest_ground_tol_m", -0.1, "lowest_ground_tol_m"),
    ],
)
def test_config_validation(field: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        DetectorConfig(**{field: value})


def test_config_is_frozen_and_min_le_max() -> None:
    cfg = DetectorConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.beta_deg = 5.0  # type: ignore[misc]
    with pytest.raises(ConfigError, match=r"min_cluster_size \(50\) must be <= max_cluster_size \(20\)"):
        DetectorConfig(min_cluster_size=50, max_cluster_size=20)
    with pytest.raises(ConfigError, match="LidarSpec"):
        LidarDetector("hdl64")  # type: ignore[arg-type]


STREET = [
    ("car ahead", 12.0, -1.5, 4.5, 1.9, 1.5, 0.0),
    ("car ahead left", 25.0, 3.5, 4.6, 1.9, 1.6, 0.2),
    ("car behind", -15.0, 0.0, 4.5, 1.8, 1.45, 0.0),
    ("truck", 40.0, -2.0, 10.0, 2.6, 3.5, 0.0),
    ("pedestrian", 8.0, 4.0, 0.6, 0.6, 1.75, 0.0),
    ("wall left", 20.0, 10.0, 40.0, 0.3, 3.0, 0.0),
    ("wall right", 20.0, -10.0, 40.0, 0.3, 3.0, 0.0),
]


def street_boxes(spec):
    return [ground_box(spec.mount_height_m, x, y, ln, w, h, yaw_rad=yaw) for _, x, y, ln, w, h, yaw in STREET]


@pytest.mark.parametrize("method, noise_m", [("verified", 0.0), ("smoothed", 0.01)])
def test_street_scene_every_object_detected(method: str, noise_m: float) -> None:
    boxes = street_boxes(HDL64)
    cloud = simulate(HDL64, boxes, noise_std_m=noise_m, rng=np.random.default_rng(0))
    det = LidarDetector(HDL64, DetectorConfig(ground_method=method)).detect(cloud)
    assert set(det.timing_ms) == set(STAGES) and all(v >= 0 for v in det.timing_ms.values())
    assert det.labels.dtype == np.int32 and det.ground.shape == HDL64.shape
    for (name, *_), b in zip(STREET, boxes):
        ann = AnnotatedBox(name, b.center_xyz, b.size_xyz, b.yaw_rad)
        assert covering_obstacle(ann, det.obstacles, min_points=10) is not None, name
    if noise_m:
        return
    # exact scene without noise: every clustered return is a box return, or (verified: the column
    # scan stops at the first obstacle pixel) ground seen over a box, above a box return in its column
    rc = cast(HDL64, boxes)
    rows = np.arange(HDL64.n_beams)[:, None]
    lowest_box_row = np.where(rc.hit_id >= 0, rows, -1).max(axis=0)
    clustered = det.labels > 0
    shadow = (rc.hit_id == GROUND_HIT) & (rows < lowest_box_row[None, :])
    assert not (clustered & ~(rc.hit_id >= 0) & ~shadow).any()


def test_smoothed_swallows_a_grazing_wall_verified_does_not() -> None:
    """Why ``verified`` is the default (docs/design.md "Making the guarantee true"): on the exact street
    scene, the wall's base seen at grazing incidence gives a gradual α ramp across columns, the
    smoothed BFS climbs it onto the wall (uniform α = 90°) and from there onto the pedestrian beside
    it. The verified column scan never lets a face pixel become ground from above."""
    boxes = street_boxes(HDL64)
    cloud = simulate(HDL64, boxes)
    names = [n for n, *_ in STREET]
    ped = boxes[names.index("pedestrian")]
    ann = AnnotatedBox("pedestrian", ped.center_xyz, ped.size_xyz, ped.yaw_rad)
    verified = LidarDetector(HDL64).detect(cloud)
    smoothed = LidarDetector(HDL64, DetectorConfig(ground_method="smoothed")).detect(cloud)
    assert covering_obstacle(ann, verified.obstacles, min_points=10) is not None
    assert covering_obstacle(ann, smoothed.obstacles, min_points=1) is None


def test_detection_json_contract() -> None:
    det = LidarDetector(HDL64).detect(simulate(HDL64, street_boxes(HDL64)[:2]))
    d = det.to_dict()
    assert list(d) == ["obstacles", "timing_ms"]
    assert set(d["timing_ms"]) == set(STAGES)
    for o in d["obstacles"]:
        assert list(o) == ["footprint", "z_min", "z_max", "points", "distance"]
        assert all(len(v) == 2 for v in o["footprint"]) and o["points"] >= 10


def test_time_detector_reports_medians() -> None:
    t = time_detector(LidarDetector(HDL32), simulate(HDL32, street_boxes(HDL32)[:1]), repeats=3, warmup_runs=1)
    assert set(t) == set(STAGES) and t["total"] >= t["projection"]


def test_empty_cloud_is_an_error() -> None:
    with pytest.raises(PointCloudError, match="empty"):
        LidarDetector(HDL32).detect(PointCloud(xyz=np.zeros((0, 3), np.float32)))


coords = st.one_of(st.floats(-60, 60, width=32), st.sampled_from([0.0, float("nan"), float("inf")]))


@settings(max_examples=40, deadline=None)
@given(
    xyz=st.integers(1, 2000).flatmap(lambda n: arrays(np.float32, (n, 3), elements=coords)),
    method=st.sampled_from(["verified", "smoothed"]),
    with_ring=st.booleans(),
    min_size=st.integers(1, 5),
)
def test_random_clouds_never_crash(xyz: np.ndarray, method: str, with_ring: bool, min_size: int) -> None:
    ring = (np.arange(len(xyz)) % HDL32.n_beams).astype(np.int32) if with_ring else None
    cloud = PointCloud(xyz=xyz, ring=ring, source="random")
    det = LidarDetector(HDL32, DetectorConfig(ground_method=method, min_cluster_size=min_size)).detect(cloud)
    ri = det.range_image
    assert ri.n_valid + sum(ri.dropped.values()) == len(xyz)
    assert not (det.ground & ~ri.valid).any() and not ((det.labels > 0) & (det.ground | ~ri.valid)).any()
    assert sum(o.n_points for o in det.obstacles) == int((det.labels > 0).sum())
    for o in det.obstacles:
        assert o.footprint.is_valid and o.footprint.area > 0 and np.isfinite(o.distance_m)


def _same_detection(a, b) -> None:
    np.testing.assert_array_equal(a.ground, b.ground)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert len(a.obstacles) == len(b.obstacles)
    for oa, ob in zip(a.obstacles, b.obstacles):
        assert oa.footprint.equals_exact(ob.footprint, 0.0)
        np.testing.assert_array_equal(oa.points, ob.points)
        assert (oa.z_min_m, oa.z_max_m, oa.n_points, oa.closest_point, oa.distance_m, oa.label) == (
            ob.z_min_m, ob.z_max_m, ob.n_points, ob.closest_point, ob.distance_m, ob.label)


_boxes = st.lists(
    st.tuples(st.floats(-50.0, 50.0), st.floats(-25.0, 25.0), st.floats(0.3, 8.0), st.floats(0.3, 3.0),
              st.floats(0.2, 3.5), st.floats(-3.2, 3.2)),
    max_size=5,
)


@settings(max_examples=40, deadline=None)
@given(
    sensor=st.sampled_from(["carla-64", "hdl64", "vlp16"]),
    params=_boxes,
    min_size=st.sampled_from([1, 10]),
    tol=st.sampled_from([0.0, 0.2]),
)
def test_frames_with_a_delta_detect_exactly_as_whole_frames(sensor, params, min_size, tol) -> None:
    """A noise-free simulated frame carries a FrameDelta; the detector then redoes only its changed
    columns. Same ground mask, labels and obstacles (bit for bit) as detecting the whole frame."""
    import dataclasses

    from synsimplex.lidar.raycast import simulate_range_image

    spec = get_sensor(sensor)
    boxes = [ground_box(spec.mount_height_m, x, y, ln, w, h, yaw_rad=yaw) for x, y, ln, w, h, yaw in params]
    try:
        ri = simulate_range_image(spec, boxes)
    except PointCloudError:  # the sensor sits inside a box
        return
    det = LidarDetector(spec, DetectorConfig(min_cluster_size=min_size, lowest_ground_tol_m=tol))
    assert det._clean_base_ground(ri) is not None  # the incremental path is the one taken
    _same_detection(det.detect(ri), det.detect(dataclasses.replace(ri, delta=None)))


def test_a_delta_on_a_base_with_obstacles_takes_the_whole_frame_path() -> None:
    """A (truthful) delta whose base still has something to cluster cannot be detected column by
    column; the detector sees that and detects the whole frame."""
    import dataclasses

    from synsimplex.lidar.range_image import FrameDelta
    from synsimplex.lidar.raycast import simulate_range_image

    spec = get_sensor("hdl64")
    a = ground_box(spec.mount_height_m, 15.0, -4.0, 4.5, 2.0, 1.6)
    b = ground_box(spec.mount_height_m, 25.0, 3.0, 4.5, 2.0, 1.6)
    base = dataclasses.replace(simulate_range_image(spec, [a]), delta=None)
    frame = simulate_range_image(spec, [a, b])
    columns = np.flatnonzero((frame.range_m != base.range_m).any(axis=0)).astype(np.int64)
    derived = dataclasses.replace(frame, delta=FrameDelta(base, columns, frame.range_m, frame.xyz))
    assert derived.delta.holds_for(derived)
    det = LidarDetector(spec)
    assert det._clean_base_ground(derived) is None
    got = det.detect(derived)
    assert len(got.obstacles) >= 2  # both boxes (a box may split into faces)
    _same_detection(got, det.detect(dataclasses.replace(frame, delta=None)))
    smoothed = LidarDetector(spec, DetectorConfig(ground_method="smoothed"))  # not a per-column rule
    assert smoothed._clean_base_ground(frame) is None
