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

from synsimplex.mission.types import EgoState, Plan
from synsimplex.safety.braking import (
    PATH_START_TOLERANCE_M, PS_ADJUST_OFFSET_M, PS_ADJUST_SCALE, PS_BRAKE_DECEL_MPS2, PS_CONTACT_TOLERANCE_M,
    PS_CONTROL_LATENCY_S, SPEED_TOLERANCE_MPS, check_number, stopping_horizon_from_reach, stopping_horizon_m,
    stopping_reach,
)
from synsimplex.safety.footprint import _swept_pairs, ego_poses_along_path, swept_first_hits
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
    the cached array of an immutable path, :func:`_is_immutable_polyline`)."""
    path = plan.path
    last = _LAST_PATH[0]
    if last is not None and last[0] is path:
        return last[1]
    pts = _checked_path_array(plan)
    if _is_immutable_polyline(path):
        pts.setflags(write=False)
        _LAST_PATH[0] = (path, pts)  # (the path is held so that its identity stays unique)
    return pts


#: the last immutable plan path :func:`_path_array` converted, and its array: the ML planner
#: hands the same path object tick after tick (44 points in Exp 2), and converting a tuple of
#: tuples costs more than Ver's pre-filtered search. Errors are never stored.
_LAST_PATH: list[tuple[Any, np.ndarray] | None] = [None]


def _is_immutable_polyline(path: Any) -> bool:
    """A tuple of (x, y) tuples of plain numbers: its value cannot change while it is held."""
    return type(path) is tuple and all(
        type(p) is tuple and len(p) == 2 and type(p[0]) in (float, int) and type(p[1]) in (float, int) for p in path)


def _checked_path_array(plan: Plan) -> np.ndarray:
    pts = np.asarray(plan.path, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 1:
        raise ValueError(f"Plan.path must be an (N>=1, 2) polyline, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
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
    poses, pairs = plan_sweep(pts, horizon, step, ego.length_m, ego.width_m, ego.front_overhang_m)
    return _swept_check(poses, pairs, np.asarray(polygons, dtype=object), tol, horizon, v)


def plan_path(plan: Plan, cap: float, path_start_tolerance_m: float, speed_tolerance_mps: float) -> np.ndarray | PlanCheck:
    """Ver's checks of the plan itself (target speed, path): the failing PlanCheck, or the path
    (N, 2) with its first point moved onto the ego (a copy)."""
    target = plan.target_speed_mps
    if not is_finite_real(target) or target < 0:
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
    g: float = 0.0,
) -> PlanCheck:
    """:func:`verify_plan` for a caller that has validated every number (floats: cap ≥ 0 or inf,
    v_ego, oh, la, tol, offset ≥ 0 finite; a, step, scale > 0 finite; the downhill pull 0 ≤ g < a) and converted the keep-outs
    with :func:`as_keep_out_polygon` (object array): the same verdict and reason, without re-validating
    the same configuration numbers at every call (the safety layer runs Ver every tick)."""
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
    poses, pairs = plan_sweep(pts, horizon, step, length_m, width_m, oh)
    return _swept_check(poses, pairs, polygons, tol, horizon, v)


def distance_to_polygon(polygon: Any) -> float:
    """Horizontal distance (m) from the ego-frame origin (the sensor) to a polygon; 0 if inside."""
    return float(Point(0.0, 0.0).distance(polygon))
