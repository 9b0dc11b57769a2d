"""Which bounded-noise sign pattern is hardest for the detector? The search behind the boundary
campaign's ``noise_patterns`` (issue 18 "A boundary world as hard as the proof allows";
docs/experiments.md "Boundary falsification").

The guarantee's obstacle (height h, width w) is ray-cast at the guarantee's own distance d_det at
a few directions (the face's alignment with the azimuth columns changes the pixel count),
every return perturbed by each sign pattern of lidar/noise_patterns.py at the sensor's stated
bounds, and the detector run on each frame: for every pattern the fewest pixels of a detected
cluster on the box (0 = missed). The campaign draws every pattern; this ranks them and shows the
proof's claim (detected at d_det under every pattern) next to a degraded detector that misses.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np


def pattern_pixel_counts(spec: Any, distance_m: float, height_m: float, width_m: float, *,
                         azimuth_rad: Sequence[float] = (0.0,), config: Any = None,
                         patterns: Sequence[str] | None = None, length_m: float = 4.5) -> dict[str, int]:
    """Per pattern, the smallest pixel count (over the face directions ``azimuth_rad``, rad: its
    alignment with the azimuth columns) of a detected cluster that overlaps the box of
    ``height_m`` × ``width_m`` (m) whose face is ``distance_m`` (m) from the sensor; 0 when one
    direction is missed. ``config``: the running DetectorConfig (default)."""
    from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
    from synsimplex.lidar.noise_patterns import PATTERNS, noise_distance_offset_m, with_stated_bounded_noise
    from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
    from synsimplex.lidar.raycast import facing_box, simulate_range_image

    detector = LidarDetector(spec, config if config is not None else DetectorConfig())
    names = tuple(PATTERNS if patterns is None else patterns)
    out = {p: np.iinfo(np.int64).max for p in names}
    for az in azimuth_rad:
        box = facing_box(spec.mount_height_m, float(az), float(distance_m), 0.0, float(length_m), float(width_m),
                         float(height_m))
        frame = simulate_range_image(spec, [box])
        # the returns may lie the noise's distance error off the box (and float32 rounding)
        fp = box.footprint().buffer(0.02 + noise_distance_offset_m(range_noise_bound_m(spec), ANGLE_NOISE_BOUND_RAD,
                                                                   float(distance_m) + float(length_m)))
        for p in names:
            found = [o.n_points for o in detector.detect(with_stated_bounded_noise(frame, p)).obstacles
                     if o.footprint.intersects(fp)]
            out[p] = min(out[p], max(found, default=0))
    return {p: int(n) for p, n in out.items()}


def hardest_patterns(counts: dict[str, int], k: int = 5) -> list[tuple[str, int]]:
    """The ``k`` patterns with the fewest pixels (ties by name), hardest first."""
    return sorted(counts.items(), key=lambda kv: (kv[1], kv[0]))[:k]


__all__ = ["hardest_patterns", "pattern_pixel_counts"]
