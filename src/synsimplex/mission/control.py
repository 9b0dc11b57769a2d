"""Reference low-level controller: pure-pursuit path tracking + speed tracking → throttle/brake/steer.

docs/design.md "Mission layer". Inputs are a :class:`Plan` (path in the ego frame, target speed) and the
:class:`EgoState`; output a normalised :class:`Control`.

* **Steering** (pure pursuit, Coulter 1992): the look-ahead point is where the path first reaches
  distance ``L_d = max(lookahead_min_m, v * lookahead_time_s)`` from the ego-frame origin; the arc
  through it has curvature ``kappa = 2 sin(alpha) / L_d``. For highway-env's bicycle (slip angle
  ``beta = atan(tan(delta) / 2)``, path curvature ``2 sin(beta) / L``) the wheel angle giving that
  curvature is ``delta = atan(2 tan(asin(kappa L / 2)))``; ``steer = delta / max_steer_rad``.
* **Speed**: ``a_cmd = (v_target - v) / speed_time_constant_s`` clipped to the actuator range, then
  inverted through the actuator model of :class:`synsimplex.sim.world.VehicleParams`
  (``a = throttle * max_accel - brake * brake_decel - coast_decel``, clipped to the capability).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synsimplex.mission.types import Control, EgoState, Plan
from synsimplex.validation import check_positive_fields


@dataclass(frozen=True)
class ControllerConfig:
    """Controller parameters; the actuator fields must match the vehicle (the stack copies them)."""

    lookahead_min_m: float = 5.0
    lookahead_time_s: float = 0.7
    wheelbase_m: float = 4.8
    max_steer_rad: float = 0.6
    speed_time_constant_s: float = 1.0
    max_accel_mps2: float = 3.0
    brake_decel_mps2: float = 7.0
    coast_decel_mps2: float = 0.5

    def __post_init__(self) -> None:
        check_positive_fields(self, "control", zero_ok=("coast_decel_mps2",))


class PathSpeedController:
    """Pure pursuit on ``plan.path`` and proportional speed tracking of ``plan.target_speed_mps``."""

    def __init__(self, config: ControllerConfig = ControllerConfig()) -> None:
        self.config = config
        # (config, path polyline, look-ahead distance m, steer) of the last plan: a cruising ego
        # follows the planner's same (cached) path at the same speed tick after tick
        self._last_steer: tuple | None = None

    def steer(self, ego: EgoState, path: np.ndarray) -> float:
        """Normalised steering command in [-1, 1] (+ = left) to follow ``path`` (ego frame, m)."""
        cfg = self.config
        if len(path) < 2:
            return 0.0
        ld = max(cfg.lookahead_min_m, max(ego.speed_mps, 0.0) * cfg.lookahead_time_s)
        d = np.hypot(path[:, 0], path[:, 1])
        ahead = np.flatnonzero((d >= ld) & (path[:, 0] > 0.0))
        if ahead.size:
            k = int(ahead[0])
            if k > 0 and d[k] > d[k - 1]:
                f = (ld - d[k - 1]) / (d[k] - d[k - 1])
                target = path[k - 1] + f * (path[k] - path[k - 1])
            else:
                target = path[k]
        else:
            target = path[-1]
        dist = float(math.hypot(target[0], target[1]))
        if dist < 1e-6 or target[0] <= 0.0:
            return 0.0
        alpha = math.atan2(float(target[1]), float(target[0]))
        kappa = 2.0 * math.sin(alpha) / dist
        sin_beta = min(max(kappa * cfg.wheelbase_m / 2.0, -1.0), 1.0)
        beta = math.asin(sin_beta)
        beta = min(max(beta, -1.2), 1.2)
        delta = math.atan(2.0 * math.tan(beta))
        return float(min(max(delta / cfg.max_steer_rad, -1.0), 1.0))

    def pedals(self, ego: EgoState, target_speed_mps: float) -> tuple[float, float]:
        """(throttle, brake) in [0, 1] tracking ``target_speed_mps``."""
        cfg = self.config
        v = max(ego.speed_mps, 0.0)
        coast = cfg.coast_decel_mps2 if v > 0.0 else 0.0
        a_cmd = (target_speed_mps - v) / cfg.speed_time_constant_s
        a_cmd = min(max(a_cmd, -cfg.brake_decel_mps2), cfg.max_accel_mps2 - coast)
        if target_speed_mps <= 0.0 and v <= 0.05:
            return 0.0, 1.0  # hold at standstill
        if a_cmd >= -coast:
            return float(min(max((a_cmd + coast) / cfg.max_accel_mps2, 0.0), 1.0)), 0.0
        return 0.0, float(min(max((-a_cmd - coast) / cfg.brake_decel_mps2, 0.0), 1.0))

    def control(self, ego: EgoState, plan: Plan) -> Control:
        """The :class:`Control` for one tick."""
        throttle, brake = self.pedals(ego, plan.target_speed_mps)
        return Control(throttle=throttle, brake=brake, steer=self._steer_polyline(ego, plan.path))

    def _steer_polyline(self, ego: EgoState, polyline) -> float:
        """:meth:`steer` on a plan's polyline; the result is reused while the polyline is the same
        object and the look-ahead distance the same (steer depends on the ego only through it).
        Only hashable polylines are remembered (tuples of numbers: immutable, so the same object
        holds the same points)."""
        cfg = self.config
        ld = max(cfg.lookahead_min_m, max(ego.speed_mps, 0.0) * cfg.lookahead_time_s)
        last = self._last_steer
        if last is not None and last[1] is polyline and last[0] is cfg and last[2] == ld:
            return last[3]
        steer = self.steer(ego, np.asarray(polyline, dtype=np.float64).reshape(-1, 2))
        try:
            hash(polyline)
        except TypeError:  # lists or arrays: may change in place
            self._last_steer = None
        else:
            self._last_steer = (cfg, polyline, ld, steer)
        return steer
