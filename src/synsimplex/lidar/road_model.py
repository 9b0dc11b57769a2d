"""The road the detection guarantee is stated for (docs/detectability.md "Road model"; issue 18).

The flat-plane analysis assumes the ground is the plane z = −H of the sensor frame. A real road is
not: it has a grade, grade changes (crests, sags), and the sensor pitches on its mount and with
the vehicle (braking dive, load). :class:`RoadModel` bounds all of it by one number the analysis
and the run-time monitor share (one threshold, one source):

- ``grade_max``: the largest absolute road grade |Δz/Δρ| the vehicle drives on; it lowers the
  guaranteed braking deceleration downhill by g·sin(atan(grade_max)).
- ``relative_grade_max``: the largest slope of the road ahead *relative to the sensor's horizontal
  plane* caused by the road (a grade change from the road under the ego to the road ahead, or a
  gravity-levelled sensor frame on a constant grade); default ``grade_max``.
- ``pitch_tolerance_rad``: the mount / vehicle pitch tolerance on top of it.
- ``grade_change_max``: the largest change of that relative slope at a crest or sag ahead
  (default min(2·tan γ, the ``noise_aware`` walk's rise bound): any change between slopes within
  ±γ the walk admits); 0 = constant slopes only.

Together: the road ahead lies, at every horizontal range ρ, between the planes through the ego's
ground contact (0, −H) with slope angles ±γ, γ = atan(relative_grade_max) + pitch_tolerance
(:attr:`RoadModel.slope_bound_rad`). Any profile whose slope relative to the sensor stays within
±γ lies in that wedge, so a downward beam's ground return lies between its hits on the two
planes (:func:`ground_range_interval`): nearer means something is in the way (an obstacle),
farther (or no return although the far plane is within range) means the frame is not of the
modelled world.

Pure functions and a frozen value type; no LiDAR processing here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synsimplex.errors import Error
from synsimplex.lidar.ground import ROAD_GRADE_CHANGE_BOUND

#: standard gravity, m/s²
GRAVITY_MPS2 = 9.80665
#: defaults a user can justify: 6 % is steeper than the usual design maximum of highways
#: (4–6 %); 0.5° covers a braking dive and mount tolerance of a roof-mounted sensor
DEFAULT_GRADE_MAX = 0.06
DEFAULT_PITCH_TOLERANCE_DEG = 0.5
#: the sensor rides on the vehicle, so a constant grade is no slope relative to it: only the
#: grade change between the road under the ego and the road ahead is. 2 % is the chord slope
#: over 40 m of a vertical curve with K = 10 m per % (crest / sag K of roads designed for
#: ≥ 60 km/h are ≥ 11 / 18, AASHTO Green Book Tables 3-34/3-36); docs/detectability.md "Road model".
#: Steeper grade changes put the ground returns outside the wedge: the per-beam monitor's case
DEFAULT_RELATIVE_GRADE_MAX = 0.02


class RoadModelError(Error, ValueError):
    """Invalid road model; the message names the field and the value."""


def _check(name: str, value: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise RoadModelError(f"RoadModel.{name} must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= hi):
        raise RoadModelError(f"RoadModel.{name} must be finite and in [0, {hi}], got {value!r}")
    return v


@dataclass(frozen=True)
class RoadModel:
    """Bounds on the road and the sensor pitch (see the module docstring).

    Attributes:
        grade_max: largest absolute road grade, Δz/Δρ (≥ 0; default 0.06).
        relative_grade_max: largest road slope relative to the sensor's horizontal plane caused by
            the road (a grade change ahead; default 0.02), Δz/Δρ; ``None`` = ``grade_max`` (a
            gravity-levelled sensor frame).
        pitch_tolerance_rad: sensor mount / vehicle pitch tolerance, rad (default 0.5°).
        grade_change_max: largest change of the relative slope at a crest or sag ahead, Δz/Δρ
            (≤ the walk's rise bound 0.05); ``None`` = min(2·tan γ, 0.05), resolved at
            construction; 0 = constant slopes only.
    """

    grade_max: float = DEFAULT_GRADE_MAX
    relative_grade_max: float | None = DEFAULT_RELATIVE_GRADE_MAX
    pitch_tolerance_rad: float = math.radians(DEFAULT_PITCH_TOLERANCE_DEG)
    grade_change_max: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "grade_max", _check("grade_max", self.grade_max, 0.5))
        if self.relative_grade_max is not None:
            object.__setattr__(self, "relative_grade_max",
                               _check("relative_grade_max", self.relative_grade_max, 1.0))
        object.__setattr__(self, "pitch_tolerance_rad",
                           _check("pitch_tolerance_rad", self.pitch_tolerance_rad, math.radians(10.0)))
        if self.grade_change_max is None:  # the default, resolved so that equal models compare equal
            change = min(2.0 * math.tan(self.slope_bound_rad), ROAD_GRADE_CHANGE_BOUND)
        else:
            # the analysis assumes the walk's rise bound holds between ground returns: beyond it a
            # change is not derived (the per-beam monitor's case)
            change = _check("grade_change_max", self.grade_change_max, ROAD_GRADE_CHANGE_BOUND)
        object.__setattr__(self, "grade_change_max", change)

    @classmethod
    def flat(cls) -> "RoadModel":
        """The flat plane z = −H the original analysis assumes (no grade, no pitch)."""
        return cls(grade_max=0.0, relative_grade_max=0.0, pitch_tolerance_rad=0.0, grade_change_max=0.0)

    @property
    def relative_grade(self) -> float:
        """The road-caused relative slope bound, Δz/Δρ."""
        return float(self.grade_max if self.relative_grade_max is None else self.relative_grade_max)

    @property
    def slope_bound_rad(self) -> float:
        """γ: the road ahead lies within ±γ of the sensor's horizontal plane, rad."""
        return math.atan(self.relative_grade) + float(self.pitch_tolerance_rad)

    @property
    def grade_change_bound(self) -> float:
        """The largest change of the relative slope at a knot ahead, Δz/Δρ: ``grade_change_max``,
        default min(2·tan γ, ``ground.ROAD_GRADE_CHANGE_BOUND``)."""
        return float(self.grade_change_max)

    @property
    def is_flat(self) -> bool:
        """True when the model is the flat plane (γ = 0, grade 0)."""
        return self.slope_bound_rad == 0.0 and self.grade_max == 0.0

    def downhill_decel_loss_mps2(self) -> float:
        """Deceleration gravity takes from the brakes on the steepest downhill, m/s²:
        g·sin(atan(grade_max)) (the braking term of D_b uses a_brake − this)."""
        return GRAVITY_MPS2 * math.sin(math.atan(float(self.grade_max)))

    @classmethod
    def from_dict(cls, terms: dict) -> "RoadModel":
        """The model :meth:`to_dict` printed (its derived entries ignored)."""
        return cls(grade_max=float(terms["grade_max"]), relative_grade_max=terms.get("relative_grade_max"),
                   pitch_tolerance_rad=math.radians(float(terms.get("pitch_tolerance_deg", 0.0))),
                   grade_change_max=terms.get("grade_change_max"))

    def to_dict(self) -> dict:
        """JSON-ready terms (for ``detectability --json``)."""
        return {
            "grade_max": float(self.grade_max),
            "relative_grade_max": self.relative_grade,
            "pitch_tolerance_deg": math.degrees(float(self.pitch_tolerance_rad)),
            "slope_bound_deg": math.degrees(self.slope_bound_rad),
            "grade_change_max": self.grade_change_bound,
            "downhill_decel_loss_mps2": self.downhill_decel_loss_mps2(),
        }


def plane_hit_range(inclination_rad: np.ndarray | float, mount_height_m: float,
                    slope_rad: float) -> np.ndarray:
    """Slant range at which a beam of inclination θ (rad, +up) from height H (m) meets the plane
    through (0, −H) with slope angle γ (rad, +rising away from the sensor): r = H·cos γ / sin(γ − θ);
    ``inf`` where the beam never meets it (γ − θ ≤ 0)."""
    theta = np.asarray(inclination_rad, dtype=np.float64)
    s = np.sin(slope_rad - theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(s > 0.0, float(mount_height_m) * math.cos(slope_rad) / s, np.inf)
    return r


def ground_range_interval(inclination_rad: np.ndarray | float, mount_height_m: float, road: RoadModel,
                          range_noise_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(near, far) slant range (m) within which each beam's ground return must lie on any road of
    ``road`` (the wedge ±γ), widened by the range-noise bound ``range_noise_m``; ``far`` is ``inf``
    where the beam may pass over a falling road (γ ≥ −θ). A return nearer
    than ``near`` is something in the way; a return farther than ``far``, or none where ``far`` is
    finite and within the sensor's range, is outside the model.

    The near plane is the road through the ground contact (0, −H) rising at γ (a relative grade
    shears the road about the contact point). The far plane falls at γ at the perpendicular distance
    H from the sensor, through (0, −H/cos γ): a pitched sensor rotates the road about *itself*, so its
    road lies farther along every ray by 1/cos γ than the sheared one (4·10⁻⁴ at γ = 1.65°, 2.7 mm on
    hdl64's lowest beam) — more than the noise slack of a return at the stated bound, so without it a
    pitch inside the model with bounded noise read as "beyond the road model" (issue 18: 6 of 818
    stops of the graded boundary campaign, at pitch −1.636°). The kernel form: lidar/health/kernels.py."""
    g = road.slope_bound_rad
    near = plane_hit_range(inclination_rad, mount_height_m, g) - float(range_noise_m)
    far = plane_hit_range(inclination_rad, float(mount_height_m) / math.cos(g), -g) + float(range_noise_m)
    return np.maximum(near, 0.0), far


__all__ = [
    "DEFAULT_GRADE_MAX",
    "DEFAULT_PITCH_TOLERANCE_DEG",
    "DEFAULT_RELATIVE_GRADE_MAX",
    "GRAVITY_MPS2",
    "RoadModel",
    "RoadModelError",
    "ground_range_interval",
    "plane_hit_range",
]
