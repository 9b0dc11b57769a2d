"""A pitched simulated LiDAR (docs/simulator.md "Road grade and sensor pitch"; issue 18): the
sensor's pitch δ relative to the road ahead — mount pitch plus the road's grade change ahead, a
constant relative slope — in the simulated world only, never in the layer's own
:class:`~synsimplex.lidar.sensors.LidarSpec`.

Sign: δ > 0 = nose down. The simulated rays leave at the world inclinations θ_k − δ (θ_k the
spec's beam table), cast by the ordinary ray-caster with a spec whose inclinations are shifted
(:func:`cast_spec`); the sensor does not know it is pitched, so it reports every return at its
*nominal* beam direction: the cast's ranges kept, the coordinates recomputed from θ_k
(:func:`as_reported`). Like the road model's relative slope (lidar/road_model.py, lidar/road.py
``GradeChange`` / ``RoadProfile``) the pitch is the same at every azimuth (a cone, not a rigid
rotation, which would tilt the beams ahead by δ, sideways by 0 and behind by −δ: within ±20° of
ahead the two differ by δ·(1 − cos 20°) ≤ 6 % of δ). On the flat simulated ground the reported
frame is that of the road z = −H/cos δ + tan δ·ρ around a level sensor: exactly
``cast_on_road(spec, boxes, GradeChange(0, tan δ))`` with every ground range divided by cos δ
(the plane's distance from the sensor is H instead of H·cos δ; a relative error ≤ δ²/2, 4·10⁻⁴ at
the road model's 1.65°). Obstacle faces, vertical in the world, are tilted by δ in the reported
frame (the analysis neglects that tilt; docs/detectability.md "Road model").
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np

from synsimplex.lidar.point_cloud import PointCloud
from synsimplex.lidar.range_image import FrameDelta, RangeImage, replaced_frame
from synsimplex.lidar.raycast import pool as frame_pool
from synsimplex.jit import kernel
from synsimplex.lidar.sensors import LidarSpec


@functools.lru_cache(maxsize=32)
def cast_spec(spec: LidarSpec, pitch_rad: float) -> LidarSpec:
    """The spec the world casts a sensor of ``spec`` pitched by ``pitch_rad`` (rad, + = nose down)
    with: every beam inclination lowered by the pitch (``spec`` itself at 0)."""
    if pitch_rad == 0.0:
        return spec
    return spec.with_(beam_inclinations_rad=tuple(b - float(pitch_rad) for b in spec.beam_inclinations_rad))


def _nominal_xyz(spec: LidarSpec, range_m: np.ndarray, columns: np.ndarray | None = None) -> np.ndarray:
    """(R, C, 3) float32: each cell's range along its nominal beam direction (0 where empty); with
    ``columns`` (K,) ``range_m`` is (R, K), those columns of the image (the same cell values)."""
    from synsimplex.lidar.raycast import beam_directions

    dirs = beam_directions(spec)
    if columns is not None:
        dirs = dirs[:, columns]
    r = range_m.astype(np.float64)
    xyz = (dirs * r[..., None]).astype(np.float32)
    xyz[r <= 0.0] = 0.0
    return xyz


@kernel
def _nominal_columns_kernel(dirs, range_m, columns, xyz):
    """xyz[:, c] = float32(dirs[:, c] · float64(range_m[:, c])) for c in ``columns`` (0 where the
    range is ≤ 0): :func:`_nominal_xyz` of those columns written in place, the same floats."""
    for r in range(range_m.shape[0]):
        for j in range(columns.shape[0]):
            c = columns[j]
            d = np.float64(range_m[r, c])
            for k in range(3):
                xyz[r, c, k] = np.float32(0.0) if d <= 0.0 else np.float32(dirs[r, c, k] * d)


#: the reported empty-road frame per cast base frame: (cast base, reported base)
_REPORTED_BASES: dict[tuple, tuple[RangeImage, RangeImage]] = {}


def _reported_base(base: RangeImage, spec: LidarSpec) -> RangeImage:
    key = (id(base), spec)
    cached = _REPORTED_BASES.get(key)
    if cached is None or cached[0] is not base:
        if len(_REPORTED_BASES) > 32:
            _REPORTED_BASES.clear()
        xyz = _nominal_xyz(spec, base.range_m)
        xyz.setflags(write=False)
        cached = _REPORTED_BASES[key] = (base, replace(base, xyz=xyz, spec=spec, delta=None))
    return cached[1]


def _reported_image(frame: RangeImage, spec: LidarSpec) -> RangeImage:
    """The organized frame with its ranges and cells kept, the coordinates along ``spec``'s beams.
    A frame delta of the cast (only the box columns differ from the empty road) is carried over
    against the reported empty road: outside those columns the ranges are the base's, so the
    recomputed coordinates are too, cell for cell — so only the delta's columns are recomputed, the
    rest copied from the reported base (the whole image took 6 ms per hdl64 frame, half a graded
    boundary episode)."""
    delta = frame.delta
    if delta is None or not delta.holds_for(frame):
        return replaced_frame(frame, xyz=_nominal_xyz(spec, frame.range_m), spec=spec, delta=None)
    base = _reported_base(delta.base, spec)
    (xyz,) = frame_pool.take("lidar_pitch", (base.xyz,))  # = a copy of the reported base's xyz
    cols = np.asarray(delta.columns, dtype=np.int64)
    if cols.size:
        from synsimplex.lidar.raycast import beam_directions

        _nominal_columns_kernel(beam_directions(spec), frame.range_m, cols, xyz)
    xyz.setflags(write=False)
    frame_pool.keep("lidar_pitch", (base.xyz,), (xyz,), cols)
    return replaced_frame(frame, xyz=xyz, spec=spec, delta=FrameDelta(base, delta.columns, frame.range_m, xyz))


def _reported_cloud(cloud: PointCloud, spec: LidarSpec) -> PointCloud:
    """The cloud's returns (ring = row, top-down: the ray-caster's) moved to their nominal
    inclination at the same range and azimuth."""
    p = cloud.xyz.astype(np.float64)
    r = np.sqrt((p * p).sum(axis=1))
    rho = np.hypot(p[:, 0], p[:, 1])
    theta = spec.inclinations[np.asarray(cloud.ring, dtype=np.int64)]
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(rho > 0.0, r * np.cos(theta) / rho, 0.0)
    xyz = np.stack([p[:, 0] * k, p[:, 1] * k, r * np.sin(theta)], axis=1).astype(np.float32)
    return replace(cloud, xyz=xyz)


def as_reported(frame: RangeImage | PointCloud, spec: LidarSpec, pitch_rad: float) -> RangeImage | PointCloud:
    """A frame cast with :func:`cast_spec` (``spec``, ``pitch_rad``) as the sensor reports it: at
    the nominal beam inclinations of ``spec`` (module docstring); unchanged at pitch 0."""
    if pitch_rad == 0.0:
        return frame
    if isinstance(frame, RangeImage):
        return _reported_image(frame, spec)
    if frame.ring is None or frame.ring_order != "top_down":
        raise ValueError("as_reported needs the ray-caster's cloud (ring = row, top_down)")
    return _reported_cloud(frame, spec)


def pitch_rad_of(pitch_deg: float) -> float:
    """The scenario's ``lidar.pitch_deg`` (°, + = nose down) in rad."""
    return math.radians(float(pitch_deg))


__all__ = ["as_reported", "cast_spec", "pitch_rad_of"]
