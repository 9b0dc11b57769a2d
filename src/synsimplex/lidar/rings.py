"""Laser (ring) index recovered from a ring-less scan's native point order (docs/lidar.md,
"Ring recovery"; docs/design.md §"LiDAR safety perception": "use the ring when the format has it").

A KITTI velodyne scan lists its returns laser by laser, top laser first, each laser's returns in
increasing azimuth ``atan2(y, x) mod 2π`` from +x. Within one laser the azimuth therefore only
grows (by about one column step per return); the only place where it *drops* by more than π is
where one laser's sweep ends and the next one's begins (the wrap-around). Cutting the point list
at those drops gives one segment per laser, and the segment index is the ring, ``top_down``
(ring 0 = the highest laser = range-image row 0).

The order is accepted as native only when the evidence agrees: exactly ``n_beams`` segments, the
segments' median inclinations non-increasing (top laser first), and no backward azimuth step
inside a segment larger than :data:`MAX_BACKSTEP_RAD`. Otherwise (a shuffled, filtered, merged
or re-sorted cloud, a laser with no return at all) the caller falls back to binning by
inclination against the nominal beam table and says so: re-binning real returns moves some to
wrong rows (real lasers deviate from the nominal table), which is why the ring wins when it is
known (docs/lidar.md, "Range image").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synsimplex import libm

KITTI_N_LASERS = 64  # KITTI's Velodyne HDL-64E
MAX_BACKSTEP_RAD = math.radians(5.0)  # a laser's azimuth never runs back by more than this


@dataclass(frozen=True)
class RingRecovery:
    """Outcome of :func:`recover_rings_from_order`.

    Attributes:
        ring: (N,) int32 laser index, ``top_down`` (0 = highest laser), or None when the order is
            not native (then ``reason`` says why).
        n_segments: number of laser segments found from the azimuth wrap-arounds.
        reason: "" when recovered, else why the order was not accepted as native.
    """

    ring: np.ndarray | None
    n_segments: int
    reason: str


def _segment_starts(xyz: np.ndarray) -> np.ndarray:
    """Indices where a new laser segment starts: 0 and every azimuth drop of more than π."""
    az = np.mod(libm.atan2(xyz[:, 1].astype(np.float64), xyz[:, 0].astype(np.float64)), 2.0 * math.pi)
    step = np.diff(az)
    return np.r_[0, np.flatnonzero(step < -math.pi) + 1], step


def recover_rings_from_order(xyz: np.ndarray, n_beams: int = KITTI_N_LASERS) -> RingRecovery:
    """Laser index of each return from the native (laser by laser) point order (module docstring).

    Args:
        xyz: (N, 3) coordinates in file order (m). Non-finite rows break the order test.
        n_beams: the sensor's laser count (KITTI: 64).
    """
    xyz = np.asarray(xyz)
    n = xyz.shape[0]
    if n == 0 or not np.isfinite(xyz).all():
        return RingRecovery(None, 0, "empty cloud or non-finite coordinates")
    starts, step = _segment_starts(xyz)
    n_seg = int(starts.shape[0])
    if n_seg != n_beams:
        return RingRecovery(None, n_seg, f"{n_seg} azimuth wrap-around segments, not one per laser ({n_beams})")
    back = (step < -MAX_BACKSTEP_RAD) & (step >= -math.pi)
    if back.any():
        i = int(np.flatnonzero(back)[0])
        return RingRecovery(
            None, n_seg, f"azimuth runs back by {math.degrees(-step[i]):.1f} deg inside a laser at point {i + 1}"
        )
    ring = np.repeat(np.arange(n_seg, dtype=np.int32), np.diff(np.r_[starts, n]))
    inc = libm.atan2(xyz[:, 2].astype(np.float64), np.hypot(xyz[:, 0], xyz[:, 1]).astype(np.float64))
    med = np.array([np.median(inc[a:b]) for a, b in zip(starts, np.r_[starts[1:], n])])
    if (np.diff(med) > 0).any():
        k = int(np.flatnonzero(np.diff(med) > 0)[0])
        return RingRecovery(
            None, n_seg, f"segment {k + 1} lies above segment {k} (median inclination), not top laser first"
        )
    return RingRecovery(ring, n_seg, "")


__all__ = ["KITTI_N_LASERS", "MAX_BACKSTEP_RAD", "RingRecovery", "recover_rings_from_order"]
