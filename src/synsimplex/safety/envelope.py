"""Braking envelope, speed cap and the plan verifier Ver(x, plan) of the AV safety layer.

Paper §Application to AVs ("Safety Layer", "Safety Layer to ML Layer Communication") and
docs/design.md "Safety layer" / "LiDAR safety perception — v_max_safe". The numbers default to
Perception Simplex's override decision (``data/sensors/apollo-lgsvl-32.json``,
``override_decision``): guaranteed braking deceleration 7.0 m/s², control latency 0.01 s,
distance adjustment adjust(d) = 0.95·d − 0.1 m, contact tolerance 0.1 m.

Ego frame (docs/interfaces.md): origin on the ground under the LiDAR, x forward, y left, m.
The ego body is the rectangle x ∈ [front_overhang − length, front_overhang], |y| ≤ width/2.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

from synsimplex.jit import kernel
import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from synsimplex.mission.types import EgoState, Plan

#: Perception Simplex override-decision numbers (apollo-lgsvl-32.json "override_decision").
PS_BRAKE_DECEL_MPS2 = 7.0
PS_CONTROL_LATENCY_S = 0.01
PS_COVERAGE_LIMIT = 0.75
PS_ADJUST_SCALE = 0.95
PS_ADJUST_OFFSET_M = 0.1
PS_CONTACT_TOLERANCE_M = 0.1

#: Ver's defaults: the plan path must start within this of the ego, m; slack of the speed-cap test, m/s
PATH_START_TOLERANCE_M = 0.5
SPEED_TOLERANCE_MPS = 1e-6


def check_number(name: str, value: Any, *, lo: float = 0.0, lo_open: bool = False, allow_inf: bool = False) -> float:
    """Validate a scalar: a real number (not bool), finite unless ``allow_inf``, ≥ lo (or > lo)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (not allow_inf and not math.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if (v <= lo) if lo_open else (v < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    return v


def _check_array(name: str, value: Any) -> np.ndarray:
    """Validate a scalar or array of non-negative finite numbers; returns float64 array (a
    numpy float64 scalar for a plain number: the per-tick hot path skips the array checks)."""
    if type(value) is float or type(value) is int:
        if 0.0 <= value < math.inf:  # False for NaN
            return np.float64(value)
    arr = np.asarray(value, dtype=np.float64) if not isinstance(value, (bool, np.bool_)) else None
    if arr is None or arr.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return arr


def _out(arr: np.ndarray) -> Any:
    return float(arr) if arr.ndim == 0 else arr


def braking_distance(v_mps: Any, a_brake_mps2: float, latency_s: float, ramp_s: float = 0.0) -> Any:
    """D_b(v), m: distance travelled from the moment an obstacle is sensed until standstill
    (docs/design.md "Braking zone"; docs/safety.md "Latency chain and brake profile"). The speed stays
    v during the total latency τ (``latency_s``: frame age + detection deadline + control period
    + actuator dead time, s); then the deceleration ramps linearly from 0 to ``a`` (m/s²) over
    ``ramp_s`` (s, jerk a/ramp_s) and stays at ``a``:

    * ramp_s = 0: D_b = v·τ + v²/(2a) (Perception Simplex);
    * v ≥ a·T/2 (the ramp ends before standstill): D_b = v·τ + v²/(2a) + v·T/2 − a·T²/24;
    * v < a·T/2 (standstill during the ramp, at t* = √(2vT/a)): D_b = v·τ + (2/3)·v·t*.

    ``v_mps`` may be a scalar (returns float) or an array (returns an array).
    """
    v = _check_array("v_mps", v_mps)
    a = check_number("a_brake_mps2", a_brake_mps2, lo_open=True)
    tau = check_number("latency_s", latency_s)
    ramp = check_number("ramp_s", ramp_s)
    if ramp == 0.0:
        return _out(v * tau + v * v / (2.0 * a))
    return _out(v * tau + ramp_distance(v, a, ramp))


def ramp_distance(v_mps: Any, a: float, ramp_s: float) -> Any:
    """Distance (m) from brake onset (after the dead time) to standstill at speed v (m/s) for a
    linear deceleration ramp 0 → ``a`` (m/s²) over ``ramp_s`` (s) then full deceleration; the
    integral of v(t) = v − a·t²/(2T) on the ramp and v₁ − a·t after it (:func:`braking_distance`).
    Numbers are not validated (the callers have)."""
    v = np.asarray(v_mps, dtype=np.float64)
    if ramp_s <= 0.0:
        return _out(v * v / (2.0 * a))
    full = v * v / (2.0 * a) + v * ramp_s / 2.0 - a * ramp_s * ramp_s / 24.0
    in_ramp = (2.0 / 3.0) * v * np.sqrt(np.maximum(2.0 * v * ramp_s / a, 0.0))
    return _out(np.where(v >= a * ramp_s / 2.0, full, in_ramp))


def braking_terms(v_mps: float, a_brake_mps2: float, latency_s: float, ramp_s: float) -> dict:
    """The parts of D_b(v) (m) at one speed: ``latency_distance_m`` = v·τ, ``ramp_distance_m``
    (travelled during the ramp), ``full_decel_distance_m`` (after it), ``braking_distance_m``
    (their sum), and ``stops_during_ramp``."""
    v, a, tau, ramp = float(v_mps), float(a_brake_mps2), float(latency_s), float(ramp_s)
    if ramp > 0.0 and v < a * ramp / 2.0:
        t_stop = math.sqrt(2.0 * v * ramp / a)
        ramp_d, full_d, during = v * t_stop - a * t_stop**3 / (6.0 * ramp), 0.0, True
    else:
        ramp_d = v * ramp - a * ramp * ramp / 6.0
        v1 = v - a * ramp / 2.0
        full_d, during = v1 * v1 / (2.0 * a), False
    return {"latency_distance_m": v * tau, "ramp_distance_m": ramp_d, "full_decel_distance_m": full_d,
            "braking_distance_m": v * tau + ramp_d + full_d, "stops_during_ramp": during}


def max_speed_within(distance_m: float, a_brake_mps2: float, latency_s: float, ramp_s: float = 0.0) -> float:
    """The largest v (m/s) with D_b(v) ≤ ``distance_m`` (m) for this brake profile (the inverse
    of :func:`braking_distance`, which increases with v): closed form on the full-deceleration
    branch, bisection when the stop falls inside the ramp. 0 for a distance ≤ 0."""
    d = check_number("distance_m", distance_m, lo=-math.inf)
    a = check_number("a_brake_mps2", a_brake_mps2, lo_open=True)
    tau = check_number("latency_s", latency_s)
    ramp = check_number("ramp_s", ramp_s)
    if d <= 0.0:
        return 0.0
    # v²/(2a) + v·(τ + T/2) − a·T²/24 = d
    tau_eff = tau + ramp / 2.0
    v = a * (-tau_eff + math.sqrt(tau_eff * tau_eff + 2.0 * (d + a * ramp * ramp / 24.0) / a))
    if ramp == 0.0 or v >= a * ramp / 2.0:
        return v
    lo, hi = 0.0, a * ramp / 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if float(mid * tau + ramp_distance(mid, a, ramp)) <= d:
            lo = mid
        else:
            hi = mid
    return lo


def adjust_distance(d_m: Any, scale: float = PS_ADJUST_SCALE, offset_m: float = PS_ADJUST_OFFSET_M) -> Any:
    """adjust(d) = scale·d − offset (Perception Simplex margin: 0.95·d − 0.1 m), m.

    The measured distance is shrunk by 5 % and 0.1 m to absorb range and localisation error.
    """
    d = _check_array("d_m", d_m)
    s = check_number("scale", scale, lo_open=True)
    o = check_number("offset_m", offset_m)
    return _out(s * d - o)


def inverse_adjust_distance(y_m: Any, scale: float = PS_ADJUST_SCALE, offset_m: float = PS_ADJUST_OFFSET_M) -> Any:
    """The measured distance d with adjust(d) = y: (y + offset)/scale, m."""
    y = np.asarray(y_m, dtype=np.float64)
    if not np.all(np.isfinite(y)):
        raise ValueError(f"y_m must be finite, got {y_m!r}")
    s = check_number("scale", scale, lo_open=True)
    o = check_number("offset_m", offset_m)
    return _out((y + o) / s)


def is_critical(
    distance_m: Any,
    v_mps: Any,
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2,
    latency_s: float = PS_CONTROL_LATENCY_S,
    front_overhang_m: float = 0.0,
    lookahead_m: Any = 0.0,
    *,
    scale: float = PS_ADJUST_SCALE,
    offset_m: float = PS_ADJUST_OFFSET_M,
    ramp_s: float = 0.0,
) -> Any:
    """An obstacle at horizontal distance ``distance_m`` (sensor → closest point, m) is critical
    when adjust(d) − front_overhang ≤ D_b(v) + lookahead (docs/design.md "Braking zone"; S2M adds the
    look-ahead band ``lookahead_m``, m; D_b for the brake ramp ``ramp_s``, s: :func:`braking_distance`).
    Broadcasts over arrays; returns bool or a bool array.
    """
    d = _check_array("distance_m", distance_m)
    oh = check_number("front_overhang_m", front_overhang_m)
    la = _check_array("lookahead_m", lookahead_m)
    gap = adjust_distance(d, scale, offset_m) - oh
    need = np.asarray(braking_distance(v_mps, a_brake_mps2, latency_s, ramp_s)) + la
    out = np.asarray(gap) <= need
    return bool(out) if out.ndim == 0 else out


def critical_bands(
    distances_m: Sequence[float], v: float, a: float, tau: float, oh: float, lookahead_m: float, s: float, o: float,
    ramp_s: float = 0.0,
) -> list[tuple[bool, bool]]:
    """(critical, in band) of each distance (m): :func:`is_critical` without and with the
    look-ahead ``lookahead_m`` (m), the safety layer's one criticality test (docs/design.md "Braking
    zone"). Every number is checked as is_critical checks it (ValueError naming it); the
    operations are is_critical's in its order, so the same booleans."""
    for k, d in enumerate(distances_m):
        check_number(f"distance_m[{k}]", d)
    oh = check_number("front_overhang_m", oh)
    lookahead_m = check_number("lookahead_m", lookahead_m)
    v = check_number("v_mps", v)
    a = check_number("a_brake_mps2", a, lo_open=True)
    tau = check_number("latency_s", tau)
    s = check_number("scale", s, lo_open=True)
    o = check_number("offset_m", o)
    ramp_s = check_number("ramp_s", ramp_s)
    db = _db(v, a, tau, ramp_s)
    need, need_band = db + 0.0, db + lookahead_m
    out = []
    for d in distances_m:
        gap = s * d - o - oh
        out.append((gap <= need, gap <= need_band))
    return out


def stopping_horizon_m(
    v_mps: float,
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2,
    latency_s: float = PS_CONTROL_LATENCY_S,
    front_overhang_m: float = 0.0,
    lookahead_m: float = 0.0,
    *,
    scale: float = PS_ADJUST_SCALE,
    offset_m: float = PS_ADJUST_OFFSET_M,
    ramp_s: float = 0.0,
) -> float:
    """Arc length (m) of the plan path that must be free for Ver: the reference point travels H
    with H + overhang = adjust⁻¹(D_b(v) + lookahead + overhang) (D_b with the brake ramp
    ``ramp_s``, s: :func:`braking_distance`).

    Why the inverse adjust: then a straight path is rejected exactly when an obstacle on it is
    critical by the Perception Simplex rule (adjust(d) − overhang ≤ D_b + lookahead), so Ver is
    never less conservative than PS along the path.
    """
    oh = check_number("front_overhang_m", front_overhang_m)
    la = check_number("lookahead_m", lookahead_m)
    v = check_number("v_mps", v_mps)
    # the checks (and their order) of braking_distance, then of inverse_adjust_distance
    y = stopping_reach(v, check_number("a_brake_mps2", a_brake_mps2, lo_open=True),
                       check_number("latency_s", latency_s), oh, la, check_number("ramp_s", ramp_s))
    return stopping_horizon_from_reach(y, oh, check_number("scale", scale, lo_open=True), check_number("offset_m", offset_m))


def _db(v: float, a: float, tau: float, ramp: float) -> float:
    """D_b(v) on validated floats (braking_distance's operations in its order: the same float)."""
    if ramp == 0.0:
        return v * tau + v * v / (2.0 * a)
    if v >= a * ramp / 2.0:
        return v * tau + (v * v / (2.0 * a) + v * ramp / 2.0 - a * ramp * ramp / 24.0)
    return v * tau + (2.0 / 3.0) * v * math.sqrt(2.0 * v * ramp / a)


def stopping_reach(v: float, a: float, tau: float, oh: float, la: float, ramp: float = 0.0) -> float:
    """D_b(v) + lookahead + overhang, m, on validated floats (v, a, τ, overhang, look-ahead,
    brake ramp as braking_distance validates them; the same float as braking_distance);
    non-finite → inverse_adjust_distance's error. Ver's stopping horizon (:func:`stopping_horizon_m`)."""
    y = _db(v, a, tau, ramp) + la + oh
    if not math.isfinite(y):
        raise ValueError(f"y_m must be finite, got {y!r}")
    return y


def stopping_horizon_from_reach(y: float, oh: float, s: float, o: float) -> float:
    """:func:`stopping_horizon_m` from y = :func:`stopping_reach`: adjust⁻¹(y) − overhang, m."""
    return max(0.0, (y + o) / s - oh)


def speed_cap(
    spec: Any,
    h_min_m: float,
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2,
    latency_s: float = PS_CONTROL_LATENCY_S,
    *,
    front_overhang_m: float = 0.0,
    scale: float = PS_ADJUST_SCALE,
    offset_m: float = PS_ADJUST_OFFSET_M,
    include_period: bool = False,
    ramp_s: float = 0.0,
    latency_terms: dict | None = None,
    **kwargs: Any,
) -> Any:
    """v_max_safe of the sensor for obstacles of height ≥ ``h_min_m`` (m): a ``SafeSpeed`` with
    every term (docs/design.md "v_max_safe"; :func:`synsimplex.lidar.detectability.v_max_safe`): the
    largest v with D_b(v) ≤ adjust(d_det) − overhang for the brake profile (:func:`braking_distance`
    with ``ramp_s``, s; :func:`max_speed_within`).

    ``latency_s`` is the *total* latency τ (LiDAR period included), s, so that the safety layer's
    τ and the cap's τ are the same number — or, with ``include_period=True``, the processing +
    actuation part only and the spec's period is added. ``latency_terms`` (name → s, summing to τ)
    are added to the terms as ``latency_terms``; the terms also hold ``brake_ramp_s`` and the parts
    of D_b(v_max) (:func:`braking_terms`). ``kwargs`` (ground angle/method, width, min points, β)
    go to ``v_max_safe`` and must match the detector's configuration.
    """
    from synsimplex.lidar.detectability import SafeSpeed, v_max_safe

    check_number("h_min_m", h_min_m, lo_open=True)
    a = check_number("a_brake_mps2", a_brake_mps2, lo_open=True)
    ramp = check_number("ramp_s", ramp_s)
    base = v_max_safe(
        spec,
        h_min_m,
        a,
        check_number("latency_s", latency_s),
        (scale, offset_m),
        front_overhang_m=check_number("front_overhang_m", front_overhang_m),
        include_period=bool(include_period),
        **kwargs,
    )
    terms = dict(base.terms)
    tau = float(terms["tau_s"])
    v = max_speed_within(float(terms["available_m"]), a, tau, ramp) if ramp > 0.0 else base.v_max_mps
    terms.update(braking_terms(v, a, tau, ramp))
    terms["brake_ramp_s"] = ramp
    terms["v_max_kmh"] = v * 3.6
    if latency_terms is not None:
        parts = {k: float(x) for k, x in latency_terms.items()}
        terms["latency_terms"] = parts
        if not include_period:  # the LiDAR-period term is the frame age of the chain
            terms["lidar_period_s"] = parts.get("frame_age_s", 0.0)
            terms["latency_s"] = tau - terms["lidar_period_s"]
    return SafeSpeed(v_max_mps=v, terms=terms)


# --- Ver(x, plan) -----------------------------------------------------------------------------


class PlanCheck(NamedTuple):
    """Ver(x, plan) result: ``ok`` and a one-line ``reason``; unpacks as ``(ok, reason)``."""

    ok: bool
    reason: str


def as_keep_out_polygon(obj: Any, index: int) -> Polygon:
    if isinstance(obj, shapely.Geometry):
        geom = obj
    else:
        pts = np.asarray(obj, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 3:
            raise ValueError(f"keep_out_polygons[{index}] must be a polygon or an (N>=3, 2) vertex list, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError(f"keep_out_polygons[{index}] has non-finite vertices: {obj!r}")
        geom = Polygon(pts)
    if geom.is_empty:
        raise ValueError(f"keep_out_polygons[{index}] is empty")
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    return geom


def _path_array(plan: Plan) -> np.ndarray:
    pts = np.asarray(plan.path, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
        raise ValueError(f"Plan.path must be an (N>=1, 2) polyline, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"Plan.path has non-finite points: {plan.path!r}")
    return pts


def ego_poses_along_path(
    path_xy: np.ndarray, horizon_m: float, step_m: float
) -> np.ndarray:
    """Poses (x, y, heading) of the reference point along a path (ego frame, m / rad) covering
    arc length [0, horizon_m], starting with the current pose (0, 0, 0).

    The path is extended straight along its last segment (along +x for a single point) when it is
    shorter than the horizon. Each segment is sampled at ≤ ``step_m`` with its own heading, so a
    vertex appears once with each adjacent heading (the hull of the two covers the turn).
    """
    pts = np.ascontiguousarray(path_xy, dtype=np.float64)
    return _poses_kernel(pts, float(horizon_m), float(step_m))


@kernel
def _poses_kernel(pts, horizon, step):
    """:func:`ego_poses_along_path` (one pass: Ver runs it every tick for every check)."""
    n = pts.shape[0]
    kept = np.empty((n + 1, 2))  # the path without zero-length segments, plus the extension
    seg = np.empty((n + 1, 2))
    seg_len = np.empty(n + 1)
    kept[0, 0] = pts[0, 0]
    kept[0, 1] = pts[0, 1]
    m = 1
    total = 0.0
    for i in range(1, n):
        dx = pts[i, 0] - pts[i - 1, 0]
        dy = pts[i, 1] - pts[i - 1, 1]
        length = math.hypot(dx, dy)
        if length > 1e-9:
            kept[m, 0] = pts[i, 0]
            kept[m, 1] = pts[i, 1]
            seg[m - 1, 0] = dx
            seg[m - 1, 1] = dy
            seg_len[m - 1] = length
            total += length
            m += 1
    if total < horizon:  # extend straight along the last segment (+x for a single point)
        if m > 1:
            ux = seg[m - 2, 0] / seg_len[m - 2]
            uy = seg[m - 2, 1] / seg_len[m - 2]
        else:
            ux, uy = 1.0, 0.0
        extra = horizon - total + step
        kept[m, 0] = kept[m - 1, 0] + ux * extra
        kept[m, 1] = kept[m - 1, 1] + uy * extra
        seg[m - 1, 0] = kept[m, 0] - kept[m - 1, 0]
        seg[m - 1, 1] = kept[m, 1] - kept[m - 1, 1]
        seg_len[m - 1] = math.hypot(seg[m - 1, 0], seg[m - 1, 1])
        m += 1
    n_seg = m - 1
    # segments that start within the horizon, each sampled at n + 1 points (both ends)
    subs = np.empty(n_seg, dtype=np.int64)
    rows = 1
    s0 = 0.0
    n_use = 0
    for j in range(n_seg):
        if not s0 < horizon + 1e-12:
            break
        length = min(seg_len[j], horizon - s0)
        subs[j] = max(1, int(math.ceil(length / step)))
        rows += subs[j] + 1
        s0 += seg_len[j]
        n_use += 1
    out = np.empty((rows, 3))
    out[0, 0] = 0.0
    out[0, 1] = 0.0
    out[0, 2] = 0.0
    row = 1
    s0 = 0.0
    for j in range(n_use):
        length = min(seg_len[j], horizon - s0)
        ux = seg[j, 0] / seg_len[j]
        uy = seg[j, 1] / seg_len[j]
        heading = math.atan2(uy, ux)
        dt = length / subs[j]
        for k in range(subs[j] + 1):
            t = k * dt
            out[row, 0] = kept[j, 0] + t * ux
            out[row, 1] = kept[j, 1] + t * uy
            out[row, 2] = heading
            row += 1
        s0 += seg_len[j]
    return out


def ego_rectangles(poses: np.ndarray, length_m: float, width_m: float, front_overhang_m: float) -> np.ndarray:
    """Corner coordinates (M, 4, 2) of the ego body at each pose (x, y, heading) (ego frame, m)."""
    return _rectangles_kernel(np.ascontiguousarray(poses, dtype=np.float64), float(length_m), float(width_m),
                              float(front_overhang_m))


@kernel
def _rectangles_kernel(poses, length, width, overhang):
    local = np.array([[overhang, 0.5 * width], [overhang - length, 0.5 * width],
                      [overhang - length, -0.5 * width], [overhang, -0.5 * width]])
    out = np.empty((poses.shape[0], 4, 2))
    for i in range(poses.shape[0]):
        c = math.cos(poses[i, 2])
        s = math.sin(poses[i, 2])
        for k in range(4):
            out[i, k, 0] = poses[i, 0] + (c * local[k, 0] - s * local[k, 1])
            out[i, k, 1] = poses[i, 1] + (s * local[k, 0] + c * local[k, 1])
    return out


def _swept_pairs(poses: np.ndarray, length_m: float, width_m: float, front_overhang_m: float) -> np.ndarray:
    """Corner sets (M-1, 8, 2) of the ego rectangles at each pair of consecutive poses ((1, 4, 2)
    for a single pose): the points whose hulls are :func:`swept_footprint_parts`."""
    corners = ego_rectangles(poses, length_m, width_m, front_overhang_m)
    if len(corners) == 1:
        return corners
    return np.concatenate([corners[:-1], corners[1:]], axis=1)  # (M-1, 8, 2)


def swept_footprint_parts(poses: np.ndarray, length_m: float, width_m: float, front_overhang_m: float) -> np.ndarray:
    """Swept footprint as an array of convex polygons: the hull of the ego rectangles at each
    pair of consecutive poses (exact for straight motion; the sampling step bounds the error on
    turns). Returns a numpy array of shapely Polygons (one per pair; one if a single pose)."""
    # (a linestring through the corners is only a cheap container of the points for the hull)
    return shapely.convex_hull(shapely.linestrings(_swept_pairs(poses, length_m, width_m, front_overhang_m)))


#: slack (m) of Ver's pre-filters: a part whose projection (on x, y or the part's own axes) is
#: farther than tolerance + this from a keep-out's cannot be within the tolerance (the rounding of
#: the projected gaps is ~1e-13 m)
_BBOX_SLACK_M = 1e-6

#: Ver asks GEOS about the candidate (part, keep-out) pairs in row-major chunks of this many, then
#: growing ×4, and stops once every keep-out has a hit (most candidates are hits)
_FIRST_CHUNK = 8


def swept_first_hits(pairs: np.ndarray, polygons: np.ndarray, tol: float) -> np.ndarray:
    """first[k] = the smallest i with dwithin(hull(pairs[i]), polygons[k], tol), or -1 if none.

    GEOS is asked only about candidate pairs: those whose bounding boxes come within tol + slack
    and that are not separated by more than that along an edge direction of the part's
    rectangles (a projection gap is a lower bound of the distance, so every other pair is farther
    than tol apart). Candidates go in row-major order, in chunks, and stop once each keep-out has
    its first hit, so the first hits are those of the full matrix."""
    pairs = np.ascontiguousarray(pairs, dtype=np.float64)
    limit = tol + _BBOX_SLACK_M
    near = _near_boxes(pairs, shapely.bounds(polygons), limit)
    first = np.full(near.shape[1], -1, dtype=np.int64)
    rows, cols = np.nonzero(near)  # row-major
    if not rows.size:
        return first
    coords, owner = shapely.get_coordinates(polygons, return_index=True)
    # the axis test needs finite points (NaN leaves every candidate to GEOS)
    use_axes = bool(np.isfinite(coords).all() and np.isfinite(pairs).all())
    starts = np.searchsorted(owner, np.arange(len(polygons) + 1))
    start, size, n = 0, _FIRST_CHUNK, len(rows)
    while start < n:
        r, c = rows[start:start + size], cols[start:start + size]
        start, size = start + size, 4 * size
        keep = first[c] < 0  # keep-outs without a hit so far
        if use_axes:
            keep &= ~_separated_on_part_axes(pairs, r, c, coords, starts, limit)
        r, c = r[keep], c[keep]
        if not r.size:
            continue
        new_part = np.empty(len(r), dtype=bool)
        new_part[0] = True
        np.not_equal(r[1:], r[:-1], out=new_part[1:])
        parts = shapely.convex_hull(shapely.linestrings(pairs[r[new_part]]))
        hit = shapely.dwithin(parts[np.cumsum(new_part) - 1], polygons[c], tol)
        for j in np.flatnonzero(hit).tolist():
            if first[c[j]] < 0:
                first[c[j]] = r[j]
        if (first >= 0).all():
            break
    return first


@kernel
def _separated_on_part_axes(pairs, rows, cols, coords, starts, limit):
    """sep[j]: part pairs[rows[j]] (its rectangles' corners, 4 per rectangle) and the keep-out
    vertices coords[starts[k]:starts[k + 1]] (k = cols[j]) are more than ``limit`` apart along
    an edge direction of one of the part's rectangles (finite points only)."""
    out = np.zeros(rows.shape[0], dtype=np.bool_)
    n_rect = pairs.shape[1] // 4
    for j in range(rows.shape[0]):
        pts = pairs[rows[j]]
        q0, q1 = starts[cols[j]], starts[cols[j] + 1]
        if q1 == q0:
            continue
        for rect in range(n_rect):
            for a in range(2):  # edges (0, 1) and (1, 2) of the rectangle: both of its axes
                ex = pts[4 * rect + a + 1, 0] - pts[4 * rect + a, 0]
                ey = pts[4 * rect + a + 1, 1] - pts[4 * rect + a, 1]
                norm = math.hypot(ex, ey)
                if not norm > 0.0:
                    continue
                ux, uy = ex / norm, ey / norm
                p_lo = p_hi = pts[0, 0] * ux + pts[0, 1] * uy
                for m in range(1, pts.shape[0]):
                    t = pts[m, 0] * ux + pts[m, 1] * uy
                    p_lo = min(p_lo, t)
                    p_hi = max(p_hi, t)
                q_lo = q_hi = coords[q0, 0] * ux + coords[q0, 1] * uy
                for m in range(q0 + 1, q1):
                    t = coords[m, 0] * ux + coords[m, 1] * uy
                    q_lo = min(q_lo, t)
                    q_hi = max(q_hi, t)
                if q_lo - p_hi > limit or p_lo - q_hi > limit:
                    out[j] = True
                    break
            if out[j]:
                break
    return out


@kernel
def _near_boxes(pairs, boxes, limit):
    """near[i, k]: the box of the points pairs[i] (P, N, 2) and boxes[k] (xmin, ymin, xmax, ymax)
    are not farther apart than ``limit`` along x or y (the gap of two boxes is a lower bound of the
    distance of anything inside them). NaN anywhere keeps the pair (left to GEOS)."""
    n_p, n_k = pairs.shape[0], boxes.shape[0]
    near = np.empty((n_p, n_k), dtype=np.bool_)
    for i in range(n_p):
        lo_x = hi_x = pairs[i, 0, 0]
        lo_y = hi_y = pairs[i, 0, 1]
        for j in range(1, pairs.shape[1]):
            x = pairs[i, j, 0]
            y = pairs[i, j, 1]
            # NaN sticks (as in numpy's min/max): a NaN is never replaced, and always taken
            if x < lo_x or x != x:
                lo_x = x
            if x > hi_x or x != x:
                hi_x = x
            if y < lo_y or y != y:
                lo_y = y
            if y > hi_y or y != y:
                hi_y = y
        for k in range(n_k):
            gaps = (lo_x - boxes[k, 2], boxes[k, 0] - hi_x, lo_y - boxes[k, 3], boxes[k, 1] - hi_y)
            far = False
            nan = False
            for g in gaps:
                if g != g:
                    nan = True
                elif g > limit:
                    far = True
            near[i, k] = nan or not far
    return near


def verify_plan(
    plan: Plan,
    ego: EgoState,
    keep_out_polygons: Sequence[Any],
    speed_cap_mps: float,
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2,
    latency_s: float = PS_CONTROL_LATENCY_S,
    *,
    lookahead_m: float = 0.0,
    contact_tolerance_m: float = PS_CONTACT_TOLERANCE_M,
    scale: float = PS_ADJUST_SCALE,
    offset_m: float = PS_ADJUST_OFFSET_M,
    step_m: float = 0.5,
    path_start_tolerance_m: float = PATH_START_TOLERANCE_M,
    speed_tolerance_mps: float = SPEED_TOLERANCE_MPS,
    ramp_s: float = 0.0,
) -> PlanCheck:
    """Ver(x, plan) for the AV (paper §Method, Assumption 1 "Sound Verification"; docs/design.md "S2M").

    The plan passes when (1) its target speed ≤ ``speed_cap_mps`` (m/s) and (2) the ego's swept
    footprint (rectangle ``ego.length_m`` × ``ego.width_m``, front bumper ``ego.front_overhang_m``
    ahead of the reference point, oriented along the path) over the stopping horizon keeps more
    than ``contact_tolerance_m`` (m) away from every keep-out polygon (ego frame, m).

    The stopping horizon is :func:`stopping_horizon_m` at v = max(ego speed, plan target speed),
    i.e. the arc length in which the ego could still have to stop (brake ramp ``ramp_s``, s),
    plus ``lookahead_m`` (m).
    The path must start at the ego (its first point within ``path_start_tolerance_m`` of the
    origin, which then replaces it); a path that does not is rejected (not verifiable).
    The ego is assumed to track the plan between two ticks; the check is repeated every tick
    from the ego's actual pose.
    """
    if not isinstance(plan, Plan):
        raise TypeError(f"verify_plan: plan must be a Plan, got {type(plan).__name__}")
    cap = check_number("speed_cap_mps", speed_cap_mps, allow_inf=True)
    tol = check_number("contact_tolerance_m", contact_tolerance_m)
    step = check_number("step_m", step_m, lo_open=True)
    pts = plan_path(plan, cap, path_start_tolerance_m, speed_tolerance_mps)
    if isinstance(pts, PlanCheck):
        return pts
    target = plan.target_speed_mps
    polygons = [as_keep_out_polygon(p, i) for i, p in enumerate(keep_out_polygons)]
    v = max(check_number("ego.speed_mps", ego.speed_mps), float(target))
    horizon = stopping_horizon_m(
        v, a_brake_mps2, latency_s, ego.front_overhang_m, lookahead_m, scale=scale, offset_m=offset_m, ramp_s=ramp_s
    )
    if not polygons:
        return PlanCheck(True, f"no keep-out region; speed {target:.2f} <= cap {cap:.2f} m/s")
    poses, pairs = plan_sweep(pts, horizon, step, ego.length_m, ego.width_m, ego.front_overhang_m)
    return _swept_check(poses, pairs, np.asarray(polygons, dtype=object), tol, horizon, v)


def plan_path(plan: Plan, cap: float, path_start_tolerance_m: float, speed_tolerance_mps: float) -> np.ndarray | PlanCheck:
    """Ver's checks of the plan itself (target speed, path): the failing PlanCheck, or the path
    (N, 2) with its first point moved onto the ego (a copy)."""
    target = plan.target_speed_mps
    if isinstance(target, bool) or not isinstance(target, (int, float)) or not math.isfinite(target) or target < 0:
        return PlanCheck(False, f"plan target_speed_mps must be finite and >= 0, got {target!r}")
    if target > cap + speed_tolerance_mps:
        return PlanCheck(False, f"plan target speed {target:.2f} m/s exceeds the speed cap {cap:.2f} m/s")
    try:
        pts = _path_array(plan)
    except ValueError as exc:
        return PlanCheck(False, str(exc))
    start_gap = float(np.hypot(*pts[0]))
    if start_gap > path_start_tolerance_m:
        return PlanCheck(
            False, f"plan path starts {start_gap:.2f} m from the ego (> {path_start_tolerance_m} m): not verifiable"
        )
    pts = pts.copy()
    pts[0] = 0.0
    return pts


def plan_sweep(
    pts: np.ndarray, horizon_m: float, step_m: float, length_m: float, width_m: float, front_overhang_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Poses along the path over the horizon and the corner sets of their consecutive pairs."""
    poses = ego_poses_along_path(pts, horizon_m, step_m)
    return poses, _swept_pairs(poses, length_m, width_m, front_overhang_m)


def _swept_check(
    poses: np.ndarray, pairs: np.ndarray, polygons: np.ndarray, tol: float, horizon_m: float, v: float
) -> PlanCheck:
    """Ver's verdict on the swept footprint against the (non-empty) keep-out array."""
    first = swept_first_hits(pairs, polygons, tol)
    if (first >= 0).any():
        # the first hit in row-major order: the earliest part, then the lowest keep-out index
        i = int(first[first >= 0].min())
        k = int(np.flatnonzero(first == i)[0])
        x, y = poses[min(i + 1, len(poses) - 1), :2]
        return PlanCheck(
            False,
            f"swept footprint within {tol} m of keep-out #{k} near ({x:.1f}, {y:.1f}) m "
            f"(stopping horizon {horizon_m:.1f} m at {v:.1f} m/s)",
        )
    return PlanCheck(True, f"path clear over the stopping horizon {horizon_m:.1f} m at {v:.1f} m/s; speed <= cap")


def verify_plan_validated(
    plan: Any,
    v_ego: float,
    length_m: float,
    width_m: float,
    oh: float,
    polygons: np.ndarray,
    cap: float,
    a: float,
    tau: float,
    la: float,
    tol: float,
    step: float,
    s: float,
    o: float,
    ramp: float = 0.0,
) -> PlanCheck:
    """:func:`verify_plan` for a caller that has validated every number (floats: cap ≥ 0 or inf,
    v_ego, oh, la, tol, offset ≥ 0 finite; a, step, scale > 0 finite) and converted the keep-outs
    with :func:`as_keep_out_polygon` (object array): the same verdict and reason, without re-validating
    the same configuration numbers at every call (the safety layer runs Ver every tick)."""
    if not isinstance(plan, Plan):
        raise TypeError(f"verify_plan: plan must be a Plan, got {type(plan).__name__}")
    pts = plan_path(plan, cap, PATH_START_TOLERANCE_M, SPEED_TOLERANCE_MPS)
    if isinstance(pts, PlanCheck):
        return pts
    target = plan.target_speed_mps
    v = max(v_ego, float(target))
    horizon = stopping_horizon_from_reach(stopping_reach(v, a, tau, oh, la, ramp), oh, s, o)
    if not len(polygons):
        return PlanCheck(True, f"no keep-out region; speed {target:.2f} <= cap {cap:.2f} m/s")
    poses, pairs = plan_sweep(pts, horizon, step, length_m, width_m, oh)
    return _swept_check(poses, pairs, polygons, tol, horizon, v)


def distance_to_polygon(polygon: Any) -> float:
    """Horizontal distance (m) from the ego-frame origin (the sensor) to a polygon; 0 if inside."""
    return float(Point(0.0, 0.0).distance(polygon))


# private names kept for existing callers and tests (the public functions above are the API)
_check_number = check_number
_critical_bands = critical_bands
_stopping_reach = stopping_reach
_stopping_horizon = stopping_horizon_from_reach
_as_polygon = as_keep_out_polygon
_plan_path = plan_path
_plan_sweep = plan_sweep
_swept_first_hits = swept_first_hits
_verify_plan_validated = verify_plan_validated
