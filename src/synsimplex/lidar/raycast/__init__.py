"""Simulated LiDAR: exact beams of a :class:`LidarSpec` against a flat ground plane and oriented boxes.

docs/design.md §"LiDAR safety perception" ("Simulated LiDAR"); the detectability analysis
(:mod:`synsimplex.lidar.detectability`) is checked against this ray-caster.

Geometry (sensor frame: origin at the sensor, x forward, y left, z up, metres):

* ray (r, c) leaves the origin with inclination ``spec.beam_inclinations_rad[r]`` (row 0 = top
  beam) and azimuth ``(c + 0.5) · 2π / n_cols`` measured counter-clockwise from +x — the same
  convention as the range-image projection (azimuth = atan2(y, x) mod 2π), so a simulated point
  lands back in its own cell;
* the ground is the plane z = −mount_height_m (only rays pointing down hit it);
* a :class:`Box` is an oriented cuboid: centre, size (length along its own x, width, height),
  yaw about +z. Its bottom may float above the ground (the ground-clearance "gap" case);
* every ray keeps its nearest hit (boxes occlude the ground and each other); hits outside
  [min_range_m, max_range_m] (slant range) give no return.

Optional Gaussian range noise (σ, m) and dropout (probability per return) use the caller's
``numpy.random.Generator``; without noise the output is exact to float32 rounding.

The kernel is a numba loop over rays × boxes (slab intersection; per column only the boxes whose
footprint's bearings cover its azimuth); there is no Python loop over rays.

Where it lives (the ``lidar/raycast/`` package; the old module paths ``lidar.raycast_kernels`` and
``lidar.raycast_noise`` are the same module objects): the kernels in ``raycast.kernels`` (a noise-free
frame's one-call cast on reused arrays in ``raycast.frame_kernels``), the bounded-error model in ``raycast.noise``; this package module holds the public API (cast, simulate, simulate_range_image) and the organized-frame
buffer pool (kept here: its reuse test switches ``_CAN_REUSE`` on this module).
"""

from __future__ import annotations

import math
import sys
import threading
from dataclasses import dataclass
from functools import lru_cache, partial
from typing import Any, Sequence

from synsimplex.jit import kernel
import numpy as np

from synsimplex.lidar.boxes import Box, RaycastError, boxes_in_sensor_frame, facing_box, ground_box, pack_around
from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.raycast.kernels import (  # noqa: F401 - kernels re-exported for the tests
    CELL_EMPTY, CELL_RETURN, CELL_TOO_CLOSE, CELL_TOO_FAR, _NO_ID, _NO_RANGE, _box_table, _cast_kernel, _cast_rays,
    _changed_counts, _column_trig, _column_trig_kernel, _direction_factors, _directions, _gather_kernel,
    _image_cell, _image_kernel, _number_returns,
)
from synsimplex.lidar.raycast.frame_kernels import _frame_cast_kernel, _restore_columns  # noqa: F401
from synsimplex.lidar.raycast.noise import with_bounded_range_noise
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_finite_real

#: hit code of a ground return in :class:`RayCast.hit_id` (boxes are 0, 1, …; no return = -1)
GROUND_HIT = -2
NO_HIT = -1


def beam_directions(spec: LidarSpec) -> np.ndarray:
    """Unit direction of every ray, shape (n_beams, n_cols, 3), float64 (read-only, cached).

    Row r has inclination ``spec.beam_inclinations_rad[r]``; column c has azimuth
    ``(c + 0.5) · 2π / n_cols`` (counter-clockwise from +x).
    """
    return _directions(spec.beam_inclinations_rad, int(spec.n_cols))


@dataclass(frozen=True)
class RayCast:
    """Exact ray-cast result in range-image layout (rows = beams top-down, columns = azimuth bins).

    Attributes:
        range_m: (R, C) float64 slant range of the nearest hit, m (0 = no return; noise and
            dropout applied when asked).
        hit_id: (R, C) int32: index of the box hit, ``GROUND_HIT`` (-2) for the ground,
            ``NO_HIT`` (-1) for no return (also for dropped returns).
        xyz: (R, C, 3) float64 hit points in the sensor frame, m (0 where no return).
    """

    range_m: np.ndarray
    hit_id: np.ndarray
    xyz: np.ndarray


def _boxes_array(boxes: Sequence[Box]) -> np.ndarray:
    if isinstance(boxes, Box):
        boxes = [boxes]
    arr = np.zeros((len(boxes), 7), dtype=np.float64)
    for i, b in enumerate(boxes):
        if not isinstance(b, Box):
            raise RaycastError(f"boxes[{i}] must be a Box, got {type(b).__name__}")
        arr[i, :3] = b.center_xyz
        arr[i, 3:6] = b.size_xyz
        arr[i, 6] = b.yaw_rad
    return arr


def cast(
    spec: LidarSpec,
    boxes: Sequence[Box] = (),
    *,
    noise_std_m: float = 0.0,
    dropout: float = 0.0,
    rng: np.random.Generator | None = None,
    ground: bool = True,
) -> RayCast:
    """Cast every ray of ``spec`` against the ground plane and ``boxes`` (sensor frame).

    Args:
        spec: the sensor (beams, columns, mount height, min/max range).
        boxes: obstacles in the sensor frame.
        noise_std_m: standard deviation of additive Gaussian range noise, m (>= 0). Noisy ranges
            outside [min_range_m, max_range_m] are dropped.
        dropout: probability that a return is lost, in [0, 1).
        rng: random generator for noise and dropout (required when either is non-zero, so that
            runs are reproducible).
        ground: include the ground plane z = −mount_height_m.
    """
    _check_cast_args(spec, noise_std_m, dropout, rng)
    rng_out, ids = _cast_ranges(spec, boxes, noise_std_m, dropout, rng, ground)
    xyz = beam_directions(spec) * rng_out[..., None]
    return RayCast(range_m=rng_out, hit_id=ids, xyz=xyz)


def _check_cast_args(spec: Any, noise_std_m: Any, dropout: Any, rng: Any) -> None:
    if not isinstance(spec, LidarSpec):
        raise RaycastError(f"spec must be a LidarSpec, got {type(spec).__name__}")
    for name, v, hi in (("noise_std_m", noise_std_m, math.inf), ("dropout", dropout, 1.0)):
        if not is_finite_real(v):
            raise RaycastError(f"{name} must be a finite number, got {v!r}")
        if v < 0 or v >= hi:
            raise RaycastError(f"{name} must be in [0, {hi}), got {v!r}")
    if (noise_std_m > 0 or dropout > 0) and not isinstance(rng, np.random.Generator):
        raise RaycastError(
            f"rng must be a numpy.random.Generator when noise_std_m or dropout is set, got {type(rng).__name__}"
        )


def _cast_ranges(
    spec: LidarSpec, boxes: Sequence[Box], noise_std_m: float, dropout: float, rng: Any, ground: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Range and hit-id images of :func:`cast` (arguments already validated)."""
    box_arr = _boxes_array(boxes)
    rows, cols = spec.shape
    rng_out = np.zeros((rows, cols), dtype=np.float64)
    ids = np.full((rows, cols), NO_HIT, dtype=np.int32)
    _cast_kernel(
        spec.inclinations,
        int(cols),
        box_arr,
        float(spec.mount_height_m),
        bool(ground),
        float(spec.min_range_m),
        float(spec.max_range_m),
        rng_out,
        ids,
    )
    if noise_std_m > 0 or dropout > 0:
        hit = ids != NO_HIT
        if noise_std_m > 0:
            rng_out = np.where(hit, rng_out + rng.normal(0.0, noise_std_m, size=rng_out.shape), 0.0)
            out_of_range = hit & ((rng_out < spec.min_range_m) | (rng_out > spec.max_range_m))
            hit &= ~out_of_range
        if dropout > 0:
            hit &= rng.random(size=rng_out.shape) >= dropout
        rng_out = np.where(hit, rng_out, 0.0)
        ids = np.where(hit, ids, NO_HIT).astype(np.int32)
    return rng_out, ids


def simulate(
    spec: LidarSpec,
    boxes: Sequence[Box] = (),
    *,
    noise_std_m: float = 0.0,
    dropout: float = 0.0,
    rng: np.random.Generator | None = None,
    ground: bool = True,
) -> PointCloud:
    """Simulated sweep as a :class:`PointCloud` (only returns; ring = range-image row, ``top_down``).

    Points are ordered row by row (top beam first), then by column. Arguments as :func:`cast`.
    """
    # validation as cast(); then the returns straight from the range image (no (R, C, 3) image)
    _check_cast_args(spec, noise_std_m, dropout, rng)
    rng_out, ids = _cast_ranges(spec, boxes, noise_std_m, dropout, rng, ground)
    xyz, rows = _gather_kernel(rng_out, ids, beam_directions(spec), NO_HIT)
    return PointCloud(xyz=xyz, intensity=None, ring=rows, ring_order="top_down", source=f"raycast:{spec.name}")


def cast_to_cloud(rc: RayCast, spec: LidarSpec) -> PointCloud:
    """The returns of a :class:`RayCast` as a point cloud (ring = row, ``top_down``)."""
    rows, cols = np.nonzero(rc.hit_id != NO_HIT)
    xyz = rc.xyz[rows, cols].astype(np.float32)
    return PointCloud(
        xyz=xyz,
        intensity=None,
        ring=rows.astype(np.int32),
        ring_order="top_down",
        source=f"raycast:{spec.name}",
    )


def _frame_constants(spec: LidarSpec) -> tuple[tuple[np.ndarray, ...], tuple[float, float]]:
    """Direction factors and the projection's range limits (m) of a sensor's organized frame."""
    from synsimplex.lidar.range_image import MIN_VALID_RANGE_M

    factors = _direction_factors(spec.beam_inclinations_rad, int(spec.n_cols))
    return factors, (max(float(spec.min_range_m), MIN_VALID_RANGE_M), float(spec.max_range_m))


def _cast_frame(spec: LidarSpec, box_arr: np.ndarray, ground: bool, rng_img: np.ndarray, xyz: np.ndarray,
                outcome: np.ndarray, *, only_box_columns: bool, constants: tuple | None = None) -> np.ndarray:
    """Noise-free cast straight into an organized frame's arrays (see :func:`_cast_kernel`);
    returns the cast columns and the rows written in each (see :func:`_cast_rays`). ``constants``:
    :func:`_frame_cast_constants` of (spec, ground), if at hand."""
    incl, n_cols, mount, ground, min_r, max_r, factors, limits, trig = constants or _frame_cast_constants(spec, ground)
    return _cast_rays(incl, n_cols, box_arr, mount, ground, min_r, max_r, _NO_RANGE, _NO_ID,
                      True, factors, limits, rng_img, xyz, outcome, only_box_columns, trig)


def _frame_cast(base_range: np.ndarray, base_xyz: np.ndarray, base_outcome: np.ndarray, restore_columns: np.ndarray,
                restore_written: np.ndarray, box_arr: np.ndarray, rng_img: np.ndarray, xyz: np.ndarray,
                outcome: np.ndarray, constants: tuple) -> tuple:
    """:func:`_frame_cast_kernel` with the sensor's constant cast arguments (:func:`_frame_cast_constants`)
    spread: (cast columns, rows written, change of returns, too close, too far)."""
    incl, n_cols, mount, ground, min_r, max_r, factors, limits, trig = constants
    return _frame_cast_kernel(base_range, base_xyz, base_outcome, restore_columns, restore_written, incl, n_cols,
                              box_arr, mount, ground, min_r, max_r, factors, limits, rng_img, xyz, outcome, trig)


def _frame_cast_constants(spec: LidarSpec, ground: bool) -> tuple:
    """The arguments of a sensor's organized-frame cast that do not change from frame to frame
    (all but the boxes, the frame's arrays and ``only_box_columns``), in :func:`_cast_frame` order."""
    factors, limits = _frame_constants(spec)
    return (spec.inclinations, int(spec.n_cols), float(spec.mount_height_m), bool(ground),
            float(spec.min_range_m), float(spec.max_range_m), factors, limits, _column_trig(int(spec.n_cols)))


@dataclass(frozen=True, eq=False)
class _FrameSetup:
    """What every noise-free organized frame of one (sensor, ground) starts from: the box-free
    frame (:func:`_empty_scene_frame`: frame, cell outcomes, counts), the constant cast arguments
    (:func:`_frame_cast_constants`) and the drop counts' keys; looked up once per frame by the
    spec's identity (:func:`_frame_setup`), not by hashing its beam table."""

    base: Any
    base_outcome: np.ndarray
    base_counts: tuple
    constants: tuple
    drop_keys: tuple


@lru_cache(maxsize=16)
def _frame_setup_cached(spec: LidarSpec, ground: bool) -> _FrameSetup:
    from synsimplex.lidar.range_image import DROP_KEYS

    base, outcome, counts = _empty_scene_frame(spec, ground)
    return _FrameSetup(base, outcome, tuple(int(v) for v in counts), _frame_cast_constants(spec, ground), DROP_KEYS)


#: (spec, ground, setup) of the last :func:`_frame_setup` (a spec is frozen: the same object, the same setup)
_last_setup: tuple | None = None


def _frame_setup(spec: LidarSpec, ground: bool) -> _FrameSetup:
    """:func:`_frame_setup_cached`, remembered for the last spec object (a campaign casts one sensor)."""
    global _last_setup
    last = _last_setup
    if last is not None and last[0] is spec and last[1] == ground:
        return last[2]
    setup = _frame_setup_cached(spec, ground)
    _last_setup = (spec, ground, setup)
    return setup


@lru_cache(maxsize=16)
def _empty_scene_frame(spec: LidarSpec, ground: bool):
    """The organized frame of the sweep without boxes (read-only arrays, cached per sensor), its
    cell outcomes and its counts (returns, too close, too far): the noise-free frame is the
    sensor-frame ground returns, the same for every pose, so a frame with boxes only casts the
    columns they may cross on this frame (:func:`_frame_buffers`)."""
    from synsimplex.lidar.range_image import RangeImage

    rows, cols = spec.shape
    rng_img = np.empty((rows, cols), dtype=np.float32)
    xyz = np.empty((rows, cols, 3), dtype=np.float32)
    outcome = np.empty((rows, cols), dtype=np.int8)
    _cast_frame(spec, np.zeros((0, 7)), ground, rng_img, xyz, outcome, only_box_columns=False)
    idx = np.empty(spec.shape, dtype=np.int32)
    counts = _number_returns(outcome, idx)
    for a in (rng_img, xyz, outcome, idx):
        a.setflags(write=False)
    return RangeImage(range_m=rng_img, xyz=xyz, point_index=idx, spec=spec,
                      dropped=_frame_dropped(counts[1], counts[2])), outcome, counts


def _numbered_returns(outcome: np.ndarray) -> np.ndarray:
    """The read-only point index of an organized frame from its cell outcomes (:func:`_number_returns`):
    a noise-free frame's ``point_index``, numbered when first read (``RangeImage.point_index``)."""
    idx = np.empty(outcome.shape, dtype=np.int32)
    _number_returns(outcome, idx)
    idx.setflags(write=False)
    return idx


def _counts_after(base_counts: tuple, base_outcome: np.ndarray, outcome: np.ndarray, columns: np.ndarray,
                  written: np.ndarray) -> tuple[int, int, int]:
    """(returns, too close, too far) of a frame that equals the box-free frame (counts
    ``base_counts``) outside the cells its cast wrote (``columns``, ``written``: :func:`_cast_rays`):
    the base's counts with those cells' own swapped in (what :func:`_frame_cast_kernel` adds to
    the base's counts inside its call, from the same :func:`_changed_counts`)."""
    if not len(columns):
        return base_counts
    (b0, b1, b2), (d0, d1, d2) = base_counts, _changed_counts(base_outcome, outcome, columns, written)
    return b0 + d0, b1 + d1, b2 + d2


def _frame_dropped(too_close: int, too_far: int, keys: tuple | None = None) -> dict[str, int]:
    """An organized frame's drop counts (``RangeImage.dropped``, ``keys`` = its DROP_KEYS if at
    hand): only the range limits drop."""
    if keys is None:
        from synsimplex.lidar.range_image import DROP_KEYS as keys

    dropped = dict.fromkeys(keys, 0)
    dropped["too_close"], dropped["out_of_range"] = int(too_close), int(too_far)
    return dropped


#: per thread, the arrays of the last noise-free organized frame per (sensor, ground) and the
#: columns it changed (see :func:`_frame_buffers`)
_FRAME_POOL = threading.local()
#: reference counts are exact only on CPython with the GIL; elsewhere frames are never reused
_CAN_REUSE = sys.implementation.name == "cpython" and getattr(sys, "_is_gil_enabled", lambda: True)()


def _frame_buffers(setup: _FrameSetup):
    """Writable range, xyz and outcome arrays for a new noise-free frame, and the cells in them
    that still differ from the box-free frame (columns, rows written: :func:`_cast_rays`), which
    the frame's cast puts back first (:func:`_frame_cast`): those of an earlier frame of this
    sensor once nothing else refers to them any more (the frame, its views, its detection and
    its point-index numbering gone: then the pool's reference is the only one left), else fresh
    copies of the box-free frame (nothing to put back). A few frames are kept per sensor: a frame
    delivered one tick late (``sim.frame_delivery_delay_s``) is still held when the next one is cast."""
    pool = getattr(_FRAME_POOL, "frames", None)
    entries = pool.get(setup) if pool else None
    for i, entry in enumerate(entries or ()):
        # (getrefcount of entry[i]: the tuple's reference + the call's argument = 2 when unshared)
        if (_CAN_REUSE and sys.getrefcount(entry[0]) == 2 and sys.getrefcount(entry[1]) == 2
                and sys.getrefcount(entry[2]) == 2):
            del entries[i]
            rng_img, xyz, outcome, columns, written = entry
            for a in (rng_img, xyz, outcome):
                a.setflags(write=True)
            return rng_img, xyz, outcome, columns, written
    base = setup.base
    return base.range_m.copy(), base.xyz.copy(), setup.base_outcome.copy(), _NO_COLUMNS, _NO_WRITTEN


#: "no cells to put back" (a fresh copy of the box-free frame; no box cast)
_NO_COLUMNS = np.zeros(0, dtype=np.int64)
_NO_WRITTEN = np.zeros((0, 2), dtype=np.int64)


#: frames kept per (sensor, ground) in the pool
_FRAMES_PER_SENSOR = 3


def _keep_frame_buffers(setup: _FrameSetup, arrays: tuple) -> None:
    """Hand a new frame's arrays (and the cells its cast wrote) to the pool (a few sensors per thread)."""
    pool = getattr(_FRAME_POOL, "frames", None)
    if pool is None:
        pool = _FRAME_POOL.frames = {}
    entries = pool.get(setup)
    if entries is None:
        if len(pool) >= 4:
            pool.clear()
        entries = pool[setup] = []
    entries.append(arrays)
    if len(entries) > _FRAMES_PER_SENSOR:
        del entries[0]


def simulate_range_image(
    spec: LidarSpec,
    boxes: Sequence[Box] = (),
    *,
    noise_std_m: float = 0.0,
    dropout: float = 0.0,
    rng: np.random.Generator | None = None,
    ground: bool = True,
):
    """Simulated sweep as an organized frame: a :class:`~synsimplex.lidar.range_image.RangeImage`.

    Identical, array for array, to ``project(simulate(...), spec)`` with the same ``rng`` state
    (tested), without building the point list and projecting it back: every ray is cast at its
    column's centre, so its return lands in its own ray's cell, and the cell values are computed
    from the same float32 points with the same range limits as :func:`project`. This is the
    frame an organized driver (ring and azimuth index per return) hands the detector.
    Arguments as :func:`cast`.
    """
    _check_cast_args(spec, noise_std_m, dropout, rng)
    if not (noise_std_m > 0 or dropout > 0):  # noise-free: the cast writes the frame itself (_box_frame)
        return _box_frame(spec, _boxes_array(boxes), bool(ground))
    # cast, perturb the ranges, then lay out the frame
    rng_out, ids = _cast_ranges(spec, boxes, noise_std_m, dropout, rng, ground)
    factors, limits = _frame_constants(spec)
    rng_img, xyz, idx, n_returns, too_close, too_far = _image_kernel(rng_out, ids, *factors, NO_HIT, *limits)
    return _checked_frame(spec, rng_img, xyz, idx, n_returns, too_close, too_far, None, None)


def simulate_box_array_frame(spec: LidarSpec, box_arr: np.ndarray, *, ground: bool = True):
    """:func:`simulate_range_image` of ``spec`` without noise, the boxes given as a (B, 7) float64
    array of rows cx, cy, cz, length, width, height, yaw (m, rad; sensor frame, as
    :class:`Box`) instead of Box objects: the same frame, array for array (tested), for a
    simulator that holds its obstacles as numbers already (sim/world.py, every frame).
    RaycastError for another shape, a non-finite value or a size <= 0 m (what a Box refuses)."""
    if not isinstance(spec, LidarSpec):
        raise RaycastError(f"spec must be a LidarSpec, got {type(spec).__name__}")
    if (not isinstance(box_arr, np.ndarray) or box_arr.dtype != np.float64 or box_arr.ndim != 2
            or box_arr.shape[1] != 7):
        raise RaycastError(f"box_arr must be a (B, 7) float64 array, got {getattr(box_arr, 'shape', box_arr)!r}")
    rows = box_arr.tolist()  # (a few boxes: plain floats check faster than numpy's reductions)
    if not all(math.isfinite(v) for row in rows for v in row) or not all(v > 0.0 for row in rows for v in row[3:6]):
        raise RaycastError(f"box_arr must be finite with sizes > 0 m, got {rows!r}")
    return _box_frame(spec, box_arr, bool(ground))


def _box_frame(spec: LidarSpec, box_arr: np.ndarray, ground: bool):
    """The noise-free organized frame of the boxes ``box_arr`` (:func:`_boxes_array` rows), cast on
    the box-free frame's arrays (:func:`_frame_buffers`)."""
    from synsimplex.lidar.range_image import FrameDelta

    setup = _frame_setup(spec, ground)
    rng_img, xyz, outcome, *restore = _frame_buffers(setup)
    # one kernel call: the earlier frame's cells put back, the cells of rays that meet a box
    # cast, the counts' change (as _counts_after: tested)
    columns, written, d_returns, d_close, d_far = _frame_cast(
        setup.base.range_m, setup.base.xyz, setup.base_outcome, *restore, box_arr, rng_img, xyz, outcome,
        setup.constants)
    (b_returns, b_close, b_far) = setup.base_counts
    # read-only, so that the delta claim below keeps holding (FrameDelta.holds_for) and the
    # outcomes stay those of this frame until its point index is numbered
    for a in (rng_img, xyz, outcome):
        a.setflags(write=False)
    _keep_frame_buffers(setup, (rng_img, xyz, outcome, columns, written))
    idx = partial(_numbered_returns, outcome)  # numbered when first read (most consumers never do)
    return _checked_frame(spec, rng_img, xyz, idx, b_returns + d_returns, b_close + d_close, b_far + d_far,
                          setup.drop_keys, FrameDelta(setup.base, columns, rng_img, xyz))


def _checked_frame(spec: LidarSpec, rng_img, xyz, idx, n_returns: int, too_close: int, too_far: int,
                   drop_keys: tuple | None, delta):
    """The :class:`RangeImage` of a cast frame; PointCloudError when it has no return."""
    from synsimplex.lidar.range_image import RangeImage

    if n_returns == 0:  # as project() does for an empty cloud: a sensor that returns nothing has failed
        raise PointCloudError(f"raycast:{spec.name}: the point cloud is empty (0 points); nothing to project")
    return RangeImage(range_m=rng_img, xyz=xyz, point_index=idx, spec=spec,
                      dropped=_frame_dropped(too_close, too_far, drop_keys), delta=delta)


__all__ = [
    "Box",
    "GROUND_HIT",
    "NO_HIT",
    "RayCast",
    "RaycastError",
    "beam_directions",
    "boxes_in_sensor_frame",
    "cast",
    "cast_to_cloud",
    "facing_box",
    "ground_box",
    "pack_around",
    "simulate",
    "simulate_box_array_frame",
    "simulate_range_image",
]
