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
    road: object = None,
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
    ``road``: a :class:`~synsimplex.lidar.road.RoadProfile` / ``GradeChange`` to cast the ground on
    (None: the flat plane); each box then stands on the road under its near face.
    """
    from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
    from synsimplex.lidar.raycast import pack_around, simulate, with_bounded_range_noise

    detector = LidarDetector(spec, config if config is not None else DetectorConfig())
    rows = np.asarray(obstacles, dtype=np.float64).reshape(-1, 6)
    found = np.zeros(rows.shape[0], dtype=bool)
    rng = np.random.default_rng(seed)
    for scene in pack_around(spec.mount_height_m, rows):
        if road is not None:
            from synsimplex.lidar.road import on_road, simulate_on_road

            scene = [(i, on_road(b, road, spec.mount_height_m, rows[i, 0])) for i, b in scene]
            cloud = simulate_on_road(spec, [b for _, b in scene], road)
        else:
            cloud = simulate(spec, [b for _, b in scene])
        if range_noise_bound_m > 0.0 or angle_noise_bound_rad > 0.0:
            cloud = with_bounded_range_noise(cloud, range_noise_bound_m, rng, angle_bound_rad=angle_noise_bound_rad)
        result = detector.detect(cloud)
        polys = [o.footprint for o in result.obstacles]
        for i, box in scene:
            fp = box.footprint().buffer(overlap_buffer_m)
            found[i] = any(p.intersects(fp) for p in polys)
    return found
