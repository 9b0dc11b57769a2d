"""The obstacles' footprint rings without GEOS (lidar/footprints.py) against GEOS's own answer
(the independent oracle: ``obstacles.geos_footprints`` — shapely's polygons, area, convex hull and
``buffer(quad_segs=4)``), coordinate for coordinate: every ring the kernel answers is GEOS's to
the bit, the ones it is unsure of are left to GEOS, and ``obstacles_from_groups`` returns GEOS's
footprints throughout, on random and on campaign clusters."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from synsimplex.lidar import footprints, obstacles
from synsimplex.lidar.footprints import GEOS_AREA, GEOS_BUFFER, RING, footprint_rings
from synsimplex.lidar.obstacles import DEGENERATE_BUFFER_M, geos_footprints, group_kernel, obstacles_from_groups

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not footprints.KERNEL_GEOS, reason="the kernel reproduces GEOS 3.14 only")


def _wkb(polys) -> list[bytes]:
    return [shapely.to_wkb(p) for p in polys]


def _kernel_and_geos(hull_xy, hull_off, dist):
    """The kernel's rings as polygons (None where not answered), GEOS's footprints, the statuses."""
    offsets = np.arange(hull_off.size, dtype=np.int64)  # one pixel per cluster: every label present
    coords, ring_off, geom_off, status, first_empty = footprint_rings(offsets, hull_xy, hull_off, dist)
    assert first_empty == 0
    polys = shapely.from_ragged_array(shapely.GeometryType.POLYGON, coords, (ring_off, geom_off))
    mine = [p if s == RING else None for p, s in zip(polys, status)]
    return mine, geos_footprints(hull_xy, hull_off, np.arange(hull_off.size - 1), dist), status


def _random_degenerate(rng, n):
    """n point / segment hulls: positions near and far, lengths from 1e-9 m to 30 m, random and
    axis-aligned or diagonal headings, equal end points, signed zeros."""
    hulls = []
    for i in range(n):
        scale = [1.0, 60.0, 1e4][i % 3]
        p0 = rng.uniform(-scale, scale, 2)
        if i % 11 == 0:
            p0 = np.array([-0.0, 0.0]) if i % 2 else np.array([5.0, -0.0])
        kind = i % 7
        if kind == 0:
            hulls.append(p0[None, :])
            continue
        if kind == 1:
            hulls.append(np.vstack([p0, p0]))  # two equal vertices: GEOS's hull is the point
            continue
        heading = rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4, -3 * math.pi / 4]) if kind == 2 \
            else rng.uniform(-math.pi, math.pi)
        length = 10 ** rng.uniform(-9, 1.5)
        hulls.append(np.vstack([p0, p0 + length * np.array([math.cos(heading), math.sin(heading)])]))
    return hulls


def _stack(hulls):
    hull_off = np.zeros(len(hulls) + 1, dtype=np.int64)
    hull_off[1:] = np.cumsum([len(h) for h in hulls])
    return np.ascontiguousarray(np.vstack(hulls), dtype=np.float64), hull_off


@pytest.mark.parametrize("dist", [DEGENERATE_BUFFER_M, 1e-3, 0.37, 2.0])
def test_point_and_segment_buffers_are_geos_bit_for_bit(dist):
    rng = np.random.default_rng(int(dist * 1e4))
    hull_xy, hull_off = _stack(_random_degenerate(rng, 3000))
    mine, geos, status = _kernel_and_geos(hull_xy, hull_off, dist)
    answered = [k for k, p in enumerate(mine) if p is not None]
    assert [shapely.to_wkb(mine[k]) for k in answered] == [shapely.to_wkb(geos[k]) for k in answered]
    assert set(status.tolist()) <= {RING, GEOS_BUFFER}
    # only segments too short to be sure of GEOS's vertex snap (< 1e-2 × the distance) are left to it
    lengths = np.hypot(*(hull_xy[hull_off[1:] - 1] - hull_xy[hull_off[:-1]]).T)
    assert (status[lengths > 0.02 * dist] == RING).all()
    assert (status[lengths == 0.0] == RING).all()
    assert len(answered) > 1500  # (not vacuous)


def test_the_unsure_are_left_to_geos_and_the_detector_still_has_geos_footprints():
    """Segments at GEOS's vertex-snap band, non-finite points, zero-area and sliver hulls: left to
    GEOS by the kernel, and obstacles_from_groups gives GEOS's footprint for every cluster."""
    hulls = [np.array([[1.0, 2.0], [1.0 + 1e-6, 2.0]]),  # 1e-6 m: within the snap band of 0.05 m
             np.array([[np.nan, 2.0]]), np.array([[1.0, 2.0], [np.inf, 2.0]]),
             np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]),  # collinear: area 0 → buffered by GEOS
             np.array([[0.0, 0.0], [1.0, 1.0], [3.0, np.nextafter(3.0, 4.0)]]),  # an area within rounding
             np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])]  # an ordinary triangle
    hull_xy, hull_off = _stack(hulls)
    mine, geos, status = _kernel_and_geos(hull_xy, hull_off, DEGENERATE_BUFFER_M)
    assert status.tolist() == [GEOS_BUFFER] * 3 + [GEOS_AREA] * 2 + [RING]
    repeated = _stack([np.array([[3.0, 4.0], [3.5, 4.2], [3.0, 4.0]])])  # first = last vertex (no hull's)
    assert footprint_rings(np.arange(2), *repeated, DEGENERATE_BUFFER_M)[3].tolist() == [GEOS_AREA]
    assert shapely.to_wkb(mine[-1]) == shapely.to_wkb(geos[-1])
    k = len(hulls)
    grouped = (k, 0, np.arange(k + 1), np.zeros((k, 3), np.float32), np.zeros(k), np.ones(k), np.zeros(k, np.int64),
               np.ones(k), hull_xy, hull_off)
    with np.errstate(invalid="ignore"):
        assert _wkb(o.footprint for o in obstacles_from_groups(grouped)) == _wkb(geos)


def _clusters(rng, n):
    """Random clusters as a group kernel's input (one row of pixels): blobs, slivers (collinear
    with noise), boxes, one-column poles (equal x, y), single points."""
    xyz, labels = [], []
    for k in range(n):
        m = int(rng.integers(1, 60))
        centre = rng.uniform(-60, 60, 2)
        kind = k % 5
        if kind == 0:
            pts = centre + rng.normal(0, rng.uniform(0.05, 2.0), (m, 2))
        elif kind == 1:
            t = rng.uniform(0, 3, m)
            pts = centre + np.c_[t, 0.5 * t] + rng.normal(0, [0.0, 1e-7, 1e-3][k % 3], (m, 2))
        elif kind == 2:
            pts = centre + rng.choice([-0.9, 0.9], (m, 2))
        elif kind == 3:
            pts = np.repeat(centre[None, :], m, axis=0)
        else:
            pts = centre[None, :] + rng.normal(0, 0.3, (1, 2))
        xyz.append(np.c_[pts, rng.uniform(-1, 1, len(pts))])
        labels.append(np.full(len(pts), k + 1))
    xyz = np.vstack(xyz).astype(np.float32)[None, :, :]
    return np.concatenate(labels).astype(np.int32)[None, :], np.ascontiguousarray(xyz)


def test_obstacles_from_groups_is_geos_on_random_clusters():
    rng = np.random.default_rng(7)
    for _ in range(20):
        labels, xyz = _clusters(rng, 50)
        grouped = group_kernel(labels, xyz)
        hull_xy, hull_off = grouped[8], grouped[9]
        mine, geos, status = _kernel_and_geos(hull_xy, hull_off, DEGENERATE_BUFFER_M)
        assert [shapely.to_wkb(p) for p in mine if p is not None] == \
            [shapely.to_wkb(g) for p, g in zip(mine, geos) if p is not None]
        assert (status == RING).mean() > 0.9
        assert _wkb(o.footprint for o in obstacles_from_groups(grouped)) == _wkb(geos)


def test_a_label_without_pixels_is_refused_as_before():
    labels = np.array([[1, 1, 3, 3]], dtype=np.int32)
    xyz = np.ascontiguousarray(np.random.default_rng(1).normal(size=(1, 4, 3)).astype(np.float32))
    with pytest.raises(ValueError, match=r"consecutive 1\.\.3; label 2 has no pixel"):
        obstacles_from_groups(group_kernel(labels, xyz))


def test_obstacle_fields_are_the_groups_values():
    rng = np.random.default_rng(3)
    labels, xyz = _clusters(rng, 12)
    grouped = group_kernel(labels, xyz)
    _, _, offsets, pts, z_min, z_max, closest, dist, _, _ = grouped
    for k, o in enumerate(obstacles_from_groups(grouped)):
        assert (o.label, o.n_points) == (k + 1, int(offsets[k + 1] - offsets[k]))
        assert (o.z_min_m, o.z_max_m, o.distance_m) == (float(z_min[k]), float(z_max[k]), float(dist[k]))
        assert o.closest_point == tuple(float(v) for v in pts[closest[k]])
        assert all(type(v) is float for v in (o.z_min_m, o.z_max_m, o.distance_m, *o.closest_point))
        assert type(o.n_points) is int and o.points.base is not None and (o.points == pts[offsets[k]:offsets[k + 1]]).all()


@pytest.mark.slow
def test_campaign_footprints_are_geos_bit_for_bit(monkeypatch):
    """Every cluster of six campaign draws (in-envelope and graded boundary): the detector's
    footprints equal GEOS's, and the kernel answers nearly all of them."""
    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.experiments.campaign_tasks import run_task
    from synsimplex.lidar import pipeline

    seen = {"clusters": 0, "answered": 0, "thin": 0}
    plain = obstacles.obstacles_from_groups

    def checked(grouped, degenerate_buffer_m=DEGENERATE_BUFFER_M):
        out = plain(grouped, degenerate_buffer_m)
        if grouped[0]:
            hull_xy, hull_off = grouped[8], grouped[9]
            geos = geos_footprints(hull_xy, hull_off, np.arange(int(grouped[0])), degenerate_buffer_m)
            assert _wkb(o.footprint for o in out) == _wkb(geos)
            status = footprint_rings(grouped[2], hull_xy, hull_off, degenerate_buffer_m)[3]
            seen["clusters"] += status.size
            seen["answered"] += int((status == RING).sum())
            seen["thin"] += int((np.diff(hull_off) < 3).sum())
        return out

    monkeypatch.setattr(pipeline, "obstacles_from_groups", checked)
    monkeypatch.setattr(obstacles, "obstacles_from_groups", checked)
    for name, draws in (("in_envelope_ss", (0, 1, 2, 3, 4)), ("boundary_graded_ss", (0,))):
        spec = load_campaign_spec(REPO / "examples" / "campaigns" / f"{name}.yaml")
        tasks = spec.tasks(episodes=max(draws) + 1)
        for i in draws:
            run_task(tasks[i])
    assert seen["clusters"] > 3000 and seen["thin"] > 400
    assert seen["answered"] >= 0.99 * seen["clusters"]
