"""Overhead clearance (lidar/overhead.py): sound only where the beam below passed under the part.

Edge case with a mutant: a thin sign whose underside hangs between two beams, just below the
required clearance, has its lowest return above it; the naive z_min rule calls it overhead, the
derived rule must not."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar import overhead as oh
from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
from synsimplex.lidar.raycast import ground_box, simulate_range_image
from synsimplex.lidar.sensors import get_sensor

SPEC = get_sensor("hdl64")
H = SPEC.mount_height_m
X_SIGN = 10.0  # m, the sign's centre (beams passing under it hit the ground within range)
SIGN_LENGTH = 0.2  # m along x: thin, so no upward beam reaches its underside


def _beam_heights(rho: float) -> np.ndarray:
    """Height above ground (m) of every beam at horizontal distance rho."""
    return H + rho * np.tan(np.asarray(SPEC.beam_inclinations_rad))


def _sign_verdict(underside_m: float, required_m: float) -> oh.OverheadVerdict:
    sign = ground_box(H, X_SIGN, 0.0, SIGN_LENGTH, 3.0, 0.8, gap_m=underside_m)
    ri = simulate_range_image(SPEC, [sign])
    det = LidarDetector(SPEC, DetectorConfig(min_cluster_size=3)).detect(ri)
    near = [o for o in det.obstacles if abs(o.closest_point[0] - (X_SIGN - SIGN_LENGTH / 2)) < 0.05]
    assert len(near) == 1
    return oh.obstacle_overhead(ri, det.labels, near[0].label, ego_height_m=required_m - 0.2, clearance_m=0.2)


def _edge_geometry() -> tuple[float, float]:
    """(underside, required): the underside 2 cm above a descending beam's height at the sign, the
    required height 1 cm below the next beam up — so the lowest return is above the required height
    while the underside is below it."""
    h = _beam_heights(X_SIGN - SIGN_LENGTH / 2)
    k = int(np.flatnonzero((h < 1.2) & (np.asarray(SPEC.beam_inclinations_rad) < -0.03))[0])  # hits ground < 60 m
    return float(h[k] + 0.02), float(h[k - 1] - 0.01)


def test_sign_just_too_low_is_not_overhead() -> None:
    underside, required = _edge_geometry()
    assert underside < required
    v = _sign_verdict(underside, required)
    assert not v.overhead and v.underside_bound_m < required
    assert v.underside_bound_m <= underside + 1e-6  # the bound never exceeds the truth


def test_naive_z_min_mutant_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """The naive rule (underside = lowest return) calls the same sign overhead: the edge test
    above would fail with it."""
    underside, required = _edge_geometry()
    monkeypatch.setattr(oh, "underside_bound_m", lambda z_low, *a: z_low)
    assert _sign_verdict(underside, required).overhead


def test_high_sign_is_overhead() -> None:
    required = 1.0
    v = _sign_verdict(required + 0.3, required)
    assert v.overhead and required <= v.underside_bound_m <= required + 0.3


def test_no_evidence_means_not_overhead() -> None:
    args = dict(mount_height_m=H, ego_height_m=1.5, clearance_m=0.3)
    assert not oh.overhead_clearance(5.0, 10, 10.5, None, None, **args).overhead  # bottom beam
    assert not oh.overhead_clearance(5.0, 10, 10.5, -0.01, None, **args).overhead  # dropout below
    v = oh.overhead_clearance(5.0, 10, 10.5, -0.01, 10.2, **args)  # lower beam hit nearer: maybe the part
    assert not v.overhead and "not beyond" in v.reason
    assert oh.overhead_clearance(5.0, 10, 10.5, 0.01, 80.0, **args).overhead


@settings(max_examples=200, deadline=None)
@given(
    rho=st.floats(1.0, 80.0), depth=st.floats(0.0, 5.0), beta=st.floats(-0.4, 0.4),
    lift=st.floats(0.0, 3.0), underside=st.floats(0.0, 8.0),
)
def test_bound_is_below_every_point_above_the_ray(rho, depth, beta, lift, underside) -> None:
    """Oracle: a part above the free ray segment over [rho, rho+depth] has every point at height >=
    the ray's height there; the bound is <= the lowest such point (property, independent sampling)."""
    far = rho + depth
    ray = H + np.linspace(rho, far, 50) * math.tan(beta)
    lowest_possible = float(ray.min())
    z_low = max(lowest_possible, underside) + lift
    u = oh.underside_bound_m(z_low, rho, far, beta, H)
    assert u <= lowest_possible + 1e-9 or u <= z_low


@pytest.mark.parametrize(
    "field, kw",
    [("lowest_return_height_m", {"lowest_return_height_m": float("nan")}),
     ("far_distance_m", {"far_distance_m": 1.0}),
     ("clearance_m", {"clearance_m": -0.1}),
     ("beam_below_rad", {"beam_below_rad": 2.0})],
)
def test_bad_input_names_the_field(field, kw) -> None:
    args = dict(lowest_return_height_m=5.0, near_distance_m=10.0, far_distance_m=10.5, beam_below_rad=-0.01,
                beam_below_range_m=80.0, mount_height_m=H, ego_height_m=1.5, clearance_m=0.3)
    args.update(kw)
    with pytest.raises(oh.OverheadError, match=field):
        oh.overhead_clearance(**args)


def _overhead_whole_image(range_image, labels, label, ego_height_m, clearance_m):
    """obstacle_overhead as it was before issue 19's fifth pass: the horizontal ranges of the whole
    image computed per obstacle (the oracle of the per-pixel form)."""
    spec = range_image.spec
    rows, cols = np.nonzero(labels == label)
    h, incl = float(spec.mount_height_m), spec.beam_inclinations_rad
    rho_img = np.hypot(range_image.xyz[..., 0], range_image.xyz[..., 1])
    worst = None
    for c in np.unique(cols):
        in_col = rows[cols == c]
        r_low = int(in_col.max())
        rho = rho_img[in_col, c]
        near, far = float(rho.min()), float(rho.max())
        z_low = float(range_image.xyz[in_col, c, 2].min()) + h
        while r_low + 1 < spec.n_beams and range_image.range_m[r_low + 1, c] > 0.0 and (
                near - oh.SAME_PART_M <= rho_img[r_low + 1, c] <= far + oh.SAME_PART_M):
            r_low += 1
            near, far = min(near, float(rho_img[r_low, c])), max(far, float(rho_img[r_low, c]))
            z_low = min(z_low, float(range_image.xyz[r_low, c, 2]) + h)
        below = r_low + 1 if r_low + 1 < spec.n_beams else None
        below_range = float(rho_img[below, c]) if below is not None and range_image.range_m[below, c] > 0.0 else None
        v = oh.overhead_clearance(z_low, near, far, None if below is None else float(incl[below]), below_range, h,
                                  ego_height_m, clearance_m)
        if worst is None or v.underside_bound_m < worst.underside_bound_m or not v.overhead:
            worst = v
        if not v.overhead:
            break
    return worst


@settings(max_examples=25, deadline=None)
@given(x=st.floats(6.0, 30.0), y=st.floats(-4.0, 4.0), bottom=st.floats(0.3, 5.0), depth=st.floats(0.2, 3.0),
       ego_h=st.floats(1.2, 2.5))
def test_the_per_pixel_ranges_give_the_whole_image_verdicts(x, y, bottom, depth, ego_h) -> None:
    """Every cluster of a ray-cast frame with a hanging box: the same verdict (flag, bound, reason)
    as the whole-image form."""
    spec = get_sensor("hdl32")
    hanging = ground_box(spec.mount_height_m, x, y, depth, 2.0, 0.8, gap_m=bottom)
    standing = ground_box(spec.mount_height_m, x + 8.0, -y, 1.0, 1.5, 1.2)
    frame = simulate_range_image(spec, [hanging, standing])
    det = LidarDetector(spec, DetectorConfig(min_cluster_size=3)).detect(frame)
    assert det.obstacles
    for o in det.obstacles:
        got = oh.obstacle_overhead(det.range_image, det.labels, int(o.label), ego_h, 0.3)
        want = _overhead_whole_image(det.range_image, det.labels, int(o.label), ego_h, 0.3)
        assert got == want


def test_the_per_pixel_ranges_give_the_whole_image_verdicts_on_the_nuscenes_sweep() -> None:
    """The same on a real sweep (nuScenes, CC BY-NC-SA): ~100 clusters, some overhead."""
    from pathlib import Path

    from synsimplex.lidar.io import read_nuscenes_bin

    path = Path(__file__).resolve().parents[3] / "shared" / "data" / "nuscenes-demo" / "LIDAR_TOP.pcd.bin"
    spec = get_sensor("hdl32")
    det = LidarDetector(spec, DetectorConfig()).detect(read_nuscenes_bin(path))
    verdicts = [oh.obstacle_overhead(det.range_image, det.labels, int(o.label), 1.6, 0.3) for o in det.obstacles]
    assert len(verdicts) > 50
    assert verdicts == [_overhead_whole_image(det.range_image, det.labels, int(o.label), 1.6, 0.3)
                        for o in det.obstacles]


def test_the_batched_verdicts_are_the_one_by_one_verdicts() -> None:
    """obstacles_overhead (the safety layer's ingest: every candidate of a frame in one pass) gives
    each label obstacle_overhead's verdict, and a label with no pixel its error."""
    signs = [ground_box(H, X_SIGN, y, SIGN_LENGTH, 3.0, 0.8, gap_m=gap) for y, gap in ((-8.0, 1.3), (0.0, 1.35), (8.0, 0.5))]
    boxes = signs + [ground_box(H, 16.0, 4.0, 1.0, 1.5, 1.2)]
    det = LidarDetector(SPEC, DetectorConfig(min_cluster_size=3)).detect(simulate_range_image(SPEC, boxes))
    labels = [int(o.label) for o in det.obstacles]
    assert len(labels) >= 3
    missing = max(labels) + 7
    got = oh.obstacles_overhead(det.range_image, det.labels, labels[::-1] + [missing], 0.8, 0.2)
    for label in labels:
        assert got[label] == oh.obstacle_overhead(det.range_image, det.labels, label, 0.8, 0.2)
    assert isinstance(got[missing], oh.OverheadError)
    assert any(v.overhead for k, v in got.items() if k != missing)  # both outcomes are exercised
    assert not all(v.overhead for k, v in got.items() if k != missing)
