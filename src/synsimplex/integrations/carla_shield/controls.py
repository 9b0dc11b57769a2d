"""CARLA controls and frames: ``VehicleControl`` (or a look-alike without the ``carla`` package),
conversions to and from the safety layer's :class:`~synsimplex.mission.types.Control`, and CARLA's
left-handed vehicle frame → the right-handed ego frame (docs/interfaces.md "Frames";
docs/integrations.md "CARLA agent").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from synsimplex.integrations.carla_shield.carla_lib import HAVE_CARLA, _carla  # noqa: F401  (HAVE_CARLA re-exported)
from synsimplex.integrations.carla_shield.config import CarlaAgentError
from synsimplex.mission.types import Control
from synsimplex.validation import check_real


@dataclass
class VehicleControl:
    """Stand-in for ``carla.VehicleControl`` when the ``carla`` package is absent (same fields).

    ``throttle`` and ``brake`` in [0, 1], ``steer`` in [-1, 1] with CARLA's sign (+ = right).
    Mutable like CARLA's (the leaderboard sets ``manual_gear_shift`` after ``run_step``).
    """

    throttle: float = 0.0
    steer: float = 0.0
    brake: float = 0.0
    hand_brake: bool = False
    reverse: bool = False
    manual_gear_shift: bool = False
    gear: int = 0


def make_vehicle_control(throttle: float = 0.0, steer: float = 0.0, brake: float = 0.0) -> Any:
    """A ``carla.VehicleControl`` (or the stand-in without ``carla``); CARLA's steer sign (+ = right)."""
    if _carla is not None:
        return _carla.VehicleControl(throttle=float(throttle), steer=float(steer), brake=float(brake))
    return VehicleControl(throttle=float(throttle), steer=float(steer), brake=float(brake))


def _clip(x: float, lo: float, hi: float) -> float:
    return float(min(max(x, lo), hi))


def control_from_carla(vc: Any) -> Control:
    """``VehicleControl`` (CARLA's steer sign) → :class:`Control` (steer + = left), clipped to range.

    Raises :class:`CarlaAgentError` when a field is missing or not a finite number.
    """
    vals = {}
    for name in ("throttle", "steer", "brake"):
        vals[name] = check_real(f"VehicleControl.{name}", getattr(vc, name, None), error=CarlaAgentError)
    return Control(
        throttle=_clip(vals["throttle"], 0.0, 1.0),
        brake=_clip(vals["brake"], 0.0, 1.0),
        steer=_clip(-vals["steer"], -1.0, 1.0),
    )


def control_to_carla(control: Control, template: Any | None = None) -> Any:
    """:class:`Control` → ``VehicleControl`` (steer sign flipped to CARLA's + = right).

    ``template`` (the inner agent's control) lends its ``hand_brake``/``reverse``/gear fields.
    """
    vc = make_vehicle_control(control.throttle, -control.steer, control.brake)
    if template is not None:
        for name in ("hand_brake", "reverse", "manual_gear_shift", "gear"):
            if hasattr(template, name):
                setattr(vc, name, getattr(template, name))
    if control.brake >= 1.0:  # an emergency stop never rolls backwards
        vc.reverse = False
    return vc


def carla_vehicle_to_ego_xy(xy: np.ndarray, lidar_x_m: float = 0.0, lidar_y_m: float = 0.0) -> np.ndarray:
    """CARLA vehicle-frame points (left-handed, origin at the vehicle centre) → ego frame (m).

    The ego frame has its origin on the ground under the LiDAR, x forward, y left: x_e = x − lidar_x,
    y_e = −(y − lidar_y). Helps an inner agent expose its detections/lanes through the hooks.
    """
    a = np.asarray(xy, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise CarlaAgentError(f"points must have shape (N, 2), got {a.shape}")
    out = np.empty_like(a)
    out[:, 0] = a[:, 0] - lidar_x_m
    out[:, 1] = -(a[:, 1] - lidar_y_m)
    return out


def points_from_carla(locations: Sequence[Any]) -> np.ndarray:
    """``carla.Location`` / ``carla.Vector3D`` objects (or (x, y[, z]) sequences) → (N, 2) x, y array
    in CARLA's own (left-handed) frame; feed it to :func:`carla_vehicle_to_ego_xy`."""
    out = []
    for i, p in enumerate(locations):
        if hasattr(p, "x") and hasattr(p, "y"):
            out.append((float(p.x), float(p.y)))
        else:
            try:
                out.append((float(p[0]), float(p[1])))
            except (TypeError, ValueError, IndexError):
                raise CarlaAgentError(f"locations[{i}] must be a carla.Location or an (x, y) pair, got {p!r}") from None
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


