"""The central projection of coverage (safety/coverage.py's module docstring) for many lines of
sight and many polygons in one numba call (issue 19: a real sweep asks ~100 verified obstacles ×
~70 ML boxes per frame, one projection per pair).

Rings are given stacked: vertices (V, 2), the first vertex of each ring ``starts`` (N,), its vertex
count ``lengths`` (N,), and the polygon ``group`` (N,) each ring belongs to (a polygon may have
several rings, e.g. a MultiPolygon). For line of sight s (unit ``u[s]``, distance ``d[s]``) a
ring's interval is [min t, max t] of t(p) = d·(p·n)/(p·u), n = (−u_y, u_x), over its vertices,
after clipping the ring to the half-plane p·u ≥ δ (δ = max(1e-6·d, 1e-12); one
Sutherland–Hodgman pass; a single point is kept when p·u ≥ δ). A group's interval is the hull of
its rings'. Every dot product is written out as x·u_x + y·u_y (two products and one sum, no fused
multiply-add), so the floats do not depend on the BLAS library; ``projection_numpy`` is the same
arithmetic in numpy, the form the tests hold the kernel to.
"""

from __future__ import annotations

import numpy as np

from synsimplex.jit import kernel

#: the clip plane's offset: δ = max(REL_CLIP·d, MIN_CLIP) (m)
REL_CLIP = 1e-6
MIN_CLIP = 1e-12


@kernel(inline="always")
def _t(x, y, ux, uy, d):
    """(t, p·u) of point (x, y)."""
    pu = x * ux + y * uy
    pn = x * (-uy) + y * ux
    return d * pn / pu, pu


@kernel
def projection_kernel(verts, starts, lengths, group, n_groups, u, d, own_only):
    """(lo, hi), each (S, n_groups): every group's interval for every line of sight; lo > hi
    (+inf, −inf) where nothing of the group is in front (module docstring). ``own_only``: line s
    projects group s only (a polygon's own interval; the rest stay +inf, −inf)."""
    n_lines = u.shape[0]
    lo = np.full((n_lines, n_groups), np.inf)
    hi = np.full((n_lines, n_groups), -np.inf)
    for s in range(n_lines):
        ux, uy, ds = u[s, 0], u[s, 1], d[s]
        delta = max(REL_CLIP * ds, MIN_CLIP)
        for r in range(starts.shape[0]):
            a0, k, g = starts[r], lengths[r], group[r]
            if own_only and g != s:
                continue
            r_lo, r_hi = np.inf, -np.inf
            for i in range(k):
                xa, ya = verts[a0 + i, 0], verts[a0 + i, 1]
                fa = (xa * ux + ya * uy) - delta
                if fa >= 0.0:  # a vertex in front: kept as it is
                    t, _ = _t(xa, ya, ux, uy, ds)
                    r_lo, r_hi = min(r_lo, t), max(r_hi, t)
                if k > 1:  # the edge to the next vertex (the last joins the first) crossing the plane
                    j = a0 + (i + 1) % k
                    xb, yb = verts[j, 0], verts[j, 1]
                    fb = (xb * ux + yb * uy) - delta
                    if fa * fb < 0.0:
                        frac = fa / (fa - fb)
                        xc, yc = xa + (xb - xa) * frac, ya + (yb - ya) * frac
                        t, _ = _t(xc, yc, ux, uy, ds)
                        r_lo, r_hi = min(r_lo, t), max(r_hi, t)
            if r_lo <= r_hi:
                lo[s, g] = min(lo[s, g], r_lo)
                hi[s, g] = max(hi[s, g], r_hi)
    return lo, hi


@kernel
def covered_share_kernel(s_lo, s_hi, d, valid, lo, hi, near, use_near, tolerance_m):
    """Coverage (S,) of each line of sight's own interval [s_lo, s_hi] by the groups' intervals
    (lo, hi) (S, N): |∪_k (I_S ∩ I_k)| / |I_S| over the groups in front and, with ``use_near``,
    whose near range ``near[k]`` ≤ d + tolerance + 1e-9 (depth-aware coverage); 0 where not
    ``valid``; a point-like I_S is covered (1) or not (0). The union is merged in order of the
    intervals' lower ends: each merged run adds its length once."""
    n_lines, n = lo.shape
    out = np.zeros(n_lines)
    a = np.empty(n)
    b = np.empty(n)
    for s in range(n_lines):
        if not valid[s]:
            continue
        m = 0
        limit = d[s] + tolerance_m + 1e-9
        for k in range(n):
            if not lo[s, k] <= hi[s, k]:
                continue
            if use_near and near[k] > limit:
                continue
            x, y = max(lo[s, k], s_lo[s]), min(hi[s, k], s_hi[s])
            if x <= y:
                a[m], b[m] = x, y
                m += 1
        length = s_hi[s] - s_lo[s]
        if length <= 1e-12 * max(1.0, d[s]):
            out[s] = 1.0 if m > 0 else 0.0
            continue
        order = np.argsort(a[:m])  # ties on the lower end merge the same whatever their order
        total = 0.0
        cur_lo, cur_hi = 0.0, 0.0
        for j in range(m):
            x, y = a[order[j]], b[order[j]]
            if j == 0 or x > cur_hi:
                if j > 0:
                    total += cur_hi - cur_lo
                cur_lo, cur_hi = x, y
            else:
                cur_hi = max(cur_hi, y)
        if m > 0:
            total += cur_hi - cur_lo
        out[s] = min(1.0, max(0.0, total / length))
    return out


def clip_front(ring: np.ndarray, u: np.ndarray, delta: float) -> np.ndarray:
    """Clip a closed ring (K, 2) (last vertex joined to the first) to the half-plane p·u ≥ delta
    (one Sutherland–Hodgman pass, vectorised). Returns the clipped vertices (possibly none)."""
    a = ring
    b = np.roll(ring, -1, axis=0)
    fa = (a[:, 0] * u[0] + a[:, 1] * u[1]) - delta
    fb = (b[:, 0] * u[0] + b[:, 1] * u[1]) - delta
    inside = fa >= 0
    crossing = (fa * fb) < 0
    frac = np.where(crossing, fa / np.where(crossing, fa - fb, 1.0), 0.0)
    cross_pts = a + (b - a) * frac[:, None]
    # keep order: for each edge, the start vertex if inside, then the crossing point if any
    stacked = np.stack([a, cross_pts], axis=1).reshape(-1, 2)
    mask = np.stack([inside, crossing], axis=1).reshape(-1)
    return stacked[mask]


def projection_numpy(ring: np.ndarray, u: np.ndarray, d: float) -> tuple[float, float] | None:
    """One ring's interval by the same arithmetic in numpy (None: nothing in front)."""
    p = clip_front(np.asarray(ring, dtype=np.float64), u, max(REL_CLIP * d, MIN_CLIP))
    if len(p) == 0:
        return None
    pu = p[:, 0] * u[0] + p[:, 1] * u[1]
    t = d * (p[:, 0] * (-u[1]) + p[:, 1] * u[0]) / pu
    return float(t.min()), float(t.max())


def ring_starts(lengths: np.ndarray) -> np.ndarray:
    """The first vertex (int64) of each of consecutive rings of ``lengths`` vertices."""
    return np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)


def stack_rings(rings_per_group: list) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(verts (V, 2), starts, lengths, group) of validated vertex rings per group (module docstring)."""
    flat = [(g, np.asarray(r, dtype=np.float64)) for g, rings in enumerate(rings_per_group) for r in rings]
    if not flat:
        empty = np.zeros(0, dtype=np.int64)
        return np.zeros((0, 2)), empty, empty, empty
    lengths = np.array([len(r) for _, r in flat], dtype=np.int64)
    starts = ring_starts(lengths)
    verts = np.ascontiguousarray(np.concatenate([r for _, r in flat], axis=0))
    return verts, starts, lengths, np.array([g for g, _ in flat], dtype=np.int64)


__all__ = ["MIN_CLIP", "REL_CLIP", "clip_front", "covered_share_kernel", "projection_kernel", "projection_numpy",
           "ring_starts", "stack_rings"]
