"""Spherical projection of a point cloud to a range image (DESIGN.md §"LiDAR safety perception").

Layout:
  * **rows** = beams ordered by inclination, row 0 = highest beam (``LidarSpec.beam_inclinations_rad``
    order). With a ring index the row is the ring (``top_down``) or ``n_beams − 1 − ring``
    (``bottom_up``, nuScenes). Without one, the row is the beam whose inclination is nearest to
    the point's ``atan2(z, hypot(x, y))``; a point farther than half the spacing of the outermost
    beam pair above the top beam or below the bottom beam is dropped (``"off_beam"``). Ties between
    two beams go to the upper beam.
  * **columns** = azimuth bins over 360°: ``az = atan2(y, x) mod 2π`` (from +x, counter-clockwise
    about +z); column ``c`` covers ``[c, c+1)·2π/n_cols``. The ray-caster (``raycast.py``) uses the
    same convention. For nuScenes' file frame (x right, y forward) column 0 therefore points right;
    the algorithms are invariant to the azimuth origin.
  * **cell value** = the nearest return (3-D range, m); empty cells hold 0 and point_index −1.

Drops (counted in :attr:`RangeImage.dropped`, never silent):

====================  =========================================================================
``nonfinite``         any coordinate NaN or ±inf (organized clouds' "no return")
``too_close``         3-D range < ``spec.min_range_m`` (ego body), or < 1 mm (0 must stay "empty")
``out_of_range``      3-D range > ``spec.max_range_m``
``off_beam``          no ring, and the inclination lies outside the beam table (see above)
``bad_ring``          ring ≥ ``spec.n_beams`` — only with ``on_bad_ring="drop"``; the default
                      raises :class:`~synsimplex.lidar.io.PointCloudError` (a ring outside the spec
                      means the wrong sensor spec, so every row would be suspect)
``duplicate_cell``    a farther (or equally far, later) return in an occupied cell
====================  =========================================================================

An empty cloud raises :class:`~synsimplex.lidar.io.PointCloudError` (a sensor that returns
nothing has failed; the caller decides how to fail safe).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numba
import numpy as np

from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.sensors import LidarSpec

DROP_KEYS = ("nonfinite", "too_close", "out_of_range", "off_beam", "bad_ring", "duplicate_cell")
_MIN_VALID_RANGE_M = 1e-3  # a 0 range must stay the "empty" marker


@dataclass(frozen=True, eq=False)
class RangeImage:
    """A (rows × cols) range image of one sweep.

    Attributes:
        range_m: (R, C) float32 3-D range of the nearest return per cell, m; 0 = empty.
        xyz: (R, C, 3) float32 sensor-frame coordinates of that return, m (0 where empty).
        point_index: (R, C) int32 index of that return in the source cloud; −1 = empty.
        spec: the sensor geometry (rows = ``spec.beam_inclinations_rad``).
        dropped: point counts per drop reason (keys :data:`DROP_KEYS`).
    """

    range_m: np.ndarray
    xyz: np.ndarray
    point_index: np.ndarray
    spec: LidarSpec
    dropped: dict[str, int] = field(default_factory=dict)

    @property
    def valid(self) -> np.ndarray:
        """(R, C) bool, True where the cell holds a return."""
        return self.range_m > 0

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.range_m.shape[0]), int(self.range_m.shape[1]))

    @property
    def n_valid(self) -> int:
        """Number of occupied cells."""
        return int(np.count_nonzero(self.range_m))


@numba.njit(cache=True)
def _project_kernel(xyz, rows_from_ring, use_ring, tan_mid, tan_top, tan_bottom, n_rows, n_cols, min_range, max_range):
    """Nearest return per (row, col). Returns range, xyz, point_index images and drop counts.

    Without a ring the row is found on z/ρ against tan of the mid-angles between beams
    (``tan_mid``, descending; tan is monotonic, so this is the nearest beam in angle without an
    atan2 per point). counts = [nonfinite, too_close, out_of_range, off_beam, bad_ring, duplicate_cell].
    """
    rng = np.zeros((n_rows, n_cols), dtype=np.float32)
    img = np.zeros((n_rows, n_cols, 3), dtype=np.float32)
    idx = np.full((n_rows, n_cols), -1, dtype=np.int32)
    counts = np.zeros(6, dtype=np.int64)
    two_pi = 2.0 * math.pi
    col_per_rad = n_cols / two_pi
    n_mid = tan_mid.shape[0]
    for i in range(xyz.shape[0]):
        x = np.float64(xyz[i, 0])
        y = np.float64(xyz[i, 1])
        z = np.float64(xyz[i, 2])
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            counts[0] += 1
            continue
        rho = math.sqrt(x * x + y * y)
        r3 = math.sqrt(rho * rho + z * z)
        if r3 < min_range:
            counts[1] += 1
            continue
        if r3 > max_range:
            counts[2] += 1
            continue
        if use_ring:
            row = rows_from_ring[i]
            if row < 0:
                counts[4] += 1
                continue
        else:
            if rho == 0.0:  # straight up or down: outside every beam table (|beam| < 90°)
                counts[3] += 1
                continue
            ratio = z / rho  # tan(inclination)
            if ratio > tan_top or ratio < tan_bottom:
                counts[3] += 1
                continue
            # row = #{k : ratio < tan_mid[k]} (ties, ratio == tan_mid[k], go to the upper beam k)
            lo = 0
            hi = n_mid
            while lo < hi:
                mid = (lo + hi) // 2
                if ratio < tan_mid[mid]:
                    lo = mid + 1
                else:
                    hi = mid
            row = lo
        az = math.atan2(y, x)
        if az < 0.0:
            az += two_pi
        col = int(az * col_per_rad)
        if col >= n_cols:  # az rounded up to 2π ≡ 0
            col = 0
        if idx[row, col] >= 0:
            counts[5] += 1
            if r3 >= rng[row, col]:
                continue
        rng[row, col] = np.float32(r3)
        img[row, col, 0] = xyz[i, 0]
        img[row, col, 1] = xyz[i, 1]
        img[row, col, 2] = xyz[i, 2]
        idx[row, col] = i
    return rng, img, idx, counts


def column_of(xyz: np.ndarray, n_cols: int) -> np.ndarray:
    """Azimuth column of each point (same rule as :func:`project`): ⌊(atan2(y, x) mod 2π)·n_cols/2π⌋."""
    p = np.asarray(xyz, dtype=np.float64)
    az = np.arctan2(p[:, 1], p[:, 0])
    az = np.where(az < 0.0, az + 2.0 * math.pi, az)
    col = (az * (n_cols / (2.0 * math.pi))).astype(np.int64)
    return np.where(col >= n_cols, 0, col)


def project(
    cloud: PointCloud,
    spec: LidarSpec,
    *,
    on_bad_ring: Literal["error", "drop"] = "error",
) -> RangeImage:
    """Project a cloud to the spec's range image, keeping the nearest return per cell.

    Args:
        cloud: the sweep (sensor frame, m). Uses ``cloud.ring`` when present.
        spec: beam table, columns and range limits.
        on_bad_ring: ``"error"`` (default) raises :class:`PointCloudError` when a ring index is
            outside ``[0, spec.n_beams)``; ``"drop"`` drops and counts those points (``bad_ring``).

    Returns:
        A :class:`RangeImage`; ``dropped`` counts every point that is not in the image.
    """
    if not isinstance(cloud, PointCloud):
        raise PointCloudError(f"project() needs a PointCloud, got {type(cloud).__name__}")
    if not isinstance(spec, LidarSpec):
        raise PointCloudError(f"project() needs a LidarSpec, got {type(spec).__name__}")
    if on_bad_ring not in ("error", "drop"):
        raise PointCloudError(f"on_bad_ring must be 'error' or 'drop', got {on_bad_ring!r}")
    src = cloud.source or "PointCloud"
    if len(cloud) == 0:
        raise PointCloudError(f"{src}: the point cloud is empty (0 points); nothing to project")
    n_beams = spec.n_beams
    incl = spec.inclinations
    use_ring = cloud.ring is not None
    if use_ring:
        ring = cloud.ring
        bad = ring >= n_beams
        if bad.any():
            if on_bad_ring == "error":
                i = int(np.flatnonzero(bad)[0])
                raise PointCloudError(
                    f"{src}: ring index {int(ring[i])} at point {i} is outside the sensor spec "
                    f"{spec.name!r} (rings 0..{n_beams - 1}); wrong --sensor?"
                )
        rows = (n_beams - 1 - ring) if cloud.ring_order == "bottom_up" else ring.copy()
        rows = np.where(bad, -1, rows).astype(np.int32)
    else:
        rows = np.zeros(0, dtype=np.int32)
    half = 0.5 * math.pi
    top = min(incl[0] + 0.5 * (incl[0] - incl[1]), half)
    bottom = max(incl[-1] - 0.5 * (incl[-2] - incl[-1]), -half)
    tan_top = math.inf if top >= half else math.tan(top)
    tan_bottom = -math.inf if bottom <= -half else math.tan(bottom)
    tan_mid = np.tan(0.5 * (incl[:-1] + incl[1:]))
    rng, img, idx, counts = _project_kernel(
        cloud.xyz,
        rows,
        use_ring,
        tan_mid,
        tan_top,
        tan_bottom,
        n_beams,
        spec.n_cols,
        max(float(spec.min_range_m), _MIN_VALID_RANGE_M),
        float(spec.max_range_m),
    )
    dropped = {k: int(v) for k, v in zip(DROP_KEYS, counts)}
    return RangeImage(range_m=rng, xyz=img, point_index=idx, spec=spec, dropped=dropped)


__all__ = ["DROP_KEYS", "RangeImage", "column_of", "project"]
