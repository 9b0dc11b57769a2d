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
"""

from __future__ import annotations

import math
import sys
import threading
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Sequence

from synsimplex.jit import kernel
import numpy as np

from synsimplex.lidar.boxes import Box, RaycastError, boxes_in_sensor_frame, facing_box, ground_box, pack_around
from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.sensors import LidarSpec

#: hit code of a ground return in :class:`RayCast.hit_id` (boxes are 0, 1, …; no return = -1)
GROUND_HIT = -2
NO_HIT = -1


def beam_directions(spec: LidarSpec) -> np.ndarray:
    """Unit direction of every ray, shape (n_beams, n_cols, 3), float64 (read-only, cached).

    Row r has inclination ``spec.beam_inclinations_rad[r]``; column c has azimuth
    ``(c + 0.5) · 2π / n_cols`` (counter-clockwise from +x).
    """
    return _directions(spec.beam_inclinations_rad, int(spec.n_cols))


@lru_cache(maxsize=16)
def _direction_factors(incl_rad: tuple[float, ...], n_cols: int) -> tuple[np.ndarray, ...]:
    """cos / sin of the beam inclinations and of the column-centre azimuths (read-only, cached):
    a ray's direction is (cos_incl·cos_az, cos_incl·sin_az, sin_incl)."""
    incl = np.asarray(incl_rad, dtype=np.float64)
    az = (np.arange(n_cols) + 0.5) * (2.0 * math.pi / n_cols)
    out = (np.cos(incl), np.sin(incl), np.cos(az), np.sin(az))
    for a in out:
        a.setflags(write=False)
    return out


@lru_cache(maxsize=16)
def _directions(incl_rad: tuple[float, ...], n_cols: int) -> np.ndarray:
    ce, se, ca, sa = _direction_factors(incl_rad, n_cols)
    d = np.empty((ce.shape[0], n_cols, 3))
    d[..., 0] = ce[:, None] * ca[None, :]
    d[..., 1] = ce[:, None] * sa[None, :]
    d[..., 2] = np.broadcast_to(se[:, None], (ce.shape[0], n_cols))
    d.setflags(write=False)
    return d


@kernel
def _box_table(boxes: np.ndarray) -> np.ndarray:
    """Per box: cx, cy, cz, half length, half width, half height, cos yaw, sin yaw, azimuth of the
    centre, and the azimuth interval [lo, hi] around it (rad, relative to the centre's azimuth)
    that a ray must lie in to cross the footprint: the corners' extreme bearings when the sensor
    is outside the footprint (a convex footprint then spans less than π), else everything; and
    the interval of beam inclinations [lo, hi] (rad) that can reach the box (from the nearest and
    farthest horizontal distance of its footprint and its bottom and top; everything when the
    sensor is above or below the footprint)."""
    n = boxes.shape[0]
    out = np.empty((n, 13))
    for b in range(n):
        hl, hw, hh = 0.5 * boxes[b, 3], 0.5 * boxes[b, 4], 0.5 * boxes[b, 5]
        cx, cy = boxes[b, 0], boxes[b, 1]
        cb, sb = np.cos(boxes[b, 6]), np.sin(boxes[b, 6])
        out[b, 0] = cx
        out[b, 1] = cy
        out[b, 2] = boxes[b, 2]
        out[b, 3] = hl
        out[b, 4] = hw
        out[b, 5] = hh
        out[b, 6] = cb
        out[b, 7] = sb
        az_c = np.arctan2(cy, cx)
        out[b, 8] = az_c
        out[b, 9] = -4.0  # every bearing deviates from az_c by less than π < 4
        out[b, 10] = 4.0
        out[b, 11] = -4.0  # every inclination lies in [-π/2, π/2]
        out[b, 12] = 4.0
        # the sensor (origin) in the box frame; clearly outside the footprint: the corner bearings
        ox = -(cb * cx + sb * cy)
        oy = -(-sb * cx + cb * cy)
        if abs(ox) > hl * (1.0 + 1e-9) + 1e-9 or abs(oy) > hw * (1.0 + 1e-9) + 1e-9:
            lo = np.inf
            hi = -np.inf
            rho_max = 0.0
            for i in range(4):
                u = hl if i < 2 else -hl
                v = hw if i % 2 == 0 else -hw
                px = cx + cb * u - sb * v
                py = cy + sb * u + cb * v
                dev = (np.arctan2(py, px) - az_c + np.pi) % (2.0 * np.pi) - np.pi
                lo = min(lo, dev)
                hi = max(hi, dev)
                rho_max = max(rho_max, np.hypot(px, py))
            out[b, 9] = lo - 1e-9  # rounding of atan2 and the wrap is ~1e-15 rad
            out[b, 10] = hi + 1e-9
            # nearest footprint point: the origin's distance to the rectangle (> 0 outside it)
            rho_min = np.hypot(max(abs(ox) - hl, 0.0), max(abs(oy) - hw, 0.0))
            z_lo = boxes[b, 2] - hh
            z_hi = boxes[b, 2] + hh
            if rho_min > 0.0:
                e_lo = np.arctan2(z_lo, rho_min if z_lo < 0.0 else rho_max * (1.0 + 1e-9))
                e_hi = np.arctan2(z_hi, rho_min if z_hi > 0.0 else rho_max * (1.0 + 1e-9))
                out[b, 11] = e_lo - 1e-9
                out[b, 12] = e_hi + 1e-9
    return out


@kernel
def _column_trig_kernel(n_cols: int) -> tuple:
    """cos and sin of the column-centre azimuths (c + ½)·2π/n_cols, as the cast kernel computes
    them (numba's libm, which may differ from numpy's in the last bit: the cast keeps its own)."""
    dphi = 2.0 * np.pi / n_cols
    cos_az = np.empty(n_cols)
    sin_az = np.empty(n_cols)
    for c in range(n_cols):
        az = (c + 0.5) * dphi
        cos_az[c] = np.cos(az)
        sin_az[c] = np.sin(az)
    return cos_az, sin_az


@lru_cache(maxsize=16)
def _column_trig(n_cols: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_column_trig_kernel`, cached per column count (read-only)."""
    out = _column_trig_kernel(n_cols)
    for a in out:
        a.setflags(write=False)
    return out


_NO_RANGE = np.zeros((0, 0))  # placeholders for the fused kernel's unused range / id outputs
_NO_ID = np.zeros((0, 0), dtype=np.int32)


@kernel
def _cast_kernel(
    incl: np.ndarray,
    n_cols: int,
    boxes: np.ndarray,
    mount_height: float,
    use_ground: bool,
    min_range: float,
    max_range: float,
    out_range: np.ndarray,
    out_id: np.ndarray,
    image: bool = False,
    factors: tuple = (np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0)),
    image_limits: tuple = (0.0, 0.0),
    img_range: np.ndarray = np.zeros((0, 0), dtype=np.float32),
    img_xyz: np.ndarray = np.zeros((0, 0, 3), dtype=np.float32),
    img_outcome: np.ndarray = np.zeros((0, 0), dtype=np.int8),
    only_box_columns: bool = False,
    column_trig: tuple = (np.zeros(0), np.zeros(0)),
) -> None:
    """Nearest hit per ray. boxes: (B, 7) rows cx, cy, cz, length, width, height, yaw.

    Writes out_range (R, C) (0 = no return) and out_id (R, C) (box index, -2 ground, -1 none).
    Per column only the boxes whose footprint's bearings cover the column's azimuth are tested.

    With ``image`` (a noise-free sweep) it writes the organized frame instead: each cell through
    :func:`_image_cell` exactly as :func:`_image_kernel` would from out_range, and its outcome
    code (numbered afterwards by :func:`_number_returns`); out_range / out_id are not written.
    ``only_box_columns``: only the columns some box may cross are cast; the others must already
    hold the frame of the scene without boxes (every column of that frame is the same cast).
    ``column_trig``: cos / sin of the column-centre azimuths from :func:`_column_trig_kernel`
    (computed once per column count; empty = computed here, the same way).
    Returns the cast columns (ascending).
    """
    n_rows = incl.shape[0]
    n_boxes = boxes.shape[0]
    table = _box_table(boxes)
    dphi = 2.0 * np.pi / n_cols
    if column_trig[0].shape[0] != n_cols:
        column_trig = _column_trig_kernel(n_cols)
    # per-beam cos/sin once (the same values the row loop would recompute for every column)
    cos_incl = np.empty(n_rows)
    sin_incl = np.empty(n_rows)
    for r in range(n_rows):
        cos_incl[r] = np.cos(incl[r])
        sin_incl[r] = np.sin(incl[r])
    # per column, the boxes whose footprint's bearings cover its azimuth (most columns have none);
    # per box only the columns around its bearing interval are tested (one spare column each
    # side against rounding of the index; the test itself is exact), boxes in index order
    cand = np.empty((n_cols, max(n_boxes, 1)), dtype=np.int64)
    n_cand = np.zeros(n_cols, dtype=np.int64)
    # the inclination interval of a column's candidate boxes (only_box_columns: rows outside it
    # cannot hit a box and keep the box-free frame's cell)
    col_incl_lo = np.full(n_cols, np.inf)
    col_incl_hi = np.full(n_cols, -np.inf)
    cos_az, sin_az = column_trig
    for b in range(n_boxes):
        first = int(np.floor((table[b, 8] + table[b, 9]) / dphi - 0.5)) - 1
        span = int(np.ceil((table[b, 10] - table[b, 9]) / dphi)) + 3
        for i in range(min(span, n_cols)):
            c = (first + i) % n_cols
            az = (c + 0.5) * dphi
            dev = (az - table[b, 8] + np.pi) % (2.0 * np.pi) - np.pi
            if table[b, 9] <= dev <= table[b, 10]:
                cand[c, n_cand[c]] = b
                n_cand[c] += 1
                col_incl_lo[c] = min(col_incl_lo[c], table[b, 11])
                col_incl_hi[c] = max(col_incl_hi[c], table[b, 12])
    # serial on purpose: one core already casts ~70 M rays/s, and a threaded kernel oversubscribes
    # the cores when tests or campaigns run in parallel processes. Row-major order: the writes
    # run along the output rows, and a row's ground range is one number.
    # the columns to cast: all, or (only_box_columns) those with a candidate box
    cast_cols = np.empty(n_cols, dtype=np.int64)
    n_cast = 0
    for c in range(n_cols):
        if not only_box_columns or n_cand[c] > 0:
            cast_cols[n_cast] = c
            n_cast += 1
    for r in range(n_rows):
        ce = cos_incl[r]
        dz = sin_incl[r]
        ground = np.inf
        if use_ground and dz < 0.0:
            ground = mount_height / (-dz)
        for j in range(n_cast):
            c = cast_cols[j]
            if only_box_columns and not (col_incl_lo[c] <= incl[r] <= col_incl_hi[c]):
                continue  # this beam passes every box of the column: the box-free cell stands
            best = ground
            best_id = -2 if ground < np.inf else -1
            dx = ce * cos_az[c]  # the ray direction (x, y); z is dz
            dy = ce * sin_az[c]
            for k in range(n_cand[c]):
                b = cand[c, k]
                cb = table[b, 6]
                sb = table[b, 7]
                # ray origin and direction in the box frame (origin at the box centre)
                ox = -table[b, 0]
                oy = -table[b, 1]
                oz = -table[b, 2]
                lo_x = cb * ox + sb * oy
                lo_y = -sb * ox + cb * oy
                ld_x = cb * dx + sb * dy
                ld_y = -sb * dx + cb * dy
                t_near = -np.inf
                t_far = np.inf
                hit = True
                for axis in range(3):
                    if axis == 0:
                        o, d, h = lo_x, ld_x, table[b, 3]
                    elif axis == 1:
                        o, d, h = lo_y, ld_y, table[b, 4]
                    else:
                        o, d, h = oz, dz, table[b, 5]
                    if d == 0.0:
                        if o < -h or o > h:
                            hit = False
                            break
                    else:
                        t1 = (-h - o) / d
                        t2 = (h - o) / d
                        if t1 > t2:
                            t1, t2 = t2, t1
                        if t1 > t_near:
                            t_near = t1
                        if t2 < t_far:
                            t_far = t2
                        if t_near > t_far:
                            hit = False
                            break
                if not hit or t_far < 0.0:
                    continue
                # from inside a box the ray leaves it at t_far; a sensor inside a box sees its wall
                t_hit = t_near if t_near >= 0.0 else t_far
                if t_hit < best:
                    best = t_hit
                    best_id = b
            hit = best_id != -1 and min_range <= best <= max_range
            if image:
                img_outcome[r, c] = _image_cell(r, c, best if hit else 0.0, hit, factors, image_limits,
                                                img_range, img_xyz)
            elif hit:
                out_range[r, c] = best
                out_id[r, c] = best_id
            else:
                out_range[r, c] = 0.0
                out_id[r, c] = -1
    return cast_cols[:n_cast]


#: outcome codes of an organized-frame cell (:func:`_image_cell`)
CELL_EMPTY, CELL_RETURN, CELL_TOO_CLOSE, CELL_TOO_FAR = 0, 1, 2, 3


@kernel(inline="always")
def _image_cell(r, c, rr, hit, factors, limits, img_range, img_xyz):
    """Write cell (r, c) of an organized frame from a hit at range ``rr`` (m): the float32 point
    along the ray, its 3-D range computed from that point exactly as the projection kernel does
    (float64 sums, float32 result), the range limits applied to that value. Returns the cell's
    outcome code (CELL_*)."""
    img_range[r, c] = 0.0
    img_xyz[r, c, 0] = 0.0
    img_xyz[r, c, 1] = 0.0
    img_xyz[r, c, 2] = 0.0
    if not hit:
        return 0
    cos_incl, sin_incl, cos_az, sin_az = factors
    px = np.float32((cos_incl[r] * cos_az[c]) * rr)
    py = np.float32((cos_incl[r] * sin_az[c]) * rr)
    pz = np.float32(sin_incl[r] * rr)
    x = np.float64(px)
    y = np.float64(py)
    z = np.float64(pz)
    rho = math.sqrt(x * x + y * y)
    r3 = math.sqrt(rho * rho + z * z)
    if r3 < limits[0]:
        return 2
    if r3 > limits[1]:
        return 3
    img_range[r, c] = np.float32(r3)
    img_xyz[r, c, 0] = px
    img_xyz[r, c, 1] = py
    img_xyz[r, c, 2] = pz
    return 1


@kernel
def _number_returns(outcome, index):
    """point_index of every written cell in :func:`simulate` order (row by row, column by column,
    counting every return, also those the range limits then drop); −1 elsewhere. Returns
    (returns, too close, too far)."""
    n_rows, n_cols = outcome.shape
    k = 0
    too_close = 0
    too_far = 0
    for r in range(n_rows):
        for c in range(n_cols):
            o = outcome[r, c]
            index[r, c] = k if o == 1 else -1
            if o != 0:
                k += 1
                if o == 2:
                    too_close += 1
                elif o == 3:
                    too_far += 1
    return k, too_close, too_far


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


@kernel
def _gather_kernel(range_m: np.ndarray, hit_id: np.ndarray, dirs: np.ndarray, no_hit: int):
    """The returns of a cast, row by row then column by column (``np.nonzero`` order): float32
    points ``float32(direction · range)`` (the same products as ``RayCast.xyz``) and int32 rows."""
    n_rows, n_cols = hit_id.shape
    n = 0
    for r in range(n_rows):
        for c in range(n_cols):
            if hit_id[r, c] != no_hit:
                n += 1
    xyz = np.empty((n, 3), dtype=np.float32)
    rows = np.empty(n, dtype=np.int32)
    k = 0
    for r in range(n_rows):
        for c in range(n_cols):
            if hit_id[r, c] != no_hit:
                rr = range_m[r, c]
                xyz[k, 0] = np.float32(dirs[r, c, 0] * rr)
                xyz[k, 1] = np.float32(dirs[r, c, 1] * rr)
                xyz[k, 2] = np.float32(dirs[r, c, 2] * rr)
                rows[k] = r
                k += 1
    return xyz, rows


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
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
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
    incl = np.arctan2(xyz[:, 2], rho) + draw(float(angle_bound_rad))
    d_new = np.maximum(d + draw(float(bound_m)), 0.0)
    scale = np.where(rho > 0, d_new * np.cos(incl) / np.where(rho > 0, rho, 1.0), 0.0)
    out = np.c_[xyz[:, 0] * scale, xyz[:, 1] * scale, d_new * np.sin(incl)]
    return PointCloud(xyz=out, intensity=cloud.intensity, ring=cloud.ring,
                      ring_order=cloud.ring_order, source=cloud.source)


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
                outcome: np.ndarray, *, only_box_columns: bool) -> np.ndarray:
    """Noise-free cast straight into an organized frame's arrays (see :func:`_cast_kernel`);
    returns the cast columns."""
    factors, limits = _frame_constants(spec)
    return _cast_kernel(spec.inclinations, int(spec.n_cols), box_arr, float(spec.mount_height_m), ground,
                        float(spec.min_range_m), float(spec.max_range_m), _NO_RANGE, _NO_ID,
                        True, factors, limits, rng_img, xyz, outcome, only_box_columns, _column_trig(int(spec.n_cols)))


@lru_cache(maxsize=16)
def _empty_scene_frame(spec: LidarSpec, ground: bool):
    """The organized frame of the sweep without boxes (read-only arrays, cached per sensor) and
    its cell outcomes: the noise-free frame is the sensor-frame ground returns, the same for
    every pose, so a frame with boxes only casts the columns they may cross on this frame
    (:func:`_frame_buffers`)."""
    from synsimplex.lidar.range_image import RangeImage

    rows, cols = spec.shape
    rng_img = np.empty((rows, cols), dtype=np.float32)
    xyz = np.empty((rows, cols, 3), dtype=np.float32)
    outcome = np.empty((rows, cols), dtype=np.int8)
    _cast_frame(spec, np.zeros((0, 7)), ground, rng_img, xyz, outcome, only_box_columns=False)
    idx = np.empty(spec.shape, dtype=np.int32)
    _, too_close, too_far = _number_returns(outcome, idx)
    for a in (rng_img, xyz, outcome, idx):
        a.setflags(write=False)
    return RangeImage(range_m=rng_img, xyz=xyz, point_index=idx, spec=spec,
                      dropped=_frame_dropped(too_close, too_far)), outcome


def _frame_dropped(too_close: int, too_far: int) -> dict[str, int]:
    """An organized frame's drop counts (``RangeImage.dropped``): only the range limits drop."""
    from synsimplex.lidar.range_image import DROP_KEYS

    dropped = dict.fromkeys(DROP_KEYS, 0)
    dropped["too_close"], dropped["out_of_range"] = int(too_close), int(too_far)
    return dropped


#: per thread, the arrays of the last noise-free organized frame per (sensor, ground) and the
#: columns it changed (see :func:`_frame_buffers`)
_FRAME_POOL = threading.local()
#: reference counts are exact only on CPython with the GIL; elsewhere frames are never reused
_CAN_REUSE = sys.implementation.name == "cpython" and getattr(sys, "_is_gil_enabled", lambda: True)()


def _frame_buffers(spec: LidarSpec, ground: bool, base, base_outcome: np.ndarray):
    """Writable range, xyz, outcome and point-index arrays for a new noise-free frame holding the
    box-free frame: those of the previous frame of this sensor once nothing else refers to
    them any more (the frame, its views and its detection gone: then the pool's reference is
    the only one left) with that frame's changed columns put back, else fresh copies."""
    pool = getattr(_FRAME_POOL, "frames", None)
    entry = pool.pop((spec, ground), None) if pool else None
    # (getrefcount of entry[i]: the tuple's reference + the call's argument = 2 when unshared)
    if (entry is not None and _CAN_REUSE and sys.getrefcount(entry[0]) == 2 and sys.getrefcount(entry[1]) == 2
            and sys.getrefcount(entry[2]) == 2 and sys.getrefcount(entry[3]) == 2):
        rng_img, xyz, outcome, idx, columns = entry
        for a in (rng_img, xyz, idx):
            a.setflags(write=True)
        _restore_columns(base.range_m, base.xyz, base_outcome, rng_img, xyz, outcome, columns)
        return rng_img, xyz, outcome, idx
    return base.range_m.copy(), base.xyz.copy(), base_outcome.copy(), np.empty(spec.shape, dtype=np.int32)


def _keep_frame_buffers(spec: LidarSpec, ground: bool, arrays: tuple) -> None:
    """Hand a new frame's arrays (and its changed columns) to the pool (a few sensors per thread)."""
    pool = getattr(_FRAME_POOL, "frames", None)
    if pool is None:
        pool = _FRAME_POOL.frames = {}
    if len(pool) >= 4:
        pool.clear()
    pool[(spec, ground)] = arrays


@kernel
def _restore_columns(base_range, base_xyz, base_outcome, rng_img, xyz, outcome, columns):
    """Copy the box-free frame's cells back into ``columns`` (all rows) of a frame's arrays."""
    n_rows = rng_img.shape[0]
    for r in range(n_rows):
        for j in range(columns.shape[0]):
            c = columns[j]
            rng_img[r, c] = base_range[r, c]
            xyz[r, c, 0] = base_xyz[r, c, 0]
            xyz[r, c, 1] = base_xyz[r, c, 1]
            xyz[r, c, 2] = base_xyz[r, c, 2]
            outcome[r, c] = base_outcome[r, c]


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
    from synsimplex.lidar.range_image import FrameDelta, RangeImage

    _check_cast_args(spec, noise_std_m, dropout, rng)
    if noise_std_m > 0 or dropout > 0:  # cast, perturb the ranges, then lay out the frame
        rng_out, ids = _cast_ranges(spec, boxes, noise_std_m, dropout, rng, ground)
        factors, limits = _frame_constants(spec)
        rng_img, xyz, idx, n_returns, too_close, too_far = _image_kernel(rng_out, ids, *factors, NO_HIT, *limits)
        delta = None
    else:  # noise-free: the cast writes the frame itself, on the box-free frame (_frame_buffers)
        base, base_outcome = _empty_scene_frame(spec, bool(ground))
        box_arr = _boxes_array(boxes)
        rng_img, xyz, outcome, idx = _frame_buffers(spec, bool(ground), base, base_outcome)
        columns = np.zeros(0, dtype=np.int64)
        if len(box_arr):  # only the columns a box may cross change
            columns = _cast_frame(spec, box_arr, bool(ground), rng_img, xyz, outcome, only_box_columns=True)
        n_returns, too_close, too_far = _number_returns(outcome, idx)
        # read-only, so that the delta claim below keeps holding (FrameDelta.holds_for)
        for a in (rng_img, xyz, idx):
            a.setflags(write=False)
        _keep_frame_buffers(spec, bool(ground), (rng_img, xyz, outcome, idx, columns))
        delta = FrameDelta(base, columns, rng_img, xyz)
    if n_returns == 0:  # as project() does for an empty cloud: a sensor that returns nothing has failed
        raise PointCloudError(f"raycast:{spec.name}: the point cloud is empty (0 points); nothing to project")
    return RangeImage(range_m=rng_img, xyz=xyz, point_index=idx, spec=spec,
                      dropped=_frame_dropped(too_close, too_far), delta=delta)


@kernel
def _image_kernel(range_m, hit_id, cos_incl, sin_incl, cos_az, sin_az, no_hit, min_range, max_range):
    """Range image of a cast (:func:`_image_cell` per cell, :func:`_number_returns`); also the
    number of returns and the too-close / too-far counts. The ray direction is rebuilt from its
    row and column factors with the very products :func:`beam_directions` holds (a fraction of
    the memory traffic of the (R, C, 3) table)."""
    n_rows, n_cols = hit_id.shape
    # every cell is written by _image_cell (empty ones with 0): no separate zero fill
    rng = np.empty((n_rows, n_cols), dtype=np.float32)
    img = np.empty((n_rows, n_cols, 3), dtype=np.float32)
    idx = np.empty((n_rows, n_cols), dtype=np.int32)
    outcome = np.empty((n_rows, n_cols), dtype=np.int8)
    factors = (cos_incl, sin_incl, cos_az, sin_az)
    limits = (min_range, max_range)
    for r in range(n_rows):
        for c in range(n_cols):
            outcome[r, c] = _image_cell(r, c, range_m[r, c], hit_id[r, c] != no_hit, factors, limits, rng, img)
    k, too_close, too_far = _number_returns(outcome, idx)
    return rng, img, idx, k, too_close, too_far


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
    "simulate_range_image",
]
