"""Braking envelope, speed cap and the plan verifier Ver(x, plan) of the AV safety layer: the
names of :mod:`synsimplex.safety.braking` (D_b(v), adjust(d), the criticality test, the stopping
horizon, v_max_safe), :mod:`synsimplex.safety.footprint` (the swept-footprint kernels) and
:mod:`synsimplex.safety.plan_verifier` (Ver) under the one module name existing callers import.

Paper §Application to AVs ("Safety Layer", "Safety Layer to ML Layer Communication") and
docs/design.md "Safety layer" / "LiDAR safety perception — v_max_safe" / "S2M".
"""

from __future__ import annotations

from synsimplex.safety.braking import (
    PATH_START_TOLERANCE_M,
    PS_ADJUST_OFFSET_M,
    PS_ADJUST_SCALE,
    PS_BRAKE_DECEL_MPS2,
    PS_CONTACT_TOLERANCE_M,
    PS_CONTROL_LATENCY_S,
    PS_COVERAGE_LIMIT,
    SPEED_TOLERANCE_MPS,
    _check_array,
    _db,
    _out,
    adjust_distance,
    braking_distance,
    braking_terms,
    check_downhill,
    check_number,
    critical_bands,
    inverse_adjust_distance,
    is_critical,
    max_speed_within,
    ramp_distance,
    speed_cap,
    stopping_horizon_from_reach,
    stopping_horizon_m,
    stopping_reach,
)
from synsimplex.safety.footprint import near_boxes as _near_boxes  # (the former private name: tests)
from synsimplex.safety.footprint import (
    _FIRST_CHUNK,
    _poses_kernel,
    _rectangles_kernel,
    _swept_pairs,
    ego_poses_along_path,
    ego_rectangles,
    swept_first_hits,
    swept_footprint_parts,
)
from synsimplex.safety.plan_verifier import (
    PlanCheck,
    _path_array,
    _swept_check,
    as_keep_out_polygon,
    distance_to_polygon,
    fallback_window,
    plan_path,
    plan_sweep,
    verify_plan,
    verify_plan_validated,
)

__all__ = [
    "PATH_START_TOLERANCE_M", "PS_ADJUST_OFFSET_M", "PS_ADJUST_SCALE", "PS_BRAKE_DECEL_MPS2",
    "PS_CONTACT_TOLERANCE_M", "PS_CONTROL_LATENCY_S", "PS_COVERAGE_LIMIT", "SPEED_TOLERANCE_MPS",
    "PlanCheck", "adjust_distance", "as_keep_out_polygon", "braking_distance", "braking_terms",
    "check_downhill", "check_number", "critical_bands", "distance_to_polygon", "ego_poses_along_path", "ego_rectangles",
    "fallback_window",
    "inverse_adjust_distance", "is_critical", "max_speed_within", "plan_path", "plan_sweep",
    "ramp_distance", "speed_cap", "stopping_horizon_from_reach", "stopping_horizon_m", "stopping_reach",
    "swept_first_hits", "swept_footprint_parts", "verify_plan", "verify_plan_validated",
]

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
