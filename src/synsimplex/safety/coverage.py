"""Coverage of a verified obstacle by the ML detections (docs/design.md "Safety layer — Coverage";
Perception Simplex / VOD matching).

For a verified obstacle S with closest point c (distance d = |c| > 0 from the sensor at the
ego-frame origin), let u = c/d be the line of sight and n ⊥ u. Every point p in front of the
sensor (p·u > 0) is projected centrally onto the line {c + t·n}:

    t(p) = d · (p·n) / (p·u)        (= d·tan of p's bearing from the line of sight)

A polygon projects to the interval [min t, max t] over its vertices (t is monotone in the
bearing, and a polygon's bearing range is reached at its vertices). Polygons are first clipped
to the half-plane p·u ≥ δ (δ = 1e-6·d): a detection reaching behind the sensor's perpendicular
plane then projects to a very long (but finite) interval instead of a wrapped-around one.

coverage(S) = |∪_k (I_S ∩ I_k)| / |I_S| ∈ [0, 1]; S is *seen* by the ML layer when
coverage ≥ 0.75 (Perception Simplex's limit). Only inner products are used: no slopes or
intercepts, so vertical lines of sight and rotations of the scene are harmless. Every inner
product is written out (x·u_x + y·u_y, no BLAS), so the floats are the same on every machine; a
tick's projections run in one numba call (coverage_kernels.py).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.ops import nearest_points

from synsimplex.safety.braking import _db, braking_distance
from synsimplex.safety.coverage_kernels import clip_front  # noqa: F401  (tests and callers import it from here)
from synsimplex.safety.coverage_kernels import (covered_share_kernel, projection_kernel, projection_numpy, ring_starts,
                                                stack_rings)
from synsimplex.safety.envelope import PS_COVERAGE_LIMIT

#: ``SafetyConfig.coverage_depth_tolerance_m`` value of the sound rule (issue 18.7): the depth
#: tolerance is the distance error the braking decision absorbs at the current speed
#: (:func:`budget_depth_tolerance_m`), and a covered obstacle must still be cleared by the ML plan
COVERAGE_BUDGET = "budget"

def _rings(geom: Any, what: str) -> list[np.ndarray]:
    """Vertex arrays (K, 2) of a polygon-like input: shapely geometry or (K, 2) sequence."""
    if isinstance(geom, shapely.Geometry):
        if geom.is_empty:
            return []
        if geom.geom_type == "Polygon":
            parts = [geom]
        elif geom.geom_type in ("MultiPolygon", "GeometryCollection"):
            parts = [g for g in geom.geoms if not g.is_empty]
        else:
            return [np.asarray(shapely.get_coordinates(geom), dtype=np.float64)]
        out = []
        for g in parts:
            if g.geom_type == "Polygon":
                out.append(np.asarray(g.exterior.coords, dtype=np.float64)[:-1])
            else:
                out.extend(_rings(g, what))
        return out
    arr = np.asarray(geom, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ValueError(f"{what} must be a polygon or an (N>=1, 2) vertex list, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} has non-finite vertices: {geom!r}")
    return [arr]


def _to_geometry(geom: Any, what: str) -> Any:
    if isinstance(geom, shapely.Geometry):
        return geom
    return _ring_geometry(_rings(geom, what)[0])


def _ring_geometry(arr: np.ndarray) -> Any:
    """The geometry of one validated vertex ring (K, 2): polygon (made valid), points or point."""
    if len(arr) >= 3:
        poly = shapely.polygons(shapely.linearrings(arr))  # = Polygon(arr) for a numeric array
        return poly if shapely.is_valid(poly) else shapely.make_valid(poly)
    return shapely.multipoints(arr) if len(arr) > 1 else Point(arr[0])


def projected_interval(geom: Any, u: np.ndarray, d: float, what: str = "polygon") -> tuple[float, float] | None:
    """Interval [t_min, t_max] (m) of the central projection of ``geom`` onto the line through
    d·u perpendicular to the line of sight u (unit vector); None if nothing is in front."""
    return _interval_of_rings(_rings(geom, what), u, d)


def _interval_of_rings(rings: Sequence[np.ndarray], u: np.ndarray, d: float) -> tuple[float, float] | None:
    """:func:`projected_interval` of vertex rings (validated (K, 2) arrays): the hull of each
    ring's clipped projection (coverage_kernels.projection_numpy, the kernel's arithmetic)."""
    lo, hi = math.inf, -math.inf
    for ring in rings:
        iv = projection_numpy(ring, u, d)
        if iv is not None:
            lo, hi = min(lo, iv[0]), max(hi, iv[1])
    return None if lo > hi else (lo, hi)


_ORIGIN = Point(0.0, 0.0)  # the sensor, ego frame


class _Detections:
    """The ML detection footprints of one coverage question, validated once: their vertex rings
    and (on first use) their near ranges from the sensor (GEOS distance, m), shared by every
    verified obstacle of a tick (:func:`coverages`)."""

    def __init__(self, detections: Sequence[Any]) -> None:
        self.items = list(detections)
        self._near: np.ndarray | None = None
        self._stack: tuple | None = _vertex_list_stack(self.items)
        self._boxes = self._stack is not None  # all float64 vertex arrays, one ring each
        if self._boxes:
            self.rings = [[a] for a in self.items]
        else:
            self.rings = [_rings(det, f"detections[{k}]") for k, det in enumerate(self.items)]

    def stack(self) -> tuple:
        """Their rings stacked for :func:`~synsimplex.safety.coverage_kernels.projection_kernel`."""
        if self._stack is None:
            self._stack = stack_rings(self.rings)
        return self._stack

    def intervals(self, u: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi), (S, detections): every detection's interval for lines of sight ``u`` (S, 2)."""
        return projection_kernel(*self.stack(), len(self.items), u, d, False)

    def near_m(self, among: np.ndarray | None = None) -> np.ndarray:
        """Near range (m) of each detection from the sensor: GEOS's distance to its geometry (a
        vertex list's :func:`_ring_geometry`), all in one call; with ``among`` (bool per
        detection) only of those, +inf for the others (not cached)."""
        if among is not None and not bool(among.all()):
            out = np.full(len(self.items), np.inf)
            if among.any():
                out[among] = self._near_of(np.flatnonzero(among))
            return out
        if self._near is None:
            self._near = self._near_of(None)
        return self._near

    def _near_of(self, which: np.ndarray | None) -> np.ndarray:
        verts, _starts, lengths, group = self.stack()
        if self._boxes and bool((lengths >= 3).all()):  # (the boxes' polygons straight from their stack)
            geoms = _valid_polygons(verts, np.repeat(group, lengths))
        else:
            geoms = _ring_geometries(self.items, self.rings)
        if which is not None:
            geoms = geoms[which]
        return shapely.distance(_ORIGIN, geoms).astype(np.float64)


def _vertex_list_stack(items: list[Any]) -> tuple | None:
    """``stack_rings([_rings(det, …) for det in items])`` of detections that are all float64
    (K ≥ 1, 2) arrays (the layer's validated ML boxes: one ring each), their finiteness checked
    in one call; None otherwise (then each is validated by :func:`_rings`, whose error names the
    first bad one)."""
    if not items or not all(type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.shape[1] == 2
                            and a.shape[0] >= 1 for a in items):
        return None
    verts = np.concatenate(items, axis=0)
    if not bool(np.isfinite(verts).all()):
        return None
    lengths = np.array([a.shape[0] for a in items], dtype=np.int64)
    return verts, ring_starts(lengths), lengths, np.arange(len(items), dtype=np.int64)


def _stack_polygons(geoms: Sequence[Any]) -> tuple:
    """``stack_rings([_rings(g, "verified footprint") for g in geoms])``: for non-empty shapely
    Polygons (the tracked footprints) their exterior rings less the closing vertex, read in one GEOS
    call (of the polygons themselves when none has a hole); any other input by :func:`_rings` one
    by one."""
    arr = np.asarray(geoms, dtype=object) if len(geoms) else np.zeros(0, dtype=object)
    if arr.ndim != 1 or not all(isinstance(g, shapely.Geometry) for g in geoms) or not bool(
            (shapely.get_type_id(arr) == 3).all()) or bool(shapely.is_empty(arr).any()):
        return stack_rings([_rings(g, "verified footprint") for g in geoms])
    # (a polygon without holes yields its exterior's coordinates: no ring geometry is built for it)
    rings = shapely.get_exterior_ring(arr) if bool(shapely.get_num_interior_rings(arr).any()) else arr
    coords, index = shapely.get_coordinates(rings, return_index=True)
    counts = np.bincount(index, minlength=len(arr))
    ends = np.cumsum(counts)
    keep = np.ones(len(coords), dtype=bool)
    keep[ends - 1] = False  # each ring's closing vertex (a repeat of its first)
    lengths = (counts - 1).astype(np.int64)
    return np.ascontiguousarray(coords[keep]), ring_starts(lengths), lengths, np.arange(len(arr), dtype=np.int64)


def _ring_geometries(items: Sequence[Any], rings: Sequence[list[np.ndarray]]) -> np.ndarray:
    """[g if a geometry else _ring_geometry(first ring)] for the detections, the polygons of ≥ 3
    vertices built and checked in one GEOS call each (the same geometries)."""
    out = np.empty(len(items), dtype=object)
    poly_k = []
    for k, (det, rs) in enumerate(zip(items, rings)):
        if isinstance(det, shapely.Geometry):
            out[k] = det
        elif len(rs[0]) >= 3:
            poly_k.append(k)
        else:
            out[k] = _ring_geometry(rs[0])
    if poly_k:
        coords = np.concatenate([rings[k][0] for k in poly_k], axis=0)
        index = np.repeat(np.arange(len(poly_k)), [len(rings[k][0]) for k in poly_k])
        out[np.asarray(poly_k)] = _valid_polygons(coords, index)
    return out


def _valid_polygons(coords: np.ndarray, index: np.ndarray) -> np.ndarray:
    """The polygons of the rings ``coords`` (V, 2) grouped by ``index`` (≥ 3 vertices each), each
    made valid where it is not (= :func:`_ring_geometry`), in one GEOS call each."""
    polys = shapely.polygons(shapely.linearrings(coords, indices=index))
    bad = ~shapely.is_valid(polys)
    if bad.any():
        polys[bad] = shapely.make_valid(polys[bad])
    return polys


def _line_of_sight(s_geom: Any, closest_point: Sequence[float] | None) -> np.ndarray:
    """The closest point c (x, y) of the verified footprint to the sensor (or the given one)."""
    if closest_point is None:
        return np.asarray(nearest_points(s_geom, Point(0.0, 0.0))[0].coords[0], dtype=np.float64)
    c = np.asarray(closest_point, dtype=np.float64)[:2]
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"closest_point must be finite (x, y), got {closest_point!r}")
    return c


def _coverage_rows(geoms: Sequence[Any], closest: np.ndarray, dets: "_Detections | Sequence[Any]",
                   depth_tolerance_m: float | None) -> list[float]:
    """:func:`coverage` of verified footprints ``geoms`` with closest points ``closest`` (S, 2), all
    lines of sight at once; ``dets`` prepared (:class:`_Detections`) or raw (prepared here, only
    when some footprint has a line of sight and something in front, as before)."""
    d = np.hypot(closest[:, 0], closest[:, 1])
    sight = d > 1e-9  # a footprint containing the sensor has no line of sight: coverage 0
    u = np.where(sight[:, None], closest / np.where(sight, d, 1.0)[:, None], np.array([1.0, 0.0]))
    d_los = np.where(sight, d, 1.0)
    # each footprint's own interval along its own line of sight (the kernel's diagonal)
    s_lo, s_hi = projection_kernel(*_stack_polygons(geoms), len(geoms), u, d_los, True)
    own_lo, own_hi = np.diagonal(s_lo).copy(), np.diagonal(s_hi).copy()
    valid = sight & (own_lo <= own_hi)
    if not valid.any():
        return [0.0] * len(geoms)
    if not isinstance(dets, _Detections):
        dets = _Detections(dets)
    lo, hi = dets.intervals(u, d_los)
    return _shares(own_lo, own_hi, d, valid, lo, hi, dets, depth_tolerance_m).tolist()


def _shares(s_lo, s_hi, d, valid, lo, hi, dets: "_Detections", depth_tolerance_m: float | None) -> np.ndarray:
    use_near = depth_tolerance_m is not None and bool(dets.items)
    # a detection's near range matters only where its interval meets a valid footprint's own one
    # (elsewhere the kernel adds nothing for it, whatever its range): GEOS measures only those
    meets = ((lo <= hi) & (np.maximum(lo, s_lo[:, None]) <= np.minimum(hi, s_hi[:, None])) & valid[:, None]).any(axis=0)
    near = dets.near_m(meets) if use_near else np.zeros(0)
    return covered_share_kernel(s_lo, s_hi, d, valid, lo, hi, near, use_near,
                                float(depth_tolerance_m) if use_near else 0.0)


def coverage(
    verified: Any,
    detections: Sequence[Any],
    *,
    closest_point: Sequence[float] | None = None,
    depth_tolerance_m: float | None = None,
) -> float:
    """Coverage ∈ [0, 1] of the verified obstacle footprint ``verified`` (ego frame, m) by the ML
    detection footprints ``detections`` (polygons or vertex lists, ego frame, m).

    ``closest_point`` (x, y) overrides the closest point of ``verified`` to the sensor (default:
    computed from the footprint). ``depth_tolerance_m`` (depth-aware coverage, issue 10): if given,
    a detection counts only if it places something at least as close as S: its near range (sensor
    → detection polygon, m) ≤ d + tolerance, d = the sensor → S distance. So an ML detection of a
    truck at 40 m does not cover a missed pedestrian at 10 m on the same bearing. None = bearing
    only (Perception Simplex; the ``no-depth-coverage`` mutant).
    A footprint containing the sensor has no line of sight: coverage 0 (conservative: unseen).
    """
    s_geom = _to_geometry(verified, "verified footprint")
    if s_geom.is_empty:
        raise ValueError("verified footprint is empty")
    return _coverage_rows([s_geom], _line_of_sight(s_geom, closest_point)[None, :], detections, depth_tolerance_m)[0]


def coverages(verified: Sequence[Polygon], detections: Sequence[Any], *,
              depth_tolerance_m: float | None = None) -> list[float]:
    """``[coverage(s, detections, depth_tolerance_m=…) for s in verified]`` (the same floats) for
    non-empty polygons ``verified``: the detections validated and their near ranges measured once,
    the closest points of all footprints in one GEOS call (the tick's assess stage, tracking.py)."""
    if not verified:
        return []
    geoms = np.asarray(verified, dtype=object)
    if bool(shapely.is_empty(geoms).any()):
        raise ValueError("verified footprint is empty")
    # nearest_points(s, origin)[0] is the first point of shapely.shortest_line(s, origin)
    closest = shapely.get_coordinates(shapely.shortest_line(geoms, _ORIGIN)).reshape(-1, 2, 2)[:, 0]
    return _coverage_rows(verified, closest, _Detections(detections), depth_tolerance_m)


def is_seen(
    verified: Any,
    detections: Sequence[Any],
    limit: float = PS_COVERAGE_LIMIT,
    **kwargs: Any,
) -> bool:
    """True when the ML detections cover the verified obstacle: coverage ≥ ``limit`` (0.75, PS)."""
    if not (isinstance(limit, (int, float)) and 0.0 < limit <= 1.0):
        raise ValueError(f"coverage limit must be in (0, 1], got {limit!r}")
    return coverage(verified, detections, **kwargs) >= limit


def budget_depth_tolerance_m(
    v_mps: float, a_brake_mps2: float, latency_s: float, front_overhang_m: float, scale: float, offset_m: float,
    ramp_s: float = 0.0,
    *,
    downhill_mps2: float = 0.0,
) -> float:
    """The distance error (m) the braking decision absorbs at speed ``v_mps`` (docs/safety.md
    "Coverage", sound depth tolerance; issue 18.7): the margin adjust() leaves.

    The layer brakes for an obstacle at measured distance d once adjust(d) − oh ≤ D_b(v), i.e. from
    d_brake = (D_b(v) + oh + offset)/scale on, while stopping needs only D_b(v) + oh. An obstacle
    whose true near face is δ nearer than the distance a decision is made on is still stopped for
    when δ ≤ d_brake − (D_b(v) + oh) = (D_b(v) + oh)·(1/scale − 1) + offset/scale. So an ML
    detection placed at most that much farther than the LiDAR obstacle carries no error the
    proof cannot absorb. With adjust = identity (scale 1, offset 0) it is 0: only a detection at
    least as close covers. (D_b with the full latency chain, brake ramp and downhill pull
    ``downhill_mps2``, m/s²: braking.braking_distance.)
    """
    need = _braking_distance_m(v_mps, a_brake_mps2, latency_s, ramp_s, downhill_mps2) + float(front_overhang_m)
    return max(0.0, (need + float(offset_m)) / float(scale) - need)


def _braking_distance_m(v: Any, a: Any, tau: Any, ramp: Any, g: Any = 0.0) -> float:
    """float(braking_distance(v, a, τ, ramp)) (m): for plain floats that pass its checks its
    scalar form (:func:`plain_db`) without the numpy scalar arithmetic, which costs more than the
    rest of the tick's coverage; else the validated public function (its errors)."""
    db = plain_db(v, a, tau, ramp, g)
    return db if db is not None else float(braking_distance(v, a, tau, ramp, downhill_mps2=g))


def plain_db(v: Any, a: Any, tau: Any, ramp: Any, g: Any = 0.0) -> float | None:
    """D_b (m) by braking._db (braking_distance's operations in its order: the same float) when
    every input is a plain float that passes braking_distance's checks; None otherwise."""
    if (type(v) is float and type(a) is float and type(tau) is float and type(ramp) is float
            and 0.0 <= v < math.inf and 0.0 < a < math.inf and 0.0 <= tau < math.inf and 0.0 <= ramp < math.inf
            and type(g) is float and 0.0 <= g < a):
        return _db(v, a, tau, ramp, g)
    return None

