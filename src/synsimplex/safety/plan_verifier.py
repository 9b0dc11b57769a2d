"""Ver(x, plan) for the AV: the plan's speed against the cap and its swept footprint over the
stopping horizon against the keep-out polygons.

Paper §Method, Assumption 1 "Sound Verification" and §Application to AVs ("Safety Layer to ML
Layer Communication"); docs/design.md "S2M"; docs/safety.md "Ver(x, plan)".
Ego frame (docs/interfaces.md): origin on the ground under the LiDAR, x forward, y left, m.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from synsimplex.safety.interface import EgoState, Plan
from synsimplex.safety.braking import (
    PATH_START_TOLERANCE_M, PS_ADJUST_OFFSET_M, PS_ADJUST_SCALE, PS_BRAKE_DECEL_MPS2, PS_CONTACT_TOLERANCE_M,
    PS_CONTROL_LATENCY_S, SPEED_TOLERANCE_MPS, check_number, stopping_horizon_from_reach, stopping_horizon_m,
    stopping_reach,
)
from synsimplex.safety.footprint import KeepOutArrays, swept_first_hits
from synsimplex.safety.sweep_kernels import fallback_corners, sweep_pairs
from synsimplex.validation import is_finite_real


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
    """Plan.path as a validated (N, 2) float array (the caller must not write to it: it may be
    the cached array of an immutable path, :func:`_is_immutable_polyline`).

    A tuple path's array is kept from its first conversion and proven immutable only when the same
    path object comes back (issue 19, dec10: the recomputed plan's path is new at every tick and
    mostly checked once): a tuple's items cannot be replaced, so a path that is an immutable
    polyline when it comes back was that same value when it was converted, and the kept array is
    its own; one that is not (a tuple of lists, say, whose values may have changed) is dropped
    and converted again."""
    path = plan.path
    for k, entry in enumerate(_LAST_PATHS):
        if entry[0] is path:
            if entry[3] or _is_immutable_polyline(path):
                entry[3] = True
                return entry[1]
            del _LAST_PATHS[k]  # (not immutable: its values may have changed since)
            return _checked_path_array(plan)
    pts = _checked_path_array(plan)
    if type(path) is tuple:
        pts.setflags(write=False)
        # (the path is held so that its identity stays unique; the oldest of the few goes)
        _LAST_PATHS[:] = [[path, pts, None, False]] + _LAST_PATHS[:_PATHS_KEPT - 1]
    return pts


#: the last few tuple plan paths :func:`_path_array` converted, and their arrays, newest first: the
#: ML planner hands the same path object tick after tick (44 points in Exp 2), and under S2M the
#: recomputed plan's path alternates with it; converting a tuple of tuples costs more than Ver's
#: pre-filtered search. Errors are never stored.
_PATHS_KEPT = 4
#: [path, its array, the array started at the ego (or None), proven an immutable polyline]
_LAST_PATHS: list[list[Any]] = []


def _is_immutable_polyline(path: Any) -> bool:
    """A tuple of (x, y) tuples of plain numbers: its value cannot change while it is held."""
    return type(path) is tuple and all(
        type(p) is tuple and len(p) == 2 and type(p[0]) in (float, int) and type(p[1]) in (float, int) for p in path)


def _checked_path_array(plan: Plan) -> np.ndarray:
    pts = np.asarray(plan.path, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
        raise ValueError(f"Plan.path must be an (N>=1, 2) polyline, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError(f"Plan.path has non-finite points: {plan.path!r}")
    return pts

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
    downhill_mps2: float = 0.0,
    fallback_after_s: float | None = 0.0,
) -> PlanCheck:
    """Ver(x, plan) for the AV (paper §Method, Assumption 1 "Sound Verification"; docs/design.md "S2M").

    The plan passes when (1) its target speed ≤ ``speed_cap_mps`` (m/s) and (2) the ego's swept
    footprint (rectangle ``ego.length_m`` × ``ego.width_m``, front bumper ``ego.front_overhang_m``
    ahead of the reference point, oriented along the path) over the stopping horizon keeps more
    than ``contact_tolerance_m`` (m) away from every keep-out polygon (ego frame, m).

    The stopping horizon is :func:`stopping_horizon_m` at v = max(ego speed, plan target speed),
    i.e. the arc length in which the ego could still have to stop (brake ramp ``ramp_s``, s,
    downhill pull ``downhill_mps2``, m/s²), plus ``lookahead_m`` (m).
    The path must start at the ego (its first point within ``path_start_tolerance_m`` of the
    origin, which then replaces it); a path that does not is rejected (not verifiable).
    The ego is assumed to track the plan between two ticks; the check is repeated every tick
    from the ego's actual pose.

    (3) The fallback's own path (Assumption 1 is about a_safe, not about the plan): a_safe is the
    emergency brake with the wheel straight, so the ego keeps the heading it has when the brake
    begins. Accepting the plan defers that brake to the next tick, ``fallback_after_s`` (s, the
    control period) later, so the straight stops from the plan's pose there, at every heading
    between the ego's and the path's (:func:`fallback_parts`), must keep clear too. None leaves the
    fallback out (the ``SafetyConfig.ver_checks_fallback_path`` mutation switch); on a straight
    plan the fallback lies inside the plan's own sweep, so the verdict is the plan's.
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
        v, a_brake_mps2, latency_s, ego.front_overhang_m, lookahead_m, scale=scale, offset_m=offset_m, ramp_s=ramp_s,
        downhill_mps2=downhill_mps2,
    )
    if not polygons:
        return PlanCheck(True, f"no keep-out region; speed {target:.2f} <= cap {cap:.2f} m/s")
    # (every number below passed stopping_horizon_m's checks)
    after = None if fallback_after_s is None else check_number("fallback_after_s", fallback_after_s)
    fallback = fallback_window(v, after, horizon, float(lookahead_m), float(a_brake_mps2), float(latency_s),
                               float(ego.front_overhang_m), float(ramp_s), float(downhill_mps2), float(scale),
                               float(offset_m))
    poses, pairs = plan_sweep(pts, horizon, step, ego.length_m, ego.width_m, ego.front_overhang_m, fallback)
    return _swept_check(poses, pairs, np.asarray(polygons, dtype=object), tol, horizon, v)


def plan_path(plan: Plan, cap: float, path_start_tolerance_m: float, speed_tolerance_mps: float) -> np.ndarray | PlanCheck:
    """Ver's checks of the plan itself (target speed, path): the failing PlanCheck, or the path
    (N, 2) with its first point moved onto the ego (a copy: the caller must not write to it, it may
    be shared by the checks of the same immutable path, :func:`_started_at_ego`)."""
    target = plan.target_speed_mps
    if not is_finite_real(target) or target < 0:
        return PlanCheck(False, f"plan target_speed_mps must be finite and >= 0, got {target!r}")
    if target > cap + speed_tolerance_mps:
        return PlanCheck(False, f"plan target speed {target:.2f} m/s exceeds the speed cap {cap:.2f} m/s")
    try:
        pts = _path_array(plan)
    except ValueError as exc:
        return PlanCheck(False, str(exc))
    x0, y0 = pts[0].tolist()
    # (hypot(±0, ±0) = 0: the usual path starts at the ego, and numpy's scalar hypot costs more)
    start_gap = 0.0 if x0 == 0.0 and y0 == 0.0 else float(np.hypot(x0, y0))
    if start_gap > path_start_tolerance_m:
        return PlanCheck(
            False, f"plan path starts {start_gap:.2f} m from the ego (> {path_start_tolerance_m} m): not verifiable"
        )
    return _started_at_ego(pts)


def _started_at_ego(pts: np.ndarray) -> np.ndarray:
    """``pts`` with its first point set to (0, 0): a copy, or for a kept (read-only) path array the
    copy made the first time, read-only too (:data:`_LAST_PATHS`)."""
    if not pts.flags.writeable:
        for entry in _LAST_PATHS:
            if entry[1] is pts:
                if entry[2] is None:
                    entry[2] = _started_at_ego(pts.copy())
                    entry[2].setflags(write=False)
                return entry[2]
    pts = pts.copy()
    pts[0] = 0.0
    return pts


def fallback_window(v: float, after_s: float | None, horizon_m: float, la: float, a: float, tau: float, oh: float,
                    ramp: float, g: float, scale: float, offset_m: float) -> tuple[float, float] | None:
    """:func:`plan_sweep`'s ``fallback`` for a Ver call on checked numbers (speed ``v`` m/s, the
    plan's stopping horizon ``horizon_m`` with its look-ahead ``la`` m): (arc m where the next
    tick's brake can begin, ``after_s`` s on; the brake's own stopping horizon m: D_b without the
    S2M look-ahead), or None without the fallback check (``after_s`` None)."""
    if after_s is None:
        return None
    stop = horizon_m if la == 0.0 else stopping_horizon_from_reach(
        stopping_reach(v, a, tau, oh, 0.0, ramp, g), oh, scale, offset_m)
    return (v * after_s, stop)


def plan_sweep(
    pts: np.ndarray, horizon_m: float, step_m: float, length_m: float, width_m: float, front_overhang_m: float,
    fallback: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses along the path over the horizon and the corner sets of their consecutive pairs, then
    the straight fallback stops' (:func:`fallback_parts`) for ``fallback`` = (m of arc where the
    next tick's brake can begin, the brake's own stopping horizon m: no look-ahead). One numba call
    (:func:`~synsimplex.safety.sweep_kernels.sweep_pairs`: the same floats as the numpy steps)."""
    horizon = float(horizon_m)
    from_m, stop_m = (0.0, horizon) if fallback is None else (float(fallback[0]), min(float(fallback[1]), horizon))
    return sweep_pairs(np.ascontiguousarray(pts, dtype=np.float64), horizon, float(step_m), float(length_m),
                       float(width_m), float(front_overhang_m), fallback is not None, from_m, stop_m,
                       FALLBACK_HEADING_STEP_RAD)


#: the largest heading step (rad) between two sampled straight stops of the fallback
FALLBACK_HEADING_STEP_RAD = 0.01


def fallback_parts(poses: np.ndarray, horizon_m: float, from_m: float, length_m: float, width_m: float,
                   front_overhang_m: float) -> np.ndarray:
    """Corner sets (J, 8, 2) of the straight emergency stops begun at arc length ``from_m`` (m)
    along the sampled path ``poses`` (x, y, heading; ego frame), each over the rest of the stopping
    horizon (``horizon_m`` − ``from_m``: τ already counts the tick the brake waits), one per
    heading from the ego's (0) to the path's there (Assumption 1 for a_safe = the brake with the
    wheel straight: docs/safety.md "Ver(x, plan)").

    Headings are sampled δ ≤ min(W / R, :data:`FALLBACK_HEADING_STEP_RAD`) apart (R: the farthest
    body point from where the stop begins, W: the body width), so neighbouring stops overlap
    across the heading; a stop between two samples differs from the nearer one by at most
    e = (L + W)·δ/2 + R·δ²/8 at the body's ends and corners (a rotation by ≤ δ/2), and the sampled
    bodies are grown by e on every side so that their union contains it
    (``tests/safety/test_fallback_path.py`` checks this with shapely). One heading, no growth, on
    a path that is straight there. Empty when ``from_m`` is at or beyond the horizon. One numba call
    (:func:`~synsimplex.safety.sweep_kernels.fallback_corners`: numpy's float operations in order)."""
    return fallback_corners(np.ascontiguousarray(poses, dtype=np.float64), float(horizon_m), float(from_m),
                            float(length_m), float(width_m), float(front_overhang_m), FALLBACK_HEADING_STEP_RAD)


def _swept_check(
    poses: np.ndarray, pairs: np.ndarray, polygons: np.ndarray | KeepOutArrays, tol: float, horizon_m: float, v: float
) -> PlanCheck:
    """Ver's verdict on the swept footprint against the (non-empty) keep-out array."""
    first = swept_first_hits(pairs, polygons, tol).tolist()
    hits = [f for f in first if f >= 0]
    if hits:
        # the first hit in row-major order: the earliest part, then the lowest keep-out index
        i = min(hits)
        k = first.index(i)
        if i >= max(len(poses) - 1, 1):  # one of the fallback's straight stops (plan_sweep's tail)
            return PlanCheck(False, f"the straight emergency stop from the next tick's pose comes within {tol} m of "
                                    f"keep-out #{k} (stopping horizon {horizon_m:.1f} m at {v:.1f} m/s)")
        # (as Python floats: their "{:.1f}" is numpy's, tests/safety/test_decide_oracle.py)
        x, y = poses[min(i + 1, len(poses) - 1), :2].tolist()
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
    polygons: np.ndarray | KeepOutArrays,
    cap: float,
    a: float,
    tau: float,
    la: float,
    tol: float,
    step: float,
    s: float,
    o: float,
    ramp: float = 0.0,
    g: float = 0.0,
    fallback_after_s: float | None = 0.0,
) -> PlanCheck:
    """:func:`verify_plan` for a caller that has validated every number (floats: cap ≥ 0 or inf,
    v_ego, oh, la, tol, offset ≥ 0 finite; a, step, scale > 0 finite; the downhill pull 0 ≤ g < a) and converted the keep-outs
    with :func:`as_keep_out_polygon` (object array, or its
    :class:`~synsimplex.safety.footprint.KeepOutArrays`): the same verdict and reason, without
    re-validating the same configuration numbers at every call (the safety layer runs Ver every tick)."""
    if not isinstance(plan, Plan):
        raise TypeError(f"verify_plan: plan must be a Plan, got {type(plan).__name__}")
    pts = plan_path(plan, cap, PATH_START_TOLERANCE_M, SPEED_TOLERANCE_MPS)
    if isinstance(pts, PlanCheck):
        return pts
    target = plan.target_speed_mps
    v = max(v_ego, float(target))
    horizon = stopping_horizon_from_reach(stopping_reach(v, a, tau, oh, la, ramp, g), oh, s, o)
    if not len(polygons):
        return PlanCheck(True, f"no keep-out region; speed {target:.2f} <= cap {cap:.2f} m/s")
    fallback = fallback_window(v, fallback_after_s, horizon, la, a, tau, oh, ramp, g, s, o)
    poses, pairs = plan_sweep(pts, horizon, step, length_m, width_m, oh, fallback)
    return _swept_check(poses, pairs, polygons, tol, horizon, v)


def distance_to_polygon(polygon: Any) -> float:
    """Horizontal distance (m) from the ego-frame origin (the sensor) to a polygon; 0 if inside."""
    return float(Point(0.0, 0.0).distance(polygon))
