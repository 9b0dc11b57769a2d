"""How robust a chosen h_min is (issue 18; docs/detectability.md "Choosing h_min"): d_det(h) is a
step function of h (a beam more or less on the face), so an h_min just at a step's edge makes the
guarantee fragile — an obstacle 1 cm lower, or a road 1 % steeper than stated, loses metres of
d_det. :func:`h_min_sensitivity` reports both; :func:`robust_h_min` picks the lowest h ≥ a target
whose d_det stays within a tolerance under both perturbations.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from synsimplex.lidar.detectability.args import DetectabilityError, _number
from synsimplex.lidar.detectability.curve import resolve_road
from synsimplex.lidar.detectability.line import detection_range
from synsimplex.lidar.road_model import RoadModel
from synsimplex.lidar.sensors import LidarSpec

#: the perturbations of :func:`h_min_sensitivity`: an obstacle this much lower (m) ...
SENSITIVITY_DH_M = 0.01
#: ... and this much more relative grade than the road model states (Δz/Δρ, 1 %)
SENSITIVITY_EXTRA_GRADE = 0.01


def _steeper(road: RoadModel, extra_grade: float) -> RoadModel:
    return replace(road, relative_grade_max=road.relative_grade + float(extra_grade))


def h_min_sensitivity(spec: LidarSpec, h_min_m: float, *, road: RoadModel | None = None,
                      dh_m: float = SENSITIVITY_DH_M, extra_grade: float = SENSITIVITY_EXTRA_GRADE,
                      **kw: Any) -> dict[str, float]:
    """d_det (m) at ``h_min_m`` on ``road`` (None = the graded default), at ``h_min_m − dh_m`` and
    on the road with ``extra_grade`` more relative grade, and the losses (m). ``kw``: the
    analysis keywords of :func:`~synsimplex.lidar.detectability.line.detection_range`."""
    h = _number("h_min_m", h_min_m)
    dh = _number("dh_m", dh_m)
    if not (0.0 < dh < h):
        raise DetectabilityError(f"dh_m must be in (0, h_min_m), got {dh_m!r}")
    road = resolve_road(road)
    d = detection_range(spec, h, road=road, **kw)[1]
    d_low = detection_range(spec, h - dh, road=road, **kw)[1]
    d_steep = detection_range(spec, h, road=_steeper(road, extra_grade), **kw)[1]
    return {"h_min_m": h, "d_det_m": d, "dh_m": dh, "d_det_lower_m": d_low, "loss_lower_m": d - d_low,
            "extra_grade": float(extra_grade), "d_det_steeper_m": d_steep, "loss_steeper_m": d - d_steep}


def robust_h_min(spec: LidarSpec, h_target_m: float, *, road: RoadModel | None = None, tol_m: float = 1.0,
                 step_m: float = 0.01, h_max_m: float | None = None, **kw: Any) -> dict[str, float]:
    """The lowest h on the grid h_target_m + k·step_m (up to ``h_max_m``, default target + 0.5 m)
    whose :func:`h_min_sensitivity` losses are both ≤ ``tol_m`` (m): an h_min off a step edge.
    Returns its sensitivity record; DetectabilityError when none qualifies."""
    h0 = _number("h_target_m", h_target_m)
    top = h0 + 0.5 if h_max_m is None else _number("h_max_m", h_max_m)
    step = _number("step_m", step_m)
    if step <= 0 or not top >= h0:
        raise DetectabilityError(f"need step_m > 0 and h_max_m >= h_target_m, got {step_m!r}, {h_max_m!r}")
    for h in np.arange(h0, top + 1e-9, step):
        s = h_min_sensitivity(spec, float(h), road=road, **kw)
        if math.isfinite(s["d_det_m"]) and s["loss_lower_m"] <= tol_m and s["loss_steeper_m"] <= tol_m:
            return s
    raise DetectabilityError(f"no h in [{h0:g}, {top:g}] m keeps d_det within {tol_m:g} m of its perturbations")


__all__ = ["SENSITIVITY_DH_M", "SENSITIVITY_EXTRA_GRADE", "h_min_sensitivity", "robust_h_min"]
