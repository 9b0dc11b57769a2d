"""The detectability guarantee, checked: ray-cast box obstacles over a (distance, height) grid, run
the full detector, and require that EVERY obstacle whose top is on or above its required height is
detected (a detector cluster whose footprint overlaps the box footprint).

docs/design.md §"LiDAR safety perception" ("Making the guarantee true"); docs/detectability.md reports
the tightness (share of obstacles below the curve that are still detected).

The required height of each box is :func:`box_required_height` (for boxes centred on their line of
sight this is exactly the public curve :func:`required_height`, checked in test_detectability.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar import detectability as D
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.raycast import cast, facing_box
from synsimplex.lidar.sensors import get_sensor, preset_names

LENGTH_M = 2.0  # box length behind its face (also exercises rays that hit the box top)


def _grid(spec, method, widths, offsets, n_dist, heights, gap=0.0, thr=10.0, seed=0, x_max=None):
    """Obstacle rows, their required heights, and the share of each class."""
    rng = np.random.default_rng(seed)
    # the coverage start and the line range at the default threshold, h_req at ``thr``
    at_default = DetectorConfig(ground_method=method)
    cfg = DetectorConfig(ground_angle_deg=thr, ground_method=method)
    x0 = D.coverage_start(spec, config=at_default)
    x1 = x_max if x_max is not None else D.line_range(spec, 1.5, config=at_default)[1]
    rows, req = [], []
    H = spec.mount_height_m
    for w in widths:
        # jittered distances: no accidental alignment with the sawtooth or the columns
        xs = np.linspace(x0, x1, n_dist) + rng.uniform(0, (x1 - x0) / n_dist, n_dist)
        xs = xs[xs < x1]
        for y0 in offsets:
            for x in xs:
                probe = facing_box(H, 0.0, x, y0, LENGTH_M, w, 1.0, gap_m=gap)
                h_top = D.box_required_height(spec, probe, config=cfg)
                tops = [gap + h for h in heights]
                if np.isfinite(h_top):
                    # on the curve (+1 mm) and just below it: the stringent cases
                    tops += [h_top + 1e-3, h_top - 0.02]
                for top in tops:
                    if top - gap > 0.01:
                        rows.append((x, y0, LENGTH_M, w, top - gap, gap))
                        req.append(h_top)
    return np.array(rows), np.array(req)


def _check(spec, method, rows, req, thr=10.0):
    found = D.sweep_detection(spec, rows, config=DetectorConfig(ground_angle_deg=thr, ground_method=method))
    top = rows[:, 4] + rows[:, 5]
    guaranteed = top >= req
    missed = np.flatnonzero(guaranteed & ~found)
    detail = [tuple(np.round(rows[i], 4)) + (round(float(req[i]), 4),) for i in missed[:10]]
    assert missed.size == 0, f"{spec.name}/{method}: {missed.size} guaranteed obstacles missed, e.g. {detail}"
    below = ~guaranteed
    # the sweep discriminates: some obstacles just below the curve are missed
    assert below.sum() > 0 and (below & ~found).sum() > 0
    return int(guaranteed.sum()), int(below.sum()), int((below & found).sum())


HEIGHTS = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.3, 1.6)


@pytest.mark.parametrize("name", ["hdl64", "hdl32", "waymo-top"])
def test_verified_guarantee(name):
    spec = get_sensor(name)
    rows, req = _grid(spec, "verified", (1.0, 1.8, 2.5), (0.0, 1.2), 14, HEIGHTS, seed=1)
    n_ok, n_below, n_below_found = _check(spec, "verified", rows, req)
    assert n_ok > 200


def test_verified_guarantee_gap_and_thresholds():
    spec = get_sensor("waymo-top")
    rows, req = _grid(spec, "verified", (1.8,), (0.0, -1.5), 14, HEIGHTS, gap=0.271, seed=2)
    _check(spec, "verified", rows, req)
    spec = get_sensor("hdl32")
    for thr in (5.0, 0.01):
        rows, req = _grid(spec, "verified", (1.8,), (0.0,), 14, HEIGHTS, thr=thr, seed=3)
        _check(spec, "verified", rows, req, thr=thr)


@pytest.mark.parametrize("name", ["hdl64", "hdl32", "waymo-top"])
def test_smoothed_guarantee_one_beam_higher(name):
    # the smoothed envelope is only claimed for faces centred on their line of sight
    spec = get_sensor(name)
    rows, req = _grid(spec, "smoothed", (1.0, 1.8, 2.5), (0.0,), 14, HEIGHTS, seed=4)
    _check(spec, "smoothed", rows, req)


def test_smoothed_offset_faces_have_no_claim():
    # a 1.5 m box seen off-centre near the sensor is flooded by the smoothed BFS: the analysis
    # must not claim it (and the verified remover detects it)
    spec = get_sensor("hdl64")
    H = spec.mount_height_m
    box = facing_box(H, 0.0, 3.8569, 1.9603, 0.5, 1.0, 1.5)
    assert math.isinf(D.box_required_height(spec, box, config=DetectorConfig(ground_method="smoothed")))
    assert D.box_required_height(spec, box, config=DetectorConfig(ground_method="verified")) <= 0.3
    row = [(3.8569, 1.9603, 0.5, 1.0, 1.5, 0.0)]
    assert not D.sweep_detection(spec, row, config=DetectorConfig(ground_method="smoothed"))[0]
    assert D.sweep_detection(spec, row)[0]


def test_line_height_obstacles_are_detected():
    # anything on the published line (≥ h_req by construction) is detected
    spec = get_sensor("hdl32")
    line = D.safe_line(spec)
    xs = np.linspace(line.x_min_m, line.x_max_m, 40)
    rows = np.array([(x, 0.0, LENGTH_M, 1.8, float(line.height(x)), 0.0) for x in xs])
    assert D.sweep_detection(spec, rows).all()


def test_beta_criterion_holds_on_faces():
    # β between neighbouring face returns stays above θ = 10° (β ≥ 90° − incidence)
    spec = get_sensor("hdl64")
    H = spec.mount_height_m
    for x, y0 in ((4.0, 0.0), (10.0, 0.0), (10.0, 3.0), (40.0, 0.0)):
        rc = cast(spec, [facing_box(H, 0.0, x, y0, 2.0, 2.5, 2.0)])
        face = (rc.hit_id == 0) & np.isclose(rc.xyz[..., 0], x, atol=1e-6)
        rng_m = rc.range_m
        tan_thr = math.tan(math.radians(10.0))
        psi_v = -np.diff(spec.inclinations)
        pairs = [(face[:-1] & face[1:], rng_m[:-1], rng_m[1:], psi_v[:, None])]
        pairs.append((face[:, :-1] & face[:, 1:], rng_m[:, :-1], rng_m[:, 1:], spec.azimuth_resolution_rad))
        for both, a, b, psi in pairs:
            d1, d2 = np.maximum(a, b), np.minimum(a, b)
            psi = np.broadcast_to(psi, a.shape)
            beta = np.arctan2(d2 * np.sin(psi), d1 - d2 * np.cos(psi))
            assert both.sum() > 0
            assert np.all(beta[both] > math.radians(10.0))
            assert np.all(d2[both] * np.sin(psi[both]) > tan_thr * (d1[both] - d2[both] * np.cos(psi[both])))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hdl64", "hdl32", "waymo-top", "vlp16", "carla-64", "apollo-32"])
@pytest.mark.parametrize("thr", [10.0, 5.0])
def test_verified_guarantee_dense(name, thr):
    spec = get_sensor(name)
    rows, req = _grid(
        spec, "verified", (0.5, 1.0, 1.8, 2.5), (0.0, 0.6, -3.0), 24, HEIGHTS, thr=thr, seed=5,
        x_max=min(spec.max_range_m, 80.0),
    )
    _check(spec, "verified", rows, req, thr=thr)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hdl64", "hdl32", "waymo-top", "vlp16", "carla-64"])
def test_smoothed_guarantee_dense(name):
    spec = get_sensor(name)
    rows, req = _grid(spec, "smoothed", (0.5, 1.0, 1.8, 2.5), (0.0, 0.04), 24, HEIGHTS, seed=6)
    _check(spec, "smoothed", rows, req)


# --- noise_aware: the guarantee under bounded range noise ---------------------------------------
def _check_noisy(spec, method, rows, req, bound, seed=0, angle_bound=0.0):
    cfg = DetectorConfig(ground_method=method)
    found = D.sweep_detection(spec, rows, config=cfg, range_noise_bound_m=bound, seed=seed,
                              angle_noise_bound_rad=angle_bound)
    top = rows[:, 4] + rows[:, 5]
    missed = np.flatnonzero((top >= req) & ~found)
    return missed, found


@pytest.mark.parametrize("name", ["hdl64", "hdl32", "waymo-top"])
def test_noise_aware_guarantee_under_bounded_noise(name):
    """Boxes on (h_req + 1 mm) and above the noise-aware curve, every return's range off by ±σ and
    its inclination by ±σ_a (the stated bounds, random signs = the analysis' worst cases): none
    missed."""
    from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m

    spec = get_sensor(name)
    sigma = range_noise_bound_m(spec)
    rows, req = _grid(spec, "noise_aware", (1.0, 1.8), (0.0, 1.2), 10, HEIGHTS, seed=5, x_max=40.0)
    for seed in (0, 1):
        missed, found = _check_noisy(spec, "noise_aware", rows, req, sigma, seed, ANGLE_NOISE_BOUND_RAD)
        below = (rows[:, 4] + rows[:, 5]) < req
        assert (below & ~found).any()  # the sweep discriminates: some below the curve are missed
        detail = [tuple(np.round(rows[i], 3)) + (round(float(req[i]), 3),) for i in missed[:5]]
        assert missed.size == 0, f"{name}: {missed.size} guaranteed obstacles missed under ±{sigma} m, e.g. {detail}"


def test_noise_aware_curve_needs_its_noise_terms():
    """Mutant: the noise-aware detector judged by the noise-free verified curve (no restart
    tolerance, no noise slack in h_req) misses obstacles the mutant curve claims — so the terms
    added to the derivation are needed, and the sweep above can fail."""
    spec = get_sensor("hdl64")
    rows, req = _grid(spec, "verified", (1.0, 1.8), (0.0, 1.2), 10, HEIGHTS, seed=5, x_max=40.0)
    missed, _ = _check_noisy(spec, "noise_aware", rows, req, 0.02)
    assert missed.size > 0


@pytest.mark.parametrize("name", preset_names())
def test_noise_aware_guarantee_every_preset_out_to_its_line_range(name):
    """Every preset of the registry (issue 12 item 3), boxes out to the 1.5 m line's range (not only
    40 m: vlp-32c 101 m, hdl64 101 m), returns off by ±σ / ±0.02°: none on or above h_req missed,
    and some just below it are (the sweep discriminates)."""
    from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m

    spec = get_sensor(name)
    rows, req = _grid(spec, "noise_aware", (1.0, 1.8), (0.0, 1.2), 8, HEIGHTS, seed=5)
    missed, found = _check_noisy(spec, "noise_aware", rows, req, range_noise_bound_m(spec), 0, ANGLE_NOISE_BOUND_RAD)
    below = (rows[:, 4] + rows[:, 5]) < req
    assert (~below).sum() > 50 and (below & ~found).any()
    detail = [tuple(np.round(rows[i], 3)) + (round(float(req[i]), 3),) for i in missed[:5]]
    assert missed.size == 0, f"{name}: {missed.size} guaranteed obstacles missed, e.g. {detail}"


@pytest.mark.parametrize("name", ["hdl32", "waymo-top", "pandar64"])
def test_noise_aware_guarantee_with_ground_clearance(name):
    """Boxes whose bottom is 0.271 m / 0.5 m above the road (a car's or a truck's clearance: the
    beam below the face may pass under it and meet the road behind, as at the nuScenes car at
    35.7 m), returns off by ±σ / ±0.02°: none on or above h_req missed."""
    from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m

    spec = get_sensor(name)
    for gap in (0.271, 0.5):
        rows, req = _grid(spec, "noise_aware", (1.8,), (0.0, -1.5), 10, HEIGHTS, gap=gap, seed=2)
        missed, _ = _check_noisy(spec, "noise_aware", rows, req, range_noise_bound_m(spec), 0, ANGLE_NOISE_BOUND_RAD)
        assert ((rows[:, 4] + rows[:, 5]) >= req).sum() > 50
        assert missed.size == 0, f"{name} gap {gap}: {missed.size} guaranteed obstacles missed"
