"""safety/coverage.py speed paths give the very floats of the plain formulation: the projection
kernel (issue 19, fifth pass: every line of sight and every ring of a tick in one numba call) and
``coverages`` (all verified obstacles of a tick with the detections prepared once) against the
module docstring's formula written out in numpy, clipping every ring first."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from synsimplex.safety.coverage import clip_front, coverage, coverages, projected_interval


def _clipped_interval(ring: np.ndarray, u: np.ndarray, d: float) -> tuple[float, float] | None:
    """The oracle: every ring clipped to p·u ≥ δ first, then projected (the module docstring's
    formulation, without the wholly-in-front shortcut)."""
    delta = max(1e-6 * d, 1e-12)
    dot_u = (lambda p: p[:, 0] * u[0] + p[:, 1] * u[1])  # written out: no BLAS, no fused multiply-add
    pts = clip_front(ring, u, delta) if len(ring) > 1 else ring[dot_u(ring) >= delta]
    if len(pts) == 0:
        return None
    t = d * (pts[:, 0] * (-u[1]) + pts[:, 1] * u[0]) / dot_u(pts)
    return float(t.min()), float(t.max())


def _random_ring(rng: np.random.Generator) -> np.ndarray:
    k = int(rng.integers(1, 12))
    centre = rng.normal(0.0, 8.0, size=2)
    return centre + rng.normal(0.0, rng.uniform(0.1, 6.0), size=(k, 2))


def _random_polygons(rng: np.random.Generator, below: int) -> list[Polygon]:
    """Valid random polygons, drawn until their number reaches a count redrawn in [1, below) before each draw."""
    polys: list[Polygon] = []
    while len(polys) < int(rng.integers(1, below)):
        ring = _random_ring(rng)
        if len(ring) >= 3 and Polygon(ring).is_valid:
            polys.append(Polygon(ring))
    return polys


def test_projected_interval_equals_clip_everything() -> None:
    rng = np.random.default_rng(19)
    in_front = straddling = 0
    for _ in range(3000):
        ring = _random_ring(rng)
        c = rng.normal(0.0, 10.0, size=2)
        d = float(np.hypot(c[0], c[1]))
        u = c / d
        got = projected_interval(ring, u, d)
        assert got == _clipped_interval(ring, u, d)  # exact: the same floats
        pu = ring[:, 0] * u[0] + ring[:, 1] * u[1]
        in_front += bool((pu >= 1e-6 * d).all())
        straddling += bool((pu >= 1e-6 * d).any() and not (pu >= 1e-6 * d).all())
    assert in_front > 300 and straddling > 300  # both paths exercised


def test_coverages_equal_coverage_one_by_one() -> None:
    rng = np.random.default_rng(7)
    for _ in range(400):
        verified = _random_polygons(rng, 4)
        dets = [_random_ring(rng) for _ in range(int(rng.integers(0, 4)))]
        for tol in (None, 0.0, 0.5):
            want = [coverage(s, dets, depth_tolerance_m=tol) for s in verified]
            assert coverages(verified, dets, depth_tolerance_m=tol) == want


def test_coverages_of_the_sensor_inside_is_zero_and_empty_raises() -> None:
    around = Polygon([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])
    det = np.array([[5.0, -1.0], [6.0, -1.0], [6.0, 1.0], [5.0, 1.0]])
    assert coverages([around], [det]) == [0.0]
    with pytest.raises(ValueError, match="empty"):
        coverages([Polygon()], [det])
    assert math.isclose(coverages([Polygon(det)], [det])[0], 1.0)



def _union(ivs):
    total, cur = 0.0, None
    for lo, hi in sorted(ivs):
        if cur is None or lo > cur[1]:
            if cur is not None:
                total += cur[1] - cur[0]
            cur = [lo, hi]
        else:
            cur[1] = max(cur[1], hi)
    return total + (cur[1] - cur[0] if cur is not None else 0.0)


def _coverage_one_by_one(s: Polygon, dets: list, tol: float | None) -> float:
    """The oracle of ``coverages``: each detection's interval by clipping everything
    (_clipped_interval), its near range by GEOS, the union by hand."""
    from shapely import get_coordinates, make_valid, shortest_line
    from shapely.geometry import MultiPoint, Point

    c = get_coordinates(shortest_line(s, Point(0.0, 0.0)))[0]
    d = float(np.hypot(c[0], c[1]))
    if d <= 1e-9:  # the sensor inside: no line of sight, unseen
        return 0.0
    u = c / d
    s_iv = _clipped_interval(np.asarray(s.exterior.coords)[:-1], u, d)
    if s_iv is None:
        return 0.0
    overlaps = []
    for ring in dets:
        geom = Polygon(ring) if len(ring) >= 3 else (MultiPoint(ring) if len(ring) > 1 else Point(ring[0]))
        if tol is not None and Point(0.0, 0.0).distance(geom if geom.is_valid else make_valid(geom)) > d + tol + 1e-9:
            continue
        iv = _clipped_interval(ring, u, d)
        if iv is None:
            continue
        lo, hi = max(iv[0], s_iv[0]), min(iv[1], s_iv[1])
        if lo <= hi:
            overlaps.append((lo, hi))
    length = s_iv[1] - s_iv[0]
    if length <= 1e-12 * max(1.0, d):
        return 1.0 if overlaps else 0.0
    return float(min(1.0, max(0.0, _union(overlaps) / length)))


def test_the_projection_kernel_is_each_rings_clipped_projection() -> None:
    """coverage_kernels.projection_kernel: every group's interval for every line of sight at once,
    equal to clipping and projecting each of its rings (points, segments, polygons; rings behind,
    straddling or in front of the sensor's plane; groups of several rings or none)."""
    from synsimplex.safety.coverage_kernels import projection_kernel, projection_numpy, stack_rings

    rng = np.random.default_rng(23)
    kinds = set()
    for _ in range(300):
        groups = [[_random_ring(rng) for _ in range(int(rng.integers(0, 3)))] for _ in range(int(rng.integers(0, 9)))]
        c = rng.normal(0.0, 10.0, size=(4, 2))
        d = np.hypot(c[:, 0], c[:, 1])
        u = c / d[:, None]
        lo, hi = projection_kernel(*stack_rings(groups), len(groups), u, d, False)
        for s in range(4):
            for k, rings in enumerate(groups):
                ivs = [iv for iv in (_clipped_interval(r, u[s], float(d[s])) for r in rings) if iv is not None]
                assert [projection_numpy(r, u[s], float(d[s])) for r in rings] == \
                    [_clipped_interval(r, u[s], float(d[s])) for r in rings]
                kinds.add((min(len(rings), 2), bool(ivs)))
                if ivs:
                    assert (float(lo[s, k]), float(hi[s, k])) == (min(a for a, _ in ivs), max(b for _, b in ivs))
                else:
                    assert lo[s, k] > hi[s, k]
    assert {(0, False), (1, True), (2, True), (1, False)} <= kinds


def test_coverages_equal_the_one_by_one_oracle_on_many_detections() -> None:
    """A real sweep's shape of question (15 scenes of a dozen verified obstacles, tens of ML boxes around them,
    some behind the sensor), with and without the depth tolerance: the oracle's floats."""
    rng = np.random.default_rng(29)
    for _ in range(15):
        verified = []
        while len(verified) < 12:
            ring = _random_ring(rng)
            if len(ring) >= 3 and Polygon(ring).is_valid and Polygon(ring).area > 0.01:
                verified.append(Polygon(ring))
        dets = [_random_ring(rng) for _ in range(int(rng.integers(0, 40)))]
        for tol in (None, 0.0, 1.0):
            want = [_coverage_one_by_one(s, dets, tol) for s in verified]
            assert coverages(verified, dets, depth_tolerance_m=tol) == want


def test_the_batched_ring_stacks_are_the_plain_ones() -> None:
    """coverage._stack_polygons (the tracked footprints' exteriors in one GEOS call) and
    _vertex_list_stack (the layer's float64 boxes checked in one call) give stack_rings of
    :func:`_rings` one by one, array for array; other inputs (a MultiPolygon, lists, float32, an
    empty polygon, a non-finite box) take the plain form, whose error names the bad box.
    The near ranges (GEOS distance, one call) are those of each box's :func:`_ring_geometry`.
    Mutants tried: keeping each ring's closing vertex (``keep[ends - 1] = False`` removed), the
    holes' vertices added (``get_rings`` for ``get_exterior_ring``, or the polygons read as they
    are although one has a hole) and the boxes' polygons not made valid (``bad.any()`` →
    ``False``): each fails here."""
    from shapely.geometry import MultiPolygon

    import shapely
    from shapely.geometry import Point

    from synsimplex.safety.coverage import _Detections, _ring_geometry, _rings, _stack_polygons, _vertex_list_stack
    from synsimplex.safety.coverage_kernels import stack_rings

    def same(a, b) -> bool:
        return all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(a, b))

    rng = np.random.default_rng(31)
    holed = Polygon([(0, 0), (9, 0), (9, 9), (0, 9)], [[(3, 3), (6, 3), (6, 6), (3, 6)]])
    kinds = set()
    for _ in range(200):
        polys = _random_polygons(rng, 8)
        if rng.random() < 0.3:
            polys.insert(int(rng.integers(0, len(polys) + 1)), holed)
        plain = stack_rings([_rings(g, "verified footprint") for g in polys])
        assert same(_stack_polygons(polys), plain)
        boxes = [_random_ring(rng) for _ in range(int(rng.integers(1, 9)))]
        assert same(_vertex_list_stack(boxes), stack_rings([_rings(b, "b") for b in boxes]))
        assert same(_Detections(boxes).stack(), stack_rings([[b] for b in boxes]))
        # near ranges: GEOS's distance to each box's _ring_geometry (made valid), whatever the path
        near = [float(shapely.distance(Point(0.0, 0.0), _ring_geometry(b))) for b in boxes]
        assert _Detections(boxes).near_m().tolist() == near
        big = [b for b in boxes if len(b) >= 3]  # (all polygons: the boxes' own stack)
        if big:
            assert _Detections(big).near_m().tolist() == [x for b, x in zip(boxes, near) if len(b) >= 3]
            kinds.add(any(not Polygon(b).is_valid for b in big))
    assert kinds == {False, True}  # valid and invalid (made valid) boxes both met
    multi = [MultiPolygon([Polygon([(0, 0), (1, 0), (1, 1)]), Polygon([(3, 0), (4, 0), (4, 1)])]), holed]
    assert same(_stack_polygons(multi), stack_rings([_rings(g, "v") for g in multi]))
    assert _stack_polygons([])[0].shape == (0, 2)
    lists = [[[1.0, 2.0], [3.0, 4.0]]]
    assert _vertex_list_stack(lists) is None and _vertex_list_stack([np.float32(lists[0])]) is None
    assert same(_Detections(lists).stack(), stack_rings([[np.asarray(lists[0])]]))
    bad = [np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([[1.0, math.nan], [3.0, 4.0]])]
    assert _vertex_list_stack(bad) is None
    with pytest.raises(ValueError, match=r"detections\[1\] has non-finite"):
        _Detections(bad)


def test_only_the_detections_that_meet_a_footprint_are_measured_and_a_touching_one_counts() -> None:
    """coverage._shares measures the near range (GEOS) only of detections whose interval meets a
    valid footprint's own one (the others get +inf, which the kernel cannot tell from "no
    overlap"). A point-like own interval touched at its end by a near box is covered — with the
    strict-overlap mutant (``<`` for ``<=`` in ``meets``) that box was not measured and the
    coverage was 0; skipping every near range (``near_m`` of no detection) fails the random
    oracle tests above."""
    from synsimplex.safety.coverage import _Detections

    radial = [(10.0, 0.0), (12.0, 0.0)]  # along the line of sight: its own interval is the point t = 0
    near_box = np.array([[5.0, 0.0], [6.0, 0.0], [6.0, 1.0], [5.0, 1.0]])  # t in [0, 2]: touches t = 0
    far_box = near_box + [15.0, 0.0]  # the same bearing, 20 m away: beyond d + tolerance
    assert coverage(radial, [near_box], depth_tolerance_m=0.0) == 1.0
    assert coverage(radial, [far_box], depth_tolerance_m=0.0) == 0.0
    assert coverage(radial, [far_box]) == 1.0  # bearing only
    dets = _Detections([near_box, far_box, near_box + [0.0, 40.0]])
    full = dets.near_m()
    part = dets.near_m(np.array([True, False, True]))
    assert part[0] == full[0] and part[2] == full[2] and part[1] == math.inf
