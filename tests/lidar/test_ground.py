"""Ground removal: the verified column scan, the lowest-pixel rule, holes, PRBonn's smoothed variant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from synsimplex.lidar.ground import GroundError, ground_mask, savgol_coefficients
from synsimplex.lidar.ground_methods import METHODS
from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.range_image import project
from synsimplex.lidar.raycast import GROUND_HIT, cast, ground_box, simulate
from synsimplex.lidar.sensors import LidarSpec, get_sensor

HDL64 = get_sensor("hdl64")
SMALL = LidarSpec(
    name="small",
    beam_inclinations_rad=tuple(math.radians(d) for d in (2.0, 0.0, -2.0, -4.0, -6.0, -9.0, -12.0, -16.0)),
    n_cols=90,
    mount_height_m=1.5,
    max_range_m=80.0,
)


def cone_cloud(spec: LidarSpec, slope_deg: float) -> PointCloud:
    """Returns on the surface z = −H + tan(slope)·ρ (a ramp rising away from the sensor in every
    direction), one per ray that hits it: consecutive returns of a column are exactly slope_deg apart."""
    az = (np.arange(spec.n_cols) + 0.5) * spec.azimuth_resolution_rad
    pts, rings = [], []
    for r, inc in enumerate(spec.inclinations):
        den = math.tan(math.radians(slope_deg)) - math.tan(inc)
        if den <= 0:
            continue
        rho = spec.mount_height_m / den
        if math.hypot(rho, rho * math.tan(inc)) > spec.max_range_m:
            continue
        z = rho * math.tan(inc)
        pts.append(np.c_[rho * np.cos(az), rho * np.sin(az), np.full(az.size, z)])
        rings.append(np.full(az.size, r))
    return PointCloud(xyz=np.vstack(pts), ring=np.concatenate(rings), ring_order="top_down", source="cone")


def _columns_are_prefixes(ground: np.ndarray, valid: np.ndarray) -> bool:
    """In every column, the ground pixels are the lowest valid pixels (a prefix from the bottom)."""
    for c in range(valid.shape[1]):
        rows = np.flatnonzero(valid[:, c])[::-1]  # bottom first
        g = ground[rows, c]
        if g.size and np.any(~g[:-1] & g[1:]):
            return False
    return True


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("sensor", ["hdl64", "hdl32", "vlp16"])
def test_flat_ground_is_all_ground(method: str, sensor: str) -> None:
    spec = get_sensor(sensor)
    ri = project(simulate(spec, []), spec)
    g = ground_mask(ri, method=method)
    assert ri.n_valid > 0 and np.array_equal(g, ri.valid)


def test_holes_are_skipped_not_points_at_the_origin() -> None:
    # 40 % dropout: many columns have empty cells between ground returns. If an empty cell entered
    # the angle computation as a point at the origin, α would be ~|z|/ρ-steep and the scan would stop.
    cloud = simulate(HDL64, [], dropout=0.4, rng=np.random.default_rng(3))
    ri = project(cloud, HDL64)
    assert np.array_equal(ground_mask(ri, method="verified"), ri.valid)
    # smoothed: the BFS links adjacent pixels only, so a ground return walled in by holes may stay
    # non-ground (a false positive); the α image itself skips the holes, so nearly all is ground
    ri = project(simulate(HDL64, [], dropout=0.1, rng=np.random.default_rng(3)), HDL64)
    gs = ground_mask(ri, method="smoothed")
    assert not (gs & ~ri.valid).any() and gs.sum() >= 0.995 * ri.n_valid


def test_threshold_semantics_on_a_ramp() -> None:
    ri = project(cone_cloud(SMALL, 8.0), SMALL)
    assert np.array_equal(ground_mask(ri, threshold_deg=10.0, method="verified"), ri.valid)
    steep = ground_mask(ri, threshold_deg=5.0, method="verified")
    # α = 8° ≥ 5°: only each column's lowest return can be ground (by the height test), nothing above it
    assert steep.sum(axis=0).max() <= 1
    assert _columns_are_prefixes(steep, ri.valid)


def test_box_face_is_not_ground_and_scan_stops() -> None:
    H = HDL64.mount_height_m
    boxes = [ground_box(H, 10.0, 0.0, 4.5, 1.9, 1.5), ground_box(H, 0.0, -15.0, 1.0, 1.0, 0.5)]
    rc = cast(HDL64, boxes)
    ri = project(simulate(HDL64, boxes), HDL64)
    g = ground_mask(ri, method="verified")
    box = rc.hit_id >= 0
    # at most the one box return touching the ground plane per column may be ground
    assert (g & box).sum(axis=0).max() <= 1
    assert (box & ~g).sum() >= box.sum() - box.any(axis=0).sum()
    # the ground in front of the boxes stays ground; everything above the first obstacle pixel is not
    cols = np.flatnonzero(box.any(axis=0))
    for c in cols:
        first_box_row = np.flatnonzero(box[:, c]).max()  # lowest box return of the column
        below = (rc.hit_id[:, c] == GROUND_HIT) & (np.arange(HDL64.n_beams) > first_box_row)
        assert g[below, c].all()
    assert not (g[:, cols] & (np.arange(HDL64.n_beams)[:, None] < np.array([np.flatnonzero(box[:, c]).max() for c in cols])[None, :]) & ~box[:, cols]).any()
    assert _columns_are_prefixes(g, ri.valid)


def _single_return_image(z: float, extra_above: tuple[float, float] | None = None):
    pts = [[10.0, 0.0, z]]
    if extra_above is not None:
        pts.append([extra_above[0], 0.0, extra_above[1]])
    return project(PointCloud(xyz=np.array(pts, np.float32)), SMALL)


def test_lowest_pixel_rule() -> None:
    H = SMALL.mount_height_m
    # lone return close to the ground plane: ground; far above it: not ground
    assert ground_mask(_single_return_image(-H + 0.1), method="verified").sum() == 1
    assert ground_mask(_single_return_image(-H + 0.1), lowest_tol_m=0.05, method="verified").sum() == 0
    assert ground_mask(_single_return_image(-H + 1.0), method="verified").sum() == 0
    # a lowest return off the plane is ground when the segment to the return above is flat ...
    ri = project(PointCloud(xyz=np.array([[4.0, 0, -H + 0.5], [8.0, 0, -H + 0.6]], np.float32)), SMALL)
    assert ground_mask(ri, method="verified").sum() == 2
    # ... and not when it is steep (a vertical face with no ground below it in the column)
    ri = project(PointCloud(xyz=np.array([[4.0, 0, -H + 0.5], [4.0, 0, -H + 0.8]], np.float32)), SMALL)
    assert ground_mask(ri, method="verified").sum() == 0


coords = st.floats(-40, 40, width=32)


@settings(max_examples=80, deadline=None)
@given(xyz=st.integers(1, 400).flatmap(lambda n: arrays(np.float32, (n, 3), elements=coords)), thr=st.floats(1.0, 45.0))
def test_verified_invariants_on_random_clouds(xyz: np.ndarray, thr: float) -> None:
    ri = project(PointCloud(xyz=xyz), SMALL)
    g = ground_mask(ri, threshold_deg=thr, method="verified")
    valid = ri.valid
    assert g.dtype == np.bool_ and not (g & ~valid).any()
    assert _columns_are_prefixes(g, valid)
    rho = np.hypot(ri.xyz[..., 0].astype(np.float64), ri.xyz[..., 1].astype(np.float64))
    z = ri.xyz[..., 2].astype(np.float64)
    t = math.tan(math.radians(thr))
    for c in range(SMALL.n_cols):
        rows = np.flatnonzero(valid[:, c])[::-1]
        for k in range(1, rows.size):
            a, b = rows[k], rows[k - 1]
            if g[a, c]:  # a ground pixel above the lowest: flat w.r.t. the next valid pixel below
                assert abs(z[a, c] - z[b, c]) < t * abs(rho[a, c] - rho[b, c])
            elif g[b, c]:  # the scan stopped here: the segment is steep
                assert not abs(z[a, c] - z[b, c]) < t * abs(rho[a, c] - rho[b, c])
    gs = ground_mask(ri, threshold_deg=thr, method="smoothed")
    assert not (gs & ~valid).any()


def test_savgol_taps_match_prbonn() -> None:
    """The taps are the doubles nearest PRBonn's fractions (each rounded once: the same on every CPU,
    which scipy's least-squares taps are not), and scipy's to a few ulps for every window."""
    from fractions import Fraction

    from scipy.signal import savgol_coeffs

    for window, (ints, den) in {5: ([-3, 12, 17, 12, -3], 35), 7: ([-2, 3, 6, 7, 6, 3, -2], 21),
                                9: ([-21, 14, 39, 54, 59, 54, 39, 14, -21], 231)}.items():
        assert savgol_coefficients(window).tolist() == [float(Fraction(k, den)) for k in ints]
    for window in range(3, 42, 2):
        taps = savgol_coefficients(window)
        np.testing.assert_allclose(taps, savgol_coeffs(window, 2), rtol=0, atol=4e-15)
        assert not taps.flags.writeable and taps.shape == (window,)
    for bad in (4, 1, 2.5, True):  # an even window would give window - 1 taps: refused, as ground_mask refuses it
        with pytest.raises(GroundError, match="odd integer >= 3"):
            savgol_coefficients(bad)


def test_smoothed_on_a_street_scene() -> None:
    H = HDL64.mount_height_m
    boxes = [ground_box(H, 12.0, -2.0, 4.5, 1.9, 1.5), ground_box(H, 20.0, 5.0, 4.6, 1.9, 1.6, yaw_rad=0.4)]
    rc = cast(HDL64, boxes)
    ri = project(simulate(HDL64, boxes, noise_std_m=0.01, rng=np.random.default_rng(1)), HDL64)
    g = ground_mask(ri, method="smoothed")
    box = rc.hit_id >= 0
    gnd = rc.hit_id == GROUND_HIT
    assert (g & gnd).sum() >= 0.97 * gnd.sum()
    assert (~g & box).sum() >= 0.85 * box.sum()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"threshold_deg": 0.0}, r"threshold_deg must be in \(0, 90\).*0\.0"),
        ({"threshold_deg": 90}, "threshold_deg"),
        ({"threshold_deg": "10"}, "threshold_deg must be a number"),
        ({"method": "magic"}, "method must be one of.*'magic'"),
        ({"method": "smoothed", "window": 4}, "window must be an odd integer >= 3, got 4"),
        ({"window": 1}, "window"),
        ({"lowest_tol_m": -1.0}, "lowest_tol_m"),
    ],
)
def test_bad_parameters(kwargs: dict, match: str) -> None:
    ri = project(simulate(SMALL, []), SMALL)
    with pytest.raises(GroundError, match=match):
        ground_mask(ri, **kwargs)


def test_bad_images() -> None:
    ri = project(simulate(SMALL, []), SMALL)
    with pytest.raises(GroundError, match="needs a RangeImage"):
        ground_mask(ri.range_m, method="verified")  # type: ignore[arg-type]
    other = type(ri)(range_m=ri.range_m[:, :10], xyz=ri.xyz, point_index=ri.point_index, spec=SMALL)
    with pytest.raises(GroundError, match="spec's shape"):
        ground_mask(other, method="verified")


# --- noise_aware -------------------------------------------------------------------------------
def test_noise_aware_eats_a_face_only_up_to_the_restart_height() -> None:
    """A box face loses at most its returns within lowest_tol + 2σ of the ground (restarts), never
    more, also with the range of every return off by ±σ; the old rule's stop would keep them."""
    from synsimplex.lidar.ground import range_noise_bound_m
    from synsimplex.lidar.raycast import with_bounded_range_noise

    H = HDL64.mount_height_m
    sigma = range_noise_bound_m(HDL64)
    boxes = [ground_box(H, 10.0, 0.0, 4.5, 1.9, 1.5), ground_box(H, 6.0, -6.0, 1.0, 1.0, 0.5)]
    rc = cast(HDL64, boxes)
    box = rc.hit_id >= 0
    for seed in range(3):
        cloud = with_bounded_range_noise(simulate(HDL64, boxes), sigma, np.random.default_rng(seed))
        ri = project(cloud, HDL64)
        g = ground_mask(ri, method="noise_aware")
        eaten = g & box
        assert eaten.any()  # the restart does eat the lowest face returns ...
        assert (rc.xyz[eaten][:, 2] + H).max() <= 0.2 + 2 * sigma  # ... but only these
        # every box column keeps its face above the restart height as non-ground
        high = box & (rc.xyz[..., 2] + H > 0.2 + 2 * sigma)
        assert not (g & high).any()


def test_noise_aware_restart_removes_the_self_return_stop() -> None:
    """A column whose lowest returns are the ego's own body (above the ground, near): the verified
    scan stops there and the whole road above it is non-ground; noise_aware restarts on the road."""
    H = SMALL.mount_height_m
    rho = [1.5, 1.8, 4.0, 4.4, 4.9, 5.5]
    z = [-H + 1.0, -H + 0.95, -H + 0.02, -H - 0.01, -H + 0.03, -H]
    ri = project(PointCloud(xyz=np.array([[r, 0.0, zz] for r, zz in zip(rho, z)], np.float32)), SMALL)
    assert ground_mask(ri, method="verified").sum() <= 2
    g = ground_mask(ri, method="noise_aware")
    road = ri.valid & (ri.xyz[..., 2] < -H + 0.1)
    assert np.array_equal(g & road, road)


def _far_face_column() -> PointCloud:
    """One column of SMALL: the road on the beams −16°…−4° (ρ 5.2–21.5 m), then a face at 31 m
    whose lowest return (0° beam) is 1.5 m above the road — 8.9° from the last road return, below
    the 10° threshold — and one more face return on the +2° beam (the nuScenes car at 35.7 m)."""
    H = SMALL.mount_height_m
    pts = [[H / math.tan(-b), 0.0, -H] for b in SMALL.inclinations if b < math.radians(-3.0)]
    pts += [[31.0, 0.0, 0.0], [31.0, 0.0, 31.0 * math.tan(math.radians(2.0))]]
    return PointCloud(xyz=np.array(pts, np.float32))


def test_noise_aware_rise_bound_keeps_a_far_face_off_the_ground() -> None:
    """The angle test alone (verified) takes the face's lowest return for road across the 9.5 m
    gap; the noise-aware road model does not (a rise of 1.5 m > (0 + 5 %)·9.5 m + 0.2 m)."""
    ri = project(_far_face_column(), SMALL)
    face = ri.valid & (ri.xyz[..., 2] > -SMALL.mount_height_m + 0.5)
    assert face.sum() == 2
    assert (ground_mask(ri, method="verified") & face).sum() == 1  # the mutant: the angle test alone
    g = ground_mask(ri, method="noise_aware")
    assert not (g & face).any()
    assert np.array_equal(g, ri.valid & ~face)  # the road stays ground


@pytest.mark.parametrize("slope_deg", [2.0, 6.0, 8.0])
def test_noise_aware_rise_bound_follows_a_constant_grade(slope_deg: float) -> None:
    """On a constant grade (up to 14 %, steeper than the 5 % grade change) every return is ground:
    the rise bound grows with the previous segment's grade, so only a grade *change* counts."""
    ri = project(cone_cloud(SMALL, slope_deg), SMALL)
    assert np.array_equal(ground_mask(ri, method="noise_aware"), ri.valid)


@pytest.mark.parametrize("sensor", ["hdl64", "hdl32", "vlp16"])
def test_noise_aware_empty_road_with_a_grade_change_has_no_obstacle(sensor: str) -> None:
    """Grade changes of 5 % (the stated model) and beyond, at 8 and 15 m, up or down: no obstacle
    (the rise bound uses the previous segment's grade, and a sag's first segment stays within it)."""
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.lidar.road import GradeChange, simulate_on_road

    spec = get_sensor(sensor)
    det = LidarDetector(spec)
    for slope in (-0.05, 0.05, 0.10, 0.15):
        for at in (8.0, 15.0):
            assert det.detect(simulate_on_road(spec, [], GradeChange(at, slope))).obstacles == [], (slope, at)
