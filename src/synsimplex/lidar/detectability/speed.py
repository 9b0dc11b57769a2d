"""The safe speed v_max_safe: the largest speed at which the ego stops before any
guaranteed-detected obstacle (docs/design.md "v_max_safe"; Perception Simplex's margin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synsimplex.lidar.detectability.args import (
    DEFAULT_FRONT_OVERHANG_M,
    PS_MARGIN,
    DetectabilityError,
    _number,
    _params,
    accepts_detector_config,
)
from synsimplex.lidar.detectability.curve import resolve_road
from synsimplex.lidar.detectability.line import detection_range
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.road_model import RoadModel
from synsimplex.lidar.sensors import LidarSpec


# --------------------------------------------------------------------------------------------
# safe speed
@dataclass(frozen=True)
class SafeSpeed:
    """The safe speed and every term it comes from (docs/design.md "v_max_safe").

    Attributes:
        v_max_mps: largest v with v·τ + v²/(2a) ≤ adjust(d_det) − front overhang, m/s.
        terms: d_det_m, x_min_m, adjust_d_det_m, front_overhang_m, available_m, tau_s and its
            parts (lidar_period_s, latency_s), a_brake_mps2 (the deceleration used: the given one
            less the road's downhill loss), a_brake_nominal_mps2, downhill_decel_loss_mps2, road,
            h_min_m, width_m, min_points, ground_angle_deg, ground_method, gap_m, margin (scale,
            offset_m), braking_distance_m.
    """

    v_max_mps: float
    terms: dict


def _speed_inputs(
    h_min_m: object, a_brake_mps2: object, latency_s: object, margin: object, front_overhang_m: object
) -> tuple[float, float, float, tuple[float, float], float]:
    """The checked (h_min_m, a_brake_mps2, latency_s, (scale, offset_m), front_overhang_m) of
    :func:`v_max_safe`; :class:`DetectabilityError` naming the field and the value otherwise."""
    h = _number("h_min_m", h_min_m)
    if h < 0:
        raise DetectabilityError(f"h_min_m must be >= 0 m, got {h_min_m!r}")
    a = _number("a_brake_mps2", a_brake_mps2)
    if a <= 0:
        raise DetectabilityError(f"a_brake_mps2 must be > 0 m/s², got {a_brake_mps2!r}")
    lat = _number("latency_s", latency_s)
    if lat < 0:
        raise DetectabilityError(f"latency_s must be >= 0 s, got {latency_s!r}")
    try:
        scale, offset = (float(v) for v in margin)
    except (TypeError, ValueError):
        raise DetectabilityError(f"margin must be (scale, offset_m), got {margin!r}") from None
    if not (math.isfinite(scale) and 0 < scale <= 1 and math.isfinite(offset) and offset >= 0):
        raise DetectabilityError(f"margin must be (scale in (0, 1], offset_m >= 0), got {margin!r}")
    over = _number("front_overhang_m", front_overhang_m)
    if over < 0:
        raise DetectabilityError(f"front_overhang_m must be >= 0 m, got {front_overhang_m!r}")
    return h, a, lat, (scale, offset), over


@accepts_detector_config
def v_max_safe(
    spec: LidarSpec,
    h_min_m: float,
    a_brake_mps2: float,
    latency_s: float,
    margin: tuple[float, float] = PS_MARGIN,
    *,
    config: DetectorConfig | None = None,
    front_overhang_m: float = DEFAULT_FRONT_OVERHANG_M,
    include_period: bool = True,
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    road: RoadModel | None = None,
) -> SafeSpeed:
    """Largest speed at which the ego stops before any guaranteed-detected obstacle (m/s).

    v·τ + v²/(2a) ≤ adjust(d_det) − front_overhang, adjust(d) = scale·d − offset (``margin``,
    Perception Simplex: 0.95·d − 0.1), τ = LiDAR period (when ``include_period``) + ``latency_s``
    (processing + actuation, s), a = ``a_brake_mps2`` (guaranteed deceleration, m/s²), d_det =
    :func:`detection_distance` for obstacles of top height ≥ ``h_min_m`` (ground clearance
    ``gap_m``, face width ``width_m``) and the detector ``config``
    (:class:`~synsimplex.lidar.pipeline.DetectorConfig`). The guarantee assumes a
    static obstacle that enters the covered band [x_min, d_det] from afar (it cannot appear
    nearer than x_min). On a graded ``road`` (:class:`~synsimplex.lidar.road_model.RoadModel`,
    None = the graded default) d_det is the road's worst case and the braking term uses
    a = ``a_brake_mps2`` − g·sin(atan(grade_max)) (gravity on the steepest downhill, issue 18);
    ``RoadModel.flat()`` is the flat analysis. Raises :class:`DetectabilityError` naming the field
    for bad input and when the result is not positive.
    """
    h, a_nominal, lat, (scale, offset), over = _speed_inputs(h_min_m, a_brake_mps2, latency_s, margin,
                                                             front_overhang_m)
    road = resolve_road(road)
    loss = road.downhill_decel_loss_mps2()
    a = a_nominal - loss
    if not a > 0:
        raise DetectabilityError(
            f"a_brake_mps2={a_nominal!r} m/s² does not exceed the downhill loss {loss:.3f} m/s² of "
            f"grade_max={road.grade_max!r}: no braking guarantee")
    x0, d_det = detection_range(spec, h, config=config, gap_m=gap_m, width_m=width_m, road=road)
    period = spec.period_s if include_period else 0.0
    tau = period + lat
    adjusted = scale * d_det - offset
    available = adjusted - over
    terms = {
        "d_det_m": d_det,
        "x_min_m": x0,
        "adjust_d_det_m": adjusted,
        "front_overhang_m": over,
        "available_m": available,
        "tau_s": tau,
        "lidar_period_s": period,
        "latency_s": lat,
        "a_brake_mps2": a,
        "a_brake_nominal_mps2": a_nominal,
        "downhill_decel_loss_mps2": loss,
        "margin": {"scale": scale, "offset_m": offset},
        **_params(spec, config, gap_m, width_m, road),
        "h_min_m": h,
    }
    if not available > 0 or not d_det > x0:
        raise DetectabilityError(
            f"v_max_safe is not positive for h_min_m={h!r} m on sensor {spec.name!r}: d_det = {d_det:.2f} m "
            f"(covered from {x0:.2f} m), adjust(d_det) − front_overhang_m = {available:.2f} m"
        )
    # v·τ + v²/(2a) = D  →  v = a·(−τ + sqrt(τ² + 2D/a))
    v = a * (-tau + math.sqrt(tau * tau + 2.0 * available / a))
    terms["braking_distance_m"] = v * tau + v * v / (2.0 * a)
    terms["v_max_kmh"] = v * 3.6
    return SafeSpeed(v_max_mps=v, terms=terms)
