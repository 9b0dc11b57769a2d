"""Keep-out regions of verified obstacles for S2M guardrails and Ver (paper §Application to AVs,
"Safety Layer to ML Layer Communication"; docs/safety.md "Keep-outs")."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from synsimplex.jit import kernel
from synsimplex.safety.buffer_kernel import QUAD_SEGS, certainly_simple_convex, convex_hulls, round_buffers
from synsimplex.safety.footprint import KeepOutArrays, ring_boxes


def keep_out_polygon(footprint: Polygon, margin_m: float, shadow_m: float) -> Polygon:
    """Keep-out region of a verified obstacle (ego frame, m): the convex hull of the footprint and
    its copy pushed radially away from the sensor by ``shadow_m`` (the occluded part behind the
    visible face), buffered by ``margin_m``."""
    pts = np.asarray(footprint.exterior.coords, dtype=np.float64)
    if shadow_m > 0:
        r = np.hypot(pts[:, 0], pts[:, 1])
        r = np.where(r > 1e-9, r, 1.0)
        pts = np.vstack([pts, pts + pts / r[:, None] * shadow_m])
    hull = shapely.convex_hull(shapely.multipoints(pts))
    return hull.buffer(margin_m) if margin_m > 0 else hull


def keep_out_polygons(footprints: Sequence[Polygon], margin_m: float, shadow_m: float) -> list[Polygon]:
    """:func:`keep_out_polygon` of every footprint, the hulls and buffers by the kernels of
    safety/buffer_kernel.py where they are certain to give GEOS's coordinates, by one vectorised
    shapely call per step otherwise (same points in the same order per polygon, so the same hulls
    and buffers)."""
    if not footprints:
        return []
    prepared = _hull_points(footprints, float(shadow_m))
    if prepared is None:  # degenerate input: one by one
        return [keep_out_polygon(fp, margin_m, shadow_m) for fp in footprints]
    pts, idx, counts = prepared
    if _KERNEL_GEOS:
        out = _by_kernels(pts, np.searchsorted(idx, np.arange(len(counts) + 1)), float(margin_m))
        if all(poly is not None for poly in out):
            return out
    else:
        out = [None] * len(counts)
    # a linestring is only a cheap container of the points for the hull (GEOS takes the hull of
    # the same coordinate list as for a multipoint, without building one Point per vertex); with
    # as many points per polygon (one footprint, or hulls of one size) the (k, n, 2) form builds
    # the same linestrings without shapely's per-call grouping by index
    if min(counts) == max(counts):
        lines = shapely.linestrings(pts.reshape(len(counts), len(pts) // len(counts), 2))
    else:
        lines = shapely.linestrings(pts, indices=idx)
    hulls = shapely.convex_hull(lines)
    made = _buffered(hulls, float(margin_m)) if margin_m > 0 else list(hulls)
    return [mine if mine is not None else theirs for mine, theirs in zip(out, made)]


def keep_out_rings(footprints: Sequence[Polygon], margin_m: float, shadow_m: float) -> list[np.ndarray | Polygon]:
    """:func:`keep_out_polygons` without building the polygons the layer does not need: per
    footprint, a keep-out the kernels make (GEOS's coordinates, as in :func:`keep_out_polygons`)
    whose ring is certainly a simple convex polygon
    (:func:`~synsimplex.safety.buffer_kernel.certainly_simple_convex`, so valid: what
    ``as_keep_out_polygon`` would return unchanged) comes as that closed ring, an (n + 1, 2)
    read-only float array (the Polygon's exterior coordinates, bit for bit); every other keep-out
    as its Polygon from :func:`keep_out_polygons`. For the layer's Ver and guardrails
    (:class:`~synsimplex.safety.verification.VerificationMixin`; docs/safety.md "Keep-outs")."""
    return keep_out_batch(footprints, margin_m, shadow_m)[0]


def keep_out_batch(footprints: Sequence[Polygon], margin_m: float,
                   shadow_m: float) -> tuple[list[np.ndarray | Polygon], KeepOutArrays | None]:
    """(:func:`keep_out_rings` of the footprints, and where every one is a ring the
    :class:`~synsimplex.safety.footprint.KeepOutArrays` of them all — those of
    :meth:`~synsimplex.safety.footprint.KeepOutArrays.from_rings`, straight from the kernel's arrays —
    else None). The footprints' coordinates come in one shapely call where each is a polygon
    without holes (its coordinates are then its exterior ring's), and the shadow, hull, buffer,
    validity proof and boxes in one numba call (:func:`_keep_out_kernel`)."""
    out: list = [None] * len(footprints)
    arrays = None
    if footprints and _KERNEL_GEOS and all(type(fp) is Polygon for fp in footprints):
        # (a Polygon by its exact type: shapely's type-id call costs more than the check of the types)
        geoms = np.empty(len(footprints), dtype=object)
        geoms[:] = list(footprints)
        pts, idx = shapely.get_coordinates(geoms, return_index=True)
        ring_pts, ring_starts, ok, boxes, state = _keep_out_kernel(pts, idx, len(geoms), float(shadow_m), float(margin_m))
        # (the kernel sees a hole where a footprint's first coordinate comes back before its last one,
        # a closed exterior ring followed by more; only then is shapely asked: a ring that touches its
        # own start is no hole, and its coordinates are then its exterior's)
        if state != _MAYBE_HOLES or not shapely.get_num_interior_rings(geoms).any():
            ring_pts.setflags(write=False)
            bounds = ring_starts.tolist()
            if state == _ALL_RINGS:
                out = [ring_pts[bounds[k]:bounds[k + 1]] for k in range(len(out))]
                arrays = KeepOutArrays.from_ring_batch(ring_pts, ring_starts, boxes, out, ok, state == _ALL_RINGS)
            else:
                for k in np.flatnonzero(ok).tolist():
                    out[k] = ring_pts[bounds[k]:bounds[k + 1]]
                if ok.all():
                    arrays = KeepOutArrays.from_ring_batch(ring_pts, ring_starts, boxes, list(out))
    rest = [k for k, ring in enumerate(out) if ring is None]
    if rest:
        for k, poly in zip(rest, keep_out_polygons([footprints[k] for k in rest], margin_m, shadow_m)):
            out[k] = poly
    return out, arrays


#: :func:`_keep_out_kernel`'s state: every ring made and its box finite; not every one (or a box not
#: finite); a footprint's first coordinate comes back before its last (a hole, or a ring through its start)
_ALL_RINGS, _SOME_RINGS, _MAYBE_HOLES = 0, 1, 2


@kernel
def _keep_out_kernel(pts, idx, n, shadow_m, margin_m):
    """The keep-out rings of the n point groups pts[idx == k] (idx ascending; a footprint's vertices)
    as :func:`_by_kernels` makes them: the shadow copies (:func:`_with_shadow`, with ``shadow_m`` > 0),
    the hull (:func:`~synsimplex.safety.buffer_kernel.convex_hulls`), the round buffer
    (:func:`~synsimplex.safety.buffer_kernel.round_buffers`, with ``margin_m`` > 0). Returns (ring
    points, ring starts (n + 1), ok (n,): made and certainly simple
    (:func:`~synsimplex.safety.buffer_kernel.certainly_simple_convex`), boxes (n, 4): each ring's
    bounds, NaN where it has no point, state): :data:`_MAYBE_HOLES` where a group's first point comes
    back before its last (its coordinates may hold a hole after a closed exterior ring), else
    :data:`_ALL_RINGS` where every ring is ok and every box finite, else :data:`_SOME_RINGS`."""
    raw = np.searchsorted(idx, np.arange(n + 1))
    maybe_holes = False
    for k in range(n):
        for i in range(raw[k] + 1, raw[k + 1] - 1):
            if pts[i, 0] == pts[raw[k], 0] and pts[i, 1] == pts[raw[k], 1]:
                maybe_holes = True
    if shadow_m > 0:
        pts, idx = _with_shadow(pts, idx, shadow_m)
    starts = np.searchsorted(idx, np.arange(n + 1))
    hull_pts, hull_starts, hull_ok = convex_hulls(pts, starts)
    if margin_m > 0:
        ring_pts, ring_starts, ok = round_buffers(hull_pts, hull_starts, margin_m)
    else:
        ring_pts, ring_starts, ok = hull_pts, hull_starts, hull_ok
    ok = ok & certainly_simple_convex(ring_pts, ring_starts)
    boxes = ring_boxes(ring_pts, ring_starts)
    state = _ALL_RINGS if ok.all() and np.isfinite(boxes).all() else _SOME_RINGS
    return ring_pts, ring_starts, ok, boxes, _MAYBE_HOLES if maybe_holes else state


def _hull_points(footprints: Sequence[Polygon], shadow_m: float) -> tuple[np.ndarray, np.ndarray, list[int]] | None:
    """The points whose hull is each footprint's keep-out (its exterior ring's vertices, then with a
    shadow their pushed copies, :func:`_with_shadow`), their footprint indices and the ring sizes;
    None when a ring has fewer than 2 coordinates (degenerate input)."""
    rings = shapely.get_exterior_ring(np.asarray(footprints, dtype=object))
    counts = shapely.get_num_coordinates(rings).tolist()
    if min(counts) < 2:
        return None
    pts, idx = shapely.get_coordinates(rings, return_index=True)
    if shadow_m > 0:
        # per polygon: its vertices, then their pushed copies (the per-polygon vstack order)
        pts, idx = _with_shadow(pts, idx, shadow_m)
    return pts, idx, counts


def _kernel_rings(pts: np.ndarray, starts: np.ndarray, margin_m: float) -> tuple[tuple, tuple]:
    """(hulls, keep-outs) of the point groups pts[starts[k]:starts[k + 1]] as the kernels make them,
    each (points, ring starts, ok): :func:`~synsimplex.safety.buffer_kernel.convex_hulls`, and those
    buffered by :func:`~synsimplex.safety.buffer_kernel.round_buffers` (the hulls themselves without
    a margin)."""
    hulls = convex_hulls(pts, starts)
    return hulls, (round_buffers(hulls[0], hulls[1], margin_m) if margin_m > 0 else hulls)


def _by_kernels(pts: np.ndarray, starts: np.ndarray, margin_m: float) -> list[Polygon | None]:
    """The keep-outs of the point groups pts[starts[k]:starts[k + 1]] that the kernels are certain of
    (:func:`_kernel_rings`: GEOS's hull and buffer coordinates), None for the others; a hull whose
    buffer the kernel leaves to GEOS is buffered by GEOS."""
    (hull_pts, hull_starts, hull_ok), rings = _kernel_rings(pts, starts, margin_m)
    out = _ragged_polygons(*rings)  # (an empty ring is flagged)
    if not margin_m > 0:
        return out
    unsure = [k for k, poly in enumerate(out) if poly is None and hull_ok[k]]
    if unsure:
        hulls = _ragged_polygons(hull_pts, hull_starts, hull_ok)
        for k, poly in zip(unsure, _geos_buffers(np.asarray([hulls[k] for k in unsure], dtype=object), margin_m)):
            out[k] = poly
    return out


def _ragged_polygons(pts: np.ndarray, starts: np.ndarray, ok: np.ndarray) -> list[Polygon | None]:
    """Polygons of the closed rings pts[starts[k]:starts[k + 1]] where ``ok[k]`` (None elsewhere: no ring)."""
    out: list = [None] * len(ok)
    n_ok = int(ok.sum())
    if n_ok:
        made = shapely.from_ragged_array(shapely.GeometryType.POLYGON, pts,
                                         (np.concatenate(([0], starts[1:][ok])), np.arange(n_ok + 1)))
        for k, poly in zip(np.flatnonzero(ok).tolist(), made):
            out[k] = poly
    return out


def _geos_buffers(hulls: np.ndarray, margin_m: float) -> np.ndarray:
    """GEOS's ``buffer(hull, margin_m)`` of each hull (round joins and caps, :data:`QUAD_SEGS`)."""
    # quad_segs=16: the default of Polygon.buffer, which the per-polygon version used; the styles
    # are shapely's defaults given as their enum values (no name lookup per call)
    return shapely.buffer(hulls, margin_m, quad_segs=QUAD_SEGS, cap_style=shapely.BufferCapStyle.round,
                          join_style=shapely.BufferJoinStyle.round)


#: the kernel's thresholds are those measured on GEOS 3.14 (buffer_kernel.py): another GEOS buffers alone
_KERNEL_GEOS = shapely.geos_version[:2] == (3, 14)


def _buffered(hulls: np.ndarray, margin_m: float) -> list[Polygon]:
    """``buffer(hull, margin_m)`` of each hull as GEOS makes it: the convex polygons' curves from
    :func:`~synsimplex.safety.buffer_kernel.round_buffers` (the same coordinates), GEOS for the rest
    (degenerate hulls, and any ring the kernel is not certain of)."""
    out: list = [None] * len(hulls)
    polygon = np.flatnonzero(shapely.get_type_id(hulls) == 3) if _KERNEL_GEOS else ()
    if len(polygon):
        coords, idx = shapely.get_coordinates(shapely.get_exterior_ring(hulls[polygon]), return_index=True)
        made = _ragged_polygons(*round_buffers(coords, np.searchsorted(idx, np.arange(len(polygon) + 1)), margin_m))
        for k, poly in zip(polygon.tolist(), made):
            out[k] = poly
    rest = [k for k, poly in enumerate(out) if poly is None]
    if rest:
        for k, poly in zip(rest, _geos_buffers(hulls[rest], margin_m)):
            out[k] = poly
    return out


@kernel
def _with_shadow(pts, idx, shadow_m):
    """The vertices ``pts`` (N, 2) of the polygons ``idx`` (N, grouped by polygon, ascending) with,
    after each polygon's own vertices, their copies pushed radially by ``shadow_m`` (m):
    p + p/|p|·shadow (|p| ≤ 1e-9 counts as 1), the operations of :func:`keep_out_polygon` in its
    order (x + (x / r)·shadow), so the same floats."""
    n = pts.shape[0]
    out = np.empty((2 * n, 2))
    owner = np.empty(2 * n, dtype=idx.dtype)
    row = 0
    start = 0
    while start < n:
        end = start
        while end < n and idx[end] == idx[start]:
            end += 1
        for i in range(start, end):
            out[row, 0] = pts[i, 0]
            out[row, 1] = pts[i, 1]
            owner[row] = idx[i]
            row += 1
        for i in range(start, end):
            r = np.hypot(pts[i, 0], pts[i, 1])
            if not r > 1e-9:
                r = 1.0
            out[row, 0] = pts[i, 0] + pts[i, 0] / r * shadow_m
            out[row, 1] = pts[i, 1] + pts[i, 1] / r * shadow_m
            owner[row] = idx[i]
            row += 1
        start = end
    return out, owner


#: relative and absolute slack (m) of :func:`keep_out_boxes`: a GEOS round-buffer vertex lies at
#: the margin from its centre up to a few ulps, so a far wider allowance keeps the box an outer bound
_REACH_REL = 1e-6
_REACH_ABS_M = 1e-6
#: below this positive margin (m) :func:`keep_out_boxes` gives no box: GEOS buffers a polygon by a
#: margin of 1e-299 m to an empty one
BOX_MIN_MARGIN_M = 1e-3


def keep_out_boxes(footprints: Sequence[Polygon], margin_m: float, shadow_m: float) -> np.ndarray:
    """(K, 4) boxes (xmin, ymin, xmax, ymax, m) that contain the keep-out of each footprint
    (:func:`keep_out_polygon`) without building it: the box of the footprint's vertices and their
    copies pushed radially by ``shadow_m`` — the hull's own points, so its box — grown by
    ``margin_m`` (the round buffer's reach) plus a slack. A footprint without coordinates, or with
    one that is not finite, gets a NaN box (whose keep-out is to be built and judged), and so does
    every footprint under a margin in (0, :data:`BOX_MIN_MARGIN_M`), where GEOS's buffer can come
    out empty (a keep-out Ver refuses, so not clear: the box would call it far). For Ver's
    pre-filter (:meth:`~synsimplex.safety.verification.VerificationMixin._plan_clear_each`): a keep-out
    whose box is far from a sweep is far from it."""
    geoms = np.empty(len(footprints), dtype=object)
    geoms[:] = list(footprints)
    pts, idx = shapely.get_coordinates(geoms, return_index=True)
    shadow = float(shadow_m) if shadow_m > 0 else 0.0
    margin = float(margin_m) if margin_m > 0 else 0.0
    if 0.0 < margin < BOX_MIN_MARGIN_M or not math.isfinite(margin + shadow):
        return np.full((len(geoms), 4), np.nan)
    return _keep_out_boxes(pts, idx, len(geoms), shadow, margin * (1.0 + _REACH_REL) + _REACH_ABS_M)


@kernel
def _keep_out_boxes(pts, idx, n, shadow_m, reach_m):
    """boxes[k] of the points pts[idx == k] and their radially pushed copies (``p + p/|p|·shadow``,
    |p| ≤ 1e-9 counts as 1, as :func:`_with_shadow`), grown by ``reach_m``; NaN where polygon k has
    no point or a non-finite one."""
    boxes = np.full((n, 4), np.nan)
    seen = np.zeros(n, dtype=np.bool_)
    bad = np.zeros(n, dtype=np.bool_)
    for i in range(pts.shape[0]):
        k = idx[i]
        x, y = pts[i, 0], pts[i, 1]
        if not (math.isfinite(x) and math.isfinite(y)):
            bad[k] = True
            continue
        r = np.hypot(x, y)
        if not r > 1e-9:
            r = 1.0
        xs = (x, x + x / r * shadow_m)
        ys = (y, y + y / r * shadow_m)
        for j in range(2):
            if not seen[k]:
                boxes[k, 0] = boxes[k, 2] = xs[j]
                boxes[k, 1] = boxes[k, 3] = ys[j]
                seen[k] = True
            else:
                boxes[k, 0] = min(boxes[k, 0], xs[j])
                boxes[k, 2] = max(boxes[k, 2], xs[j])
                boxes[k, 1] = min(boxes[k, 1], ys[j])
                boxes[k, 3] = max(boxes[k, 3], ys[j])
    for k in range(n):
        if bad[k] or not seen[k]:
            boxes[k, :] = np.nan
        else:
            boxes[k, 0] -= reach_m
            boxes[k, 1] -= reach_m
            boxes[k, 2] += reach_m
            boxes[k, 3] += reach_m
    return boxes


def polylines(polygons: Sequence[Polygon]) -> tuple:
    """Exterior rings (without the closing vertex) as tuple-of-tuples polylines (= ``as_polyline``
    of each ring's coordinates), converted in one pass: the form of ``Guardrails.keep_out``."""
    if not polygons:
        return ()
    rings = shapely.get_exterior_ring(np.asarray(polygons, dtype=object))
    pts = shapely.get_coordinates(rings)
    xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
    out, start = [], 0
    for n in shapely.get_num_coordinates(rings).tolist():
        if not n:  # no exterior ring (a degenerate hull): no polyline, as before
            continue
        end = start + n - 1  # each ring's closing vertex
        out.append(tuple(zip(xs[start:end], ys[start:end])))
        start = end + 1
    return tuple(out)


def ring_arrays(keep_outs: Sequence[np.ndarray | Polygon]) -> list[np.ndarray]:
    """The polylines of :func:`keep_out_rings`' keep-outs as (n, 2) float arrays, in order, for
    ``Guardrails.of_arrays`` (issue 19, dec8): a closed ring gives itself without the closing vertex
    (a view: a kernel's ring is read-only; the floats of :func:`polylines` of the polygon whose
    exterior it is), a Polygon the arrays of its :func:`polylines` (none without an exterior ring)."""
    out: list = []
    for item in keep_outs:
        if isinstance(item, np.ndarray):
            out.append(item[:-1])
        else:
            out.extend(np.array(line, dtype=np.float64).reshape(-1, 2) for line in polylines([item]))
    return out


__all__ = ["keep_out_batch", "keep_out_boxes", "keep_out_polygon", "keep_out_polygons", "keep_out_rings", "polylines", "ring_arrays"]
