"""The detectability guarantee checked by simulation: ray-cast obstacles, run the full detector,
report which were found (docs/detectability.md, "Checking the guarantee").
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from synsimplex.lidar.sensors import LidarSpec

if TYPE_CHECKING:
    from synsimplex.lidar.pipeline import DetectorConfig


# --------------------------------------------------------------------------------------------
# the guarantee, checked by simulation
def sweep_detection(
    spec: LidarSpec,
    obstacles: Sequence[Sequence[float]],
    *,
    config: DetectorConfig | None = None,
    overlap_buffer_m: float = 0.02,
    range_noise_bound_m: float = 0.0,
    angle_noise_bound_rad: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """Ray-cast test obstacles and run the full detector; which ones are detected? (bool (N,))

    Rows of ``obstacles``: (distance_m, lateral_m, length_m, width_m, height_m, gap_m), see
    :func:`synsimplex.lidar.raycast.facing_box`. The obstacles are packed into as few noise-free
    sweeps as possible (:func:`synsimplex.lidar.raycast.pack_around`). An obstacle counts as
    detected when some detector obstacle's footprint overlaps the box footprint (buffered by
    ``overlap_buffer_m`` for float32 rounding of face points lying on its boundary).
    ``config`` is a :class:`~synsimplex.lidar.pipeline.DetectorConfig` (default thresholds).
    ``range_noise_bound_m`` / ``angle_noise_bound_rad`` > 0 add a range / inclination error of
    ±bound (random signs, ``seed``) to every return (:func:`synsimplex.lidar.raycast.with_bounded_range_noise`).
    """
    from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
    from synsimplex.lidar.raycast import pack_around, simulate, with_bounded_range_noise

    detector = LidarDetector(spec, config if config is not None else DetectorConfig())
    rows = np.asarray(obstacles, dtype=np.float64).reshape(-1, 6)
    found = np.zeros(rows.shape[0], dtype=bool)
    rng = np.random.default_rng(seed)
    for scene in pack_around(spec.mount_height_m, rows):
        cloud = simulate(spec, [b for _, b in scene])
        if range_noise_bound_m > 0.0 or angle_noise_bound_rad > 0.0:
            cloud = with_bounded_range_noise(cloud, range_noise_bound_m, rng, angle_bound_rad=angle_noise_bound_rad)
        result = detector.detect(cloud)
        polys = [o.footprint for o in result.obstacles]
        for i, box in scene:
            fp = box.footprint().buffer(overlap_buffer_m)
            found[i] = any(p.intersects(fp) for p in polys)
    return found
