"""The obstacle grouping kernel (obstacles._group_points_kernel, issue 19 det10: the extremes found in
the closest-point pass, the octagon's edges formed once, a square root only below the best square,
a column's copies of a point left out of the hull's sort) against a plain numpy oracle of the
grouping as it was before (per cluster in pixel order: z range, the first horizontally closest
point, the Akl–Toussaint octagon filter, Andrew's monotone chain over a stable sort of the float32
(x, y) sort keys), every output compared by its bytes (signed zeros included), on frames with
vertical faces (one column's beams returning the same (x, y)), signed zeros, copies one float32
step apart and clusters of one repeated point (a range image holds finite coordinates only: the
projection drops the others)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.lidar.obstacles import group_at_kernel, group_kernel


def _sort_key(v: np.ndarray) -> np.ndarray:
    b = (v.astype(np.float32) + np.float32(0.0)).view(np.uint32).astype(np.uint64)
    return np.where(b & np.uint64(0x80000000), ~b & np.uint64(0xFFFFFFFF), b | np.uint64(0x80000000))


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _hull(xy: np.ndarray) -> list:
    """The former kernel's hull of one cluster's float64 (x, y), in pixel order."""
    m_all = len(xy)
    keep = np.ones(m_all, dtype=bool)
    if m_all > 16:
        x, y = xy[:, 0], xy[:, 1]
        ext = [0] * 8
        for j in range(m_all):  # the first index reaching each extreme
            for e, (val, better) in enumerate(((x, -1), (x + y, -1), (y, -1), (x - y, 1), (x, 1), (x + y, 1),
                                               (y, 1), (y - x, 1))):
                if (val[j] < val[ext[e]]) if better < 0 else (val[j] > val[ext[e]]):
                    ext[e] = j
        for j in range(m_all):
            edges = [(ext[e], ext[(e + 1) % 8]) for e in range(8) if ext[e] != ext[(e + 1) % 8]]
            keep[j] = not (edges and all(_cross(xy[p0], xy[p1], xy[j]) > 0.0 for p0, p1 in edges))
    pts = xy[keep]
    if len(pts) == 0:
        return []
    key = (_sort_key(pts[:, 0]) << np.uint64(32)) | _sort_key(pts[:, 1])
    order = np.argsort(key, kind="stable")
    stack: list[int] = []
    for i in order:
        while len(stack) >= 2 and _cross(pts[stack[-2]], pts[stack[-1]], pts[i]) <= 0.0:
            stack.pop()
        stack.append(i)
    lower = len(stack) + 1
    for i in order[-2::-1]:
        while len(stack) >= lower and _cross(pts[stack[-2]], pts[stack[-1]], pts[i]) <= 0.0:
            stack.pop()
        stack.append(i)
    n_h = 1 if len(pts) == 1 else max(len(stack) - 1, 1)
    return [pts[stack[i]] for i in range(n_h)]


def _oracle(labels: np.ndarray, xyz: np.ndarray):
    flat = labels.ravel()
    where = np.flatnonzero(flat)
    n_labels = int(flat.max(initial=0))
    lab = flat[where]
    order = np.argsort(lab, kind="stable")
    pts = xyz.reshape(-1, 3)[where[order]]
    offsets = np.zeros(n_labels + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(np.bincount(lab, minlength=n_labels + 1)[1:])
    z_min, z_max, closest, dist, hull, hull_off = [], [], [], [], [], [0]
    for k in range(n_labels):
        p = pts[offsets[k]:offsets[k + 1]].astype(np.float64)
        z_min.append(min(p[:, 2], default=math.inf) if len(p) else math.inf)
        z_max.append(max(p[:, 2], default=-math.inf) if len(p) else -math.inf)
        best, bi = math.inf, int(offsets[k])
        for j, (x, y) in enumerate(p[:, :2]):
            d = math.sqrt(x * x + y * y)
            if d < best:
                best, bi = d, int(offsets[k]) + j
        closest.append(bi)
        dist.append(best)
        h = _hull(p[:, :2])
        hull.extend(h)
        hull_off.append(hull_off[-1] + len(h))
    return (n_labels, offsets, pts, np.array(z_min), np.array(z_max), np.array(closest, dtype=np.int64),
            np.array(dist), np.array(hull, dtype=np.float64).reshape(-1, 2), np.array(hull_off, dtype=np.int64))


def _frame(seed: int, n_rows: int = 16, n_cols: int = 40):
    """Labels and xyz with faces: each cluster a run of columns whose rows share one (x, y) (a
    vertical face) or scatter; some faces at x = ±0.0, some cells one float32 step off the face,
    some clusters one repeated point."""
    rng = np.random.default_rng(seed)
    labels = np.zeros((n_rows, n_cols), dtype=np.int32)
    xyz = np.zeros((n_rows, n_cols, 3), dtype=np.float32)
    k = 0
    c = 0
    while c < n_cols - 1:
        w = int(rng.integers(1, 8))
        rows = slice(int(rng.integers(0, n_rows // 2)), int(rng.integers(n_rows // 2 + 1, n_rows + 1)))
        k += 1
        labels[rows, c:c + w] = k
        kind = k % 6
        base = rng.uniform(-30, 30, 2)
        for cc in range(c, min(c + w, n_cols)):
            xy = base + (cc - c) * rng.normal(0, 0.3, 2)
            n = rows.stop - rows.start
            if kind == 0:  # scatter
                vals = xy + rng.normal(0, 0.5, (n, 2))
            elif kind == 1:  # a face with signed zeros
                vals = np.tile([0.0 if cc % 2 else -0.0, xy[1]], (n, 1))
                vals[rng.random(n) < 0.5, 0] *= -1.0
            elif kind == 2:  # one point repeated in every cell
                vals = np.tile(base, (n, 1))
            elif kind == 3:  # a face with a cell one float32 step off now and then
                vals = np.tile(xy.astype(np.float32), (n, 1))
                if rng.random() < 0.5:
                    i, j = int(rng.integers(n)), int(rng.integers(2))
                    vals[i, j] = np.nextafter(vals[i, j], np.float32(np.inf))
            else:  # a face: every beam of the column returns the same (x, y)
                vals = np.tile(xy, (n, 1))
                if kind == 5:
                    vals[rng.random(n) < 0.2] += rng.normal(0, 1e-3, 2)
            xyz[rows, cc, :2] = vals
            xyz[rows, cc, 2] = rng.uniform(-1.5, 1.5, n)
        c += w + int(rng.integers(0, 2))
    return labels, xyz


def _bytes(arrays) -> list[bytes]:
    return [np.ascontiguousarray(a).tobytes() for a in arrays]


@pytest.mark.parametrize("seed", range(40))
def test_group_kernel_is_the_former_grouping_byte_for_byte(seed):
    labels, xyz = _frame(seed)
    want = _oracle(labels, xyz)
    got = group_kernel(labels, xyz)
    where = np.flatnonzero(labels.ravel())
    got_at = group_at_kernel(labels, xyz, where)
    for result in (got, got_at):
        n_labels, smallest, offsets, pts, z_min, z_max, closest, dist, hull_xy, hull_off = result
        assert n_labels == want[0] and smallest == 0
        assert _bytes((offsets, pts, z_min, z_max, closest, dist, hull_xy, hull_off)) == _bytes(want[1:])


def test_the_oracle_sees_a_signed_zero():
    """The byte comparison can fail: a hull vertex's −0.0 made +0.0 changes it."""
    labels, xyz = _frame(1)
    hull_xy = _oracle(labels, xyz)[7]
    flipped = np.where(hull_xy == 0.0, np.copysign(0.0, -np.copysign(1.0, hull_xy)), hull_xy)
    assert (hull_xy == 0.0).any() and _bytes([flipped]) != _bytes([hull_xy])
