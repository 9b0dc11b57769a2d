"""Footprint geometry of the closed-loop world (docs/simulator.md "Frames"): boxes as convex
polygons, their overlap (the collision check) and distances. numpy and synsimplex.planar's kernels
(no BLAS: the same floats on every CPU), no shapely in the per-tick path."""

from __future__ import annotations

import numpy as np

from synsimplex.planar import box_corners, rows_times


def rect_corners(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of a ``length`` x ``width`` box (m) centred at (cx, cy) with heading ``yaw``
    (rad), counter-clockwise from the front-left corner."""
    return box_corners(cx, cy, yaw, length, width)


def convex_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Do two convex polygons ((N, 2), (M, 2) vertices in order) overlap or touch? (separating axes)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        pa = rows_times(a, normals.T)  # (planar.rows_times: a @ normals.T with the same floats on every CPU)
        pb = rows_times(b, normals.T)
        if np.any(pa.max(axis=0) < pb.min(axis=0)) or np.any(pb.max(axis=0) < pa.min(axis=0)):
            return False
    return True


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two convex polygons (0 when they overlap), m."""
    if convex_overlap(a, b):
        return 0.0
    return min(_points_to_edges(a, b), _points_to_edges(b, a))


def point_polygon_distance(x: float, y: float, poly: np.ndarray) -> float:
    """Euclidean distance (m) from the point (x, y) to a convex polygon ((N, 2) vertices in
    counter-clockwise order), 0 inside or on it."""
    pts = np.asarray(poly, dtype=np.float64)
    edges = np.roll(pts, -1, axis=0) - pts
    rel = np.array([x, y]) - pts
    if np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0.0):
        return 0.0
    return _points_to_edges(np.array([[x, y]]), pts)


def _points_to_edges(points: np.ndarray, poly: np.ndarray) -> float:
    p0 = poly
    p1 = np.roll(poly, -1, axis=0)
    e = p1 - p0  # (M, 2)
    rel = points[:, None, :] - p0[None, :, :]  # (N, M, 2)
    t = np.clip((rel * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-12), 0.0, 1.0)
    nearest = p0[None] + t[..., None] * e[None]
    return float(np.sqrt(((points[:, None, :] - nearest) ** 2).sum(-1)).min())

