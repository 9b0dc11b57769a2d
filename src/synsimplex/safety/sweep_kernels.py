"""Ver's whole swept footprint in one numba call (issue 19, fifth pass; docs/safety.md "Ver(x, plan)",
docs/benchmarks.md "Safety-layer stages per tick").

:func:`sweep_pairs` = the poses along the path, the corner sets of consecutive pairs and the straight
fallback stops (:func:`~synsimplex.safety.plan_verifier.fallback_parts`), which Ver built with ~25
numpy calls per check (~100 µs of a ~130 µs sweep). The kernels repeat the numpy forms' float
operations in their order (cumsum = a running sum, linspace = k·step + 0 with the end point set,
libm cos / sin / hypot as numpy's), so the corners are the same to the bit;
``tests/safety/test_sweep_kernels.py`` checks them against the numpy forms on random paths.
"""

from __future__ import annotations

import math

import numpy as np

from synsimplex.jit import kernel
from synsimplex.safety.footprint import _poses_kernel, _rectangles_kernel


@kernel
def _linspace0(stop, n):
    """``np.linspace(0.0, stop, n)`` for n ≥ 1 (numpy's operations: k·step + 0.0, the last = stop)."""
    out = np.empty(n)
    if n == 1:
        out[0] = 0.0 * stop + 0.0
        return out
    div = n - 1
    step = stop / div
    for k in range(n):
        if step == 0.0:
            out[k] = k / div * stop + 0.0
        else:
            out[k] = k * step + 0.0
    out[n - 1] = stop
    return out


@kernel
def fallback_corners(poses, horizon_m, from_m, length, width, overhang, heading_step):
    """:func:`~synsimplex.safety.plan_verifier.fallback_parts` on checked floats: the (J, 8, 2) corner
    sets of the straight stops begun at arc ``from_m`` (m) along ``poses`` (x, y, heading), one per
    heading from 0 to the path's there, at most ``heading_step`` (rad) apart, grown by the sampling
    error bound (see there)."""
    rest = horizon_m - from_m
    if not rest > 0.0:
        return np.empty((0, 8, 2))
    n_p = poses.shape[0]
    arc = np.zeros(n_p)
    acc = 0.0
    for k in range(1, n_p):  # (np.cumsum of np.hypot of the steps: a running sum)
        acc += math.hypot(poses[k, 0] - poses[k - 1, 0], poses[k, 1] - poses[k - 1, 1])
        arc[k] = acc
    i = 0  # searchsorted(arc, from_m, side="right") - 1 on the non-decreasing arc
    while i < n_p and arc[i] <= from_m:
        i += 1
    i = min(max(i - 1, 0), n_p - 1)
    j = min(i + 1, n_p - 1)
    span = arc[j] - arc[i]
    t = 0.0 if span <= 0.0 else min(max((from_m - arc[i]) / span, 0.0), 1.0)
    x0 = poses[i, 0] + t * (poses[j, 0] - poses[i, 0])
    y0 = poses[i, 1] + t * (poses[j, 1] - poses[i, 1])
    heading = poses[j, 2] if t > 0.0 else poses[i, 2]
    reach = rest + overhang + length + width
    step = min(width / reach, heading_step)
    n = int(math.ceil(abs(heading) / step - 1e-12)) + 1 if heading != 0.0 else 1
    grow = 0.0
    if n > 1:
        delta = abs(heading) / (n - 1)
        grow = (length + width) * delta / 2.0 + reach * delta * delta / 8.0
    psi = _linspace0(heading, n)
    ends = np.empty((2 * n, 3))
    for k in range(n):
        ends[k, 0] = x0
        ends[k, 1] = y0
        ends[k, 2] = psi[k]
        ends[n + k, 0] = x0 + rest * math.cos(psi[k])
        ends[n + k, 1] = y0 + rest * math.sin(psi[k])
        ends[n + k, 2] = psi[k] + 0.0
    both = _rectangles_kernel(ends, length + 2.0 * grow, width + 2.0 * grow, overhang + grow)
    out = np.empty((n, 8, 2))
    out[:, :4] = both[:n]
    out[:, 4:] = both[n:]
    return out


@kernel
def sweep_pairs(pts, horizon_m, step_m, length, width, overhang, with_fallback, from_m, fallback_horizon_m, heading_step):
    """(poses, corner sets) of :func:`~synsimplex.safety.plan_verifier.plan_sweep`: the poses along
    ``pts`` over ``horizon_m`` every ≤ ``step_m`` (m), the (M−1, 8, 2) corners of consecutive pairs
    ((1, 4, 2) for one pose, doubled to (1, 8, 2) when fallback stops follow) and, with
    ``with_fallback``, the straight stops from arc ``from_m`` to ``fallback_horizon_m`` (m: the brake's
    own stopping horizon, at most ``horizon_m``)."""
    poses = _poses_kernel(pts, horizon_m, step_m)
    corners = _rectangles_kernel(poses, length, width, overhang)
    m = corners.shape[0]
    if m == 1:
        pairs = corners
    else:
        pairs = np.empty((m - 1, 8, 2))
        pairs[:, :4] = corners[:-1]
        pairs[:, 4:] = corners[1:]
    if not with_fallback:
        return poses, pairs
    extra = fallback_corners(poses, fallback_horizon_m, from_m, length, width, overhang, heading_step)
    if extra.shape[0] == 0:
        return poses, pairs
    out = np.empty((pairs.shape[0] + extra.shape[0], 8, 2))
    if pairs.shape[1] == 8:
        out[:pairs.shape[0]] = pairs
    else:
        out[:pairs.shape[0], :4] = pairs
        out[:pairs.shape[0], 4:] = pairs
    out[pairs.shape[0]:] = extra
    return poses, out


__all__ = ["fallback_corners", "sweep_pairs"]
