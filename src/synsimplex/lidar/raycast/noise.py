"""Bounded per-return errors for a simulated sweep: the noise model of the ``noise_aware`` ground
rule (docs/detectability.md, "Noise and road model"), used to check its guarantee at the bounds.
"""

from __future__ import annotations

import math

import numpy as np

from synsimplex import libm
from synsimplex.lidar.boxes import RaycastError
from synsimplex.lidar.io import PointCloud


def with_bounded_range_noise(
    cloud: PointCloud, bound_m: float, rng: np.random.Generator, *, extreme: bool = True,
    angle_bound_rad: float = 0.0,
) -> PointCloud:
    """The cloud with bounded errors on every return (the noise model of the ``noise_aware``
    ground rule, docs/detectability.md): a range error |e| ≤ ``bound_m`` (m) along its ray and an
    inclination error |δ| ≤ ``angle_bound_rad`` (rad; the azimuth is kept). ``extreme`` draws
    ±bound (random signs: the worst cases of the analysis), else uniformly within the bounds."""
    for name, v in (("bound_m", bound_m), ("angle_bound_rad", angle_bound_rad)):
        if not (math.isfinite(float(v)) and v >= 0.0):
            raise RaycastError(f"with_bounded_range_noise {name} must be finite and >= 0, got {v!r}")
    xyz = cloud.xyz.astype(np.float64)
    n = xyz.shape[0]

    def draw(bound: float) -> np.ndarray:
        return bound * (rng.choice((-1.0, 1.0), n) if extreme else rng.uniform(-1.0, 1.0, n))

    d = np.linalg.norm(xyz, axis=1)
    rho = np.hypot(xyz[:, 0], xyz[:, 1])
    incl = libm.atan2(xyz[:, 2], rho) + draw(float(angle_bound_rad))
    d_new = np.maximum(d + draw(float(bound_m)), 0.0)
    scale = np.where(rho > 0, d_new * np.cos(incl) / np.where(rho > 0, rho, 1.0), 0.0)
    out = np.c_[xyz[:, 0] * scale, xyz[:, 1] * scale, d_new * np.sin(incl)]
    return PointCloud(xyz=out, intensity=cloud.intensity, ring=cloud.ring,
                      ring_order=cloud.ring_order, source=cloud.source)
