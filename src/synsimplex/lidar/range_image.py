"""Spherical projection of a point cloud to a range image (docs/design.md §"LiDAR safety perception").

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
from functools import lru_cache
from typing import Literal

from synsimplex.jit import kernel
import numpy as np

from synsimplex import libm
from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.sensors import LidarSpec

DROP_KEYS = ("nonfinite", "too_close", "out_of_range", "off_beam", "bad_ring", "duplicate_cell")
MIN_VALID_RANGE_M = 1e-3  # a 0 range must stay the "empty" marker


@dataclass(frozen=True, eq=False)
class FrameDelta:
    """"This frame is ``base`` except possibly in ``columns``" (see :attr:`RangeImage.delta`).

    The claim is about the very arrays it was made for: it holds only while the frame still has
    the ``range_m`` and ``xyz`` arrays recorded here and they are read-only, as their producer
    leaves them (:meth:`holds_for`); a frame rebuilt around other arrays (``dataclasses.replace``)
    or made writable again loses it, and consumers then take the full path.

    Attributes:
        base: the frame this one was derived from (read-only arrays).
        columns: (K,) int64 sorted column indices that may differ from ``base``.
        range_m, xyz: the derived frame's own arrays the claim was made for.
    """

    base: "RangeImage"
    columns: np.ndarray
    range_m: np.ndarray
    xyz: np.ndarray

    def holds_for(self, frame: "RangeImage") -> bool:
        """True when ``frame`` is still the frame this delta describes (same read-only arrays)."""
        return (
            frame.range_m is self.range_m and frame.xyz is self.xyz
            and not self.range_m.flags.writeable and not self.xyz.flags.writeable
            and (frame.spec is self.base.spec or frame.spec == self.base.spec)  # (== compares every field)
        )


@dataclass(frozen=True, eq=False)
class RangeImage:
    """A (rows × cols) range image of one sweep.

    Attributes:
        range_m: (R, C) float32 3-D range of the nearest return per cell, m; 0 = empty.
        xyz: (R, C, 3) float32 sensor-frame coordinates of that return, m (0 where empty).
        point_index: (R, C) int32 index of that return in the source cloud; −1 = empty. A
            producer may pass instead a zero-argument function that returns it: it is then
            called on the first read (the ray-caster's organized frames, whose consumers in a
            closed loop rarely read the index; numbering a whole frame costs a pass over it).
        spec: the sensor geometry (rows = ``spec.beam_inclinations_rad``).
        dropped: point counts per drop reason (keys :data:`DROP_KEYS`).
        delta: set only by a frame's producer (the ray-caster's noise-free organized frames):
            this frame equals ``delta.base`` except possibly in ``delta.columns``, which lets
            the detector redo only those columns (:class:`FrameDelta`). ``None`` = no claim.
    """

    range_m: np.ndarray
    xyz: np.ndarray
    point_index: np.ndarray
    spec: LidarSpec
    dropped: dict[str, int] = field(default_factory=dict)
    delta: FrameDelta | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if callable(self.point_index):  # numbered on the first read (__getattr__)
            object.__setattr__(self, "_point_index_numbering", self.point_index)
            object.__delattr__(self, "point_index")

    def __getattr__(self, name: str):
        # reached only when the normal lookup fails: the first read of a point index passed as its numbering
        numbering = self.__dict__.get("_point_index_numbering") if name == "point_index" else None
        if numbering is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        index = numbering()
        object.__setattr__(self, "point_index", index)
        object.__setattr__(self, "_point_index_numbering", None)  # releases what the numbering held
        return index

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


def replaced_frame(frame: RangeImage, **changes) -> RangeImage:
    """``dataclasses.replace(frame, **changes)`` that leaves a point index not yet numbered (passed
    as its numbering, :class:`RangeImage`) pending in the new frame: ``replace`` reads every field,
    which would number a whole frame (a pass over its cells) that its consumers may never read."""
    from dataclasses import replace

    numbering = frame.__dict__.get("_point_index_numbering")
    if numbering is not None and "point_index" not in changes:
        changes["point_index"] = numbering
    return replace(frame, **changes)


#: a column guess is accepted when the point's bearing lies this far (rad) inside the guessed
#: column's wedge; every rounding error of the exact rule (atan2, mod 2π, scaling, the wedge test
#: itself) is below 1e-13 rad, so an accepted guess is the column atan2 gives
_WEDGE_MARGIN_RAD = 1e-9


@kernel
def _approx_azimuth(x, y):
    """atan2(y, x) mod 2π within 1e-5 rad (Abramowitz & Stegun 4.4.49 after octant reduction)."""
    ax = abs(x)
    ay = abs(y)
    if ax >= ay:
        t = ay / ax
    else:
        t = ax / ay
    t2 = t * t
    a = t * (0.9998660 + t2 * (-0.3302995 + t2 * (0.1801410 + t2 * (-0.0851330 + t2 * 0.0208351))))
    if ay > ax:
        a = 0.5 * math.pi - a
    if x < 0.0:
        a = math.pi - a
    if y < 0.0:
        a = 2.0 * math.pi - a
    return a


@kernel
def _project_kernel(xyz, ring, use_ring, ring_bottom_up, tan_mid, tan_top, tan_bottom, min_range, max_range,
                    col_edges, wedge_margin, rng, img, idx, counts):
    """Nearest return per (row, col), written into the output images ``rng`` (R, C) float32 and
    ``img`` (R, C, 3) float32 (zeros on entry), ``idx`` (R, C) int32 (−1 on entry) and the drop
    counts ``counts`` (6,) int64 (zeros on entry). The caller allocates them with numpy: four
    fewer array constructors for numba to compile on a cold start (docs/benchmarks.md).

    Without a ring the row is found on z/ρ against tan of the mid-angles between beams
    (``tan_mid``, descending; tan is monotonic, so this is the nearest beam in angle without an
    atan2 per point). With a ring the row is the ring (``ring_bottom_up``: n_rows − 1 − ring); a
    row outside [0, n_rows) is a bad ring.
    counts = [nonfinite, too_close, out_of_range, off_beam, bad_ring, duplicate_cell].

    The column is ⌊(atan2(y, x) mod 2π)·n_cols/2π⌋. To spare most atan2 calls, a guess from a
    1e-5 rad approximation is kept when the point lies strictly inside that column's wedge
    (between the unit vectors ``col_edges[c]`` and ``col_edges[c + 1]``, at angles c·2π/n_cols)
    by ``wedge_margin`` rad; only points that close to a column edge pay the exact atan2.
    """
    n_rows, n_cols = rng.shape
    two_pi = 2.0 * math.pi
    col_per_rad = n_cols / two_pi
    n_mid = tan_mid.shape[0]
    for i in range(xyz.shape[0]):
        x = np.float64(xyz[i, 0])
        y = np.float64(xyz[i, 1])
        z = np.float64(xyz[i, 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):  # math: no ufunc to type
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
            row = np.int64(ring[i])
            if ring_bottom_up:
                row = n_rows - 1 - row
            if row < 0 or row >= n_rows:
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
        col = -1
        if rho > 0.0 and n_cols >= 4:  # a wedge narrower than π: two cross products decide it
            g = int(_approx_azimuth(x, y) * col_per_rad)
            if g < 0:
                g = 0
            elif g >= n_cols:
                g = n_cols - 1
            m = wedge_margin * rho
            if (col_edges[g, 0] * y - col_edges[g, 1] * x > m
                    and x * col_edges[g + 1, 1] - y * col_edges[g + 1, 0] > m):
                col = g
        if col < 0:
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


@lru_cache(maxsize=16)
def _column_edges(n_cols: int) -> np.ndarray:
    """(n_cols + 1, 2) unit vectors at the column edges c·2π/n_cols (read-only, cached)."""
    ang = np.arange(n_cols + 1) * (2.0 * math.pi / n_cols)
    edges = np.column_stack([np.cos(ang), np.sin(ang)])
    edges.setflags(write=False)
    return edges


@lru_cache(maxsize=16)
def _beam_tables(incl_rad: tuple[float, ...]) -> tuple[np.ndarray, float, float]:
    """tan of the mid-angles between beams and of the outer limits (see :func:`project`; cached per beam table)."""
    incl = np.asarray(incl_rad, dtype=np.float64)
    half = 0.5 * math.pi
    top = min(incl[0] + 0.5 * (incl[0] - incl[1]), half)
    bottom = max(incl[-1] - 0.5 * (incl[-2] - incl[-1]), -half)
    tan_top = math.inf if top >= half else math.tan(top)
    tan_bottom = -math.inf if bottom <= -half else math.tan(bottom)
    tan_mid = libm.tan(0.5 * (incl[:-1] + incl[1:]))
    tan_mid.setflags(write=False)
    return tan_mid, float(tan_top), float(tan_bottom)


def column_of(xyz: np.ndarray, n_cols: int) -> np.ndarray:
    """Azimuth column of each point (same rule as :func:`project`): ⌊(atan2(y, x) mod 2π)·n_cols/2π⌋."""
    p = np.asarray(xyz, dtype=np.float64)
    az = libm.atan2(p[:, 1], p[:, 0])
    az = np.where(az < 0.0, az + 2.0 * math.pi, az)
    col = (az * (n_cols / (2.0 * math.pi))).astype(np.int64)
    return np.where(col >= n_cols, 0, col)


def _ring_indices(cloud: PointCloud, spec: LidarSpec, strict: bool, src: str) -> np.ndarray:
    """The cloud's ring indices as int32 for the kernel (empty without a ring field); with
    ``strict`` a ring outside the spec's beams is a :class:`PointCloudError` naming the point (else
    the kernel drops and counts it as ``bad_ring``)."""
    if cloud.ring is None:
        return np.zeros(0, dtype=np.int32)
    ring = np.ascontiguousarray(cloud.ring, dtype=np.int32)
    if strict and ring.size and int(ring.max()) >= spec.n_beams:  # one max() pass on the good path
        i = int(np.flatnonzero(ring >= spec.n_beams)[0])
        raise PointCloudError(f"{src}: ring index {int(ring[i])} at point {i} is outside the sensor spec "
                              f"{spec.name!r} (rings 0..{spec.n_beams - 1}); wrong --sensor?")
    return ring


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
    ring = _ring_indices(cloud, spec, on_bad_ring == "error", src)
    tan_mid, tan_top, tan_bottom = _beam_tables(tuple(spec.beam_inclinations_rad))
    n_cols = int(spec.n_cols)
    rng = np.zeros((n_beams, n_cols), dtype=np.float32)
    img = np.zeros((n_beams, n_cols, 3), dtype=np.float32)
    idx = np.full((n_beams, n_cols), -1, dtype=np.int32)
    counts = np.zeros(len(DROP_KEYS), dtype=np.int64)
    _project_kernel(cloud.xyz, ring, cloud.ring is not None, cloud.ring_order == "bottom_up", tan_mid, tan_top,
                    tan_bottom, max(float(spec.min_range_m), MIN_VALID_RANGE_M), float(spec.max_range_m),
                    _column_edges(n_cols), _WEDGE_MARGIN_RAD, rng, img, idx, counts)
    dropped = {k: int(v) for k, v in zip(DROP_KEYS, counts)}
    return RangeImage(range_m=rng, xyz=img, point_index=idx, spec=spec, dropped=dropped)


__all__ = [
    "DROP_KEYS", "FrameDelta", "RangeImage", "column_of", "image_neighbour", "pixel_of", "project", "unvisited_neighbour",
]


@kernel(inline="always")
def image_neighbour(r: int, c: int, k: int, n_cols: int) -> tuple[int, int]:
    """The k-th 4-neighbour (k = 0 up, 1 down, 2 left, 3 right) of pixel (r, c); columns wrap
    around in azimuth, rows do not (the caller checks 0 <= row < n_rows)."""
    if k == 0:
        return r - 1, c
    if k == 1:
        return r + 1, c
    if k == 2:
        return r, (c - 1 if c > 0 else n_cols - 1)
    return r, (c + 1 if c < n_cols - 1 else 0)


@kernel(inline="always")
def unvisited_neighbour(r: int, c: int, k: int, mark: np.ndarray, range_m: np.ndarray) -> tuple[int, int, bool]:
    """The k-th 4-neighbour (rr, cc) of pixel (r, c) (:func:`image_neighbour`) and whether a
    breadth-first search over the image should look at it: inside the image, not yet marked
    (``mark[rr, cc] == 0``) and holding a return (not ``range_m[rr, cc] <= 0``). The one
    neighbour step of the depth clustering's and the smoothed ground's searches."""
    rr, cc = image_neighbour(r, c, k, mark.shape[1])
    if rr < 0 or rr >= mark.shape[0]:
        return rr, cc, False
    return rr, cc, mark[rr, cc] == 0 and not range_m[rr, cc] <= 0.0


@kernel(inline="always")
def pixel_of(p: int, n_cols: int) -> tuple[int, int]:
    """The pixel (row, col) of the row-major flat index ``p`` >= 0 (a breadth-first search's queue
    entry) in an image of ``n_cols`` columns."""
    r = p // n_cols
    return r, p - r * n_cols
