"""The recording vehicles of the shared real datasets and their own returns (docs/real-data.md,
"Ego body"; issue 12).

A roof LiDAR sees parts of its own car (bonnet, mirrors, roof rack): those returns are not
obstacles. :func:`drop_self_returns` removes every return whose horizontal range from the sensor
is below the vehicle's stated ``self_return_m``. It is sound for a forward safety layer because
``self_return_m`` never exceeds the sensor → front-bumper distance: a return ahead of the bumper
(x ≥ front) has ρ ≥ x ≥ front ≥ self_return_m, so nothing in the corridor ahead of the ego is ever
dropped; what is dropped lies beside or behind the bumper line, inside or next to the ego, where
braking avoids nothing. It is also inside every detectability claim's blind zone: the guarantee
starts at the first ground return (hdl64: 3.83 m), beyond it.

The nuScenes path states its body differently (a sensor-health self-occlusion distance,
``replay.log.Vehicle``); its own returns form no obstacle under the ``noise_aware`` rule (the
walk restarts on the road beyond them; docs/real-data.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synsimplex.lidar.point_cloud import PointCloud, PointCloudError
from synsimplex.validation import is_finite_real


@dataclass(frozen=True)
class RecordingVehicle:
    """A dataset's recording car as the LiDAR sees it.

    Attributes:
        name: registry key.
        front_m: sensor → front bumper along the car's forward axis, m (> 0); a lower bound on
            the real value is enough (the rule stays sound).
        self_return_m: returns nearer than this horizontal range (m) are the car's own;
            0 ≤ self_return_m ≤ front_m.
        source: where the figures come from.
        self_occlusion_m: the horizontal distance (m) within which the car's body hides the flat
            ground from the sensor (its beams below the bonnet's edge return nothing ahead); the
            sensor-health check does not expect ground returns nearer (SafetyConfig.health_self_occlusion_m).
    """

    name: str
    front_m: float
    self_return_m: float
    source: str
    self_occlusion_m: float = 0.0  # issue 18: flat-ground distance its body hides (sensor health)

    def __post_init__(self) -> None:
        for field_name in ("front_m", "self_return_m", "self_occlusion_m"):
            v = getattr(self, field_name)
            if not is_finite_real(v) or v < 0:
                raise PointCloudError(f"RecordingVehicle.{field_name} must be a finite distance >= 0 m, got {v!r}")
        if self.self_return_m > self.front_m:
            raise PointCloudError(
                f"RecordingVehicle.self_return_m ({self.self_return_m!r} m) must not exceed front_m "
                f"({self.front_m!r} m): it would drop returns ahead of the front bumper"
            )


#: the Passat's bonnet leading edge as the shared sweeps show it (x ahead of the sensor, height
#: above the road, m); the ray grazing it meets the flat road at 2.51·1.73/(1.73 − 0.82) = 4.77 m:
#: straight ahead the HDL-64E's lasers below it (rows 57–63 of the hdl64 table, ≤ −20.6° measured)
#: return nothing within ±10–20° of ahead on all three sweeps (issue 18 item 9: the 77 % "dropout")
KITTI_BONNET_EDGE_X_M, KITTI_BONNET_EDGE_HEIGHT_M = 2.51, 0.82
#: KITTI's VW Passat B6 with the HDL-64E on its roof rack at 1.73 m (Geiger et al., IJRR 2013).
#: Measured on the shared kitti-sample sweeps (``python -m synsimplex.experiments.real_data``,
#: docs/real-data.md): its own returns lie at ρ 1.37–2.08 m (000000: 1005 returns at azimuths
#: ±40–80° and ±140°, 0.9–1.4 m above the road; 000001/000002: ~40), plus one lone return on the
#: bonnet's leading edge straight ahead at x = 2.51 m, 0.82 m above the road — so the front is at
#: least 2.51 m ahead of the sensor; the road starts at ρ ≥ 3.13 m. self_return_m = front_m =
#: 2.4 m (the front overhang the experiment uses, ≤ 2.51 m).
KITTI_PASSAT = RecordingVehicle(
    name="kitti",
    front_m=2.4,
    self_return_m=2.4,
    source="KITTI recording car (VW Passat B6, HDL-64E at 1.73 m); self returns measured at rho 1.37-2.08 m, "
    "bonnet edge at x 2.51 m on the shared kitti-sample sweeps",
    self_occlusion_m=KITTI_BONNET_EDGE_X_M * 1.73 / (1.73 - KITTI_BONNET_EDGE_HEIGHT_M),
)

RECORDING_VEHICLES: dict[str, RecordingVehicle] = {KITTI_PASSAT.name: KITTI_PASSAT}


def drop_self_returns(cloud: PointCloud, self_return_m: float) -> PointCloud:
    """``cloud`` without the returns whose horizontal range hypot(x, y) is below ``self_return_m``
    (m, ≥ 0; module docstring for why that is sound). Intensity and ring stay aligned; NaN
    returns are kept (the projection counts them)."""
    v = self_return_m
    if not is_finite_real(v) or v < 0:
        raise PointCloudError(f"drop_self_returns: self_return_m must be a finite distance >= 0 m, got {v!r}")
    if not isinstance(cloud, PointCloud):
        raise PointCloudError(f"drop_self_returns needs a PointCloud, got {type(cloud).__name__}")
    rho = np.hypot(cloud.xyz[:, 0].astype(np.float64), cloud.xyz[:, 1].astype(np.float64))
    keep = ~(rho < float(v))  # NaN compares False: kept
    if keep.all():
        return cloud
    return PointCloud(
        xyz=cloud.xyz[keep],
        intensity=None if cloud.intensity is None else cloud.intensity[keep],
        ring=None if cloud.ring is None else cloud.ring[keep],
        ring_order=cloud.ring_order,
        source=cloud.source,
    )


__all__ = ["KITTI_PASSAT", "RECORDING_VEHICLES", "RecordingVehicle", "drop_self_returns"]
