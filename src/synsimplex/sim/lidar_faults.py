"""Injected LiDAR sensor faults for closed-loop runs and replay tests (issue 18; docs/safety.md
"Sensor health"): the faults the per-beam conformance monitor must catch.

A :class:`SensorFault` turns a healthy frame (organized :class:`RangeImage` or a ring-labelled
:class:`PointCloud`, sensor frame) into the faulty one a broken sensor or driver would deliver:

* ``dead_rows``: the returns of these beam rows (row 0 = top beam) are missing;
* ``max_range_sector_deg``: every return within ±this azimuth of ahead (+x) is moved along its
  ray to ``max_range_m`` (a driver writing "no return" as max range);
* ``range_bias_m``: every return moved along its ray by this, m;
* ``range_scale``: every range multiplied by this.

Returns then outside the sensor's [min_range, max_range] are dropped, as the projection would.
Pure functions; the result carries no :class:`~synsimplex.lidar.range_image.FrameDelta` claim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synsimplex import libm
from synsimplex.errors import Error
from synsimplex.lidar.point_cloud import PointCloud
from synsimplex.lidar.range_image import RangeImage


class SensorFaultError(Error, ValueError):
    """Invalid sensor fault; the message names the field and the value."""


@dataclass(frozen=True)
class SensorFault:
    """A LiDAR sensor fault (module docstring); the default is no fault."""

    dead_rows: tuple[int, ...] = ()
    max_range_sector_deg: float | None = None
    max_range_m: float = 95.0
    range_bias_m: float = 0.0
    range_scale: float = 1.0

    def __post_init__(self) -> None:
        rows = tuple(int(r) for r in self.dead_rows)
        if any(r < 0 for r in rows):
            raise SensorFaultError(f"SensorFault.dead_rows must be rows >= 0, got {self.dead_rows!r}")
        object.__setattr__(self, "dead_rows", rows)
        for name in ("max_range_m", "range_bias_m", "range_scale"):
            if not math.isfinite(float(getattr(self, name))):
                raise SensorFaultError(f"SensorFault.{name} must be finite, got {getattr(self, name)!r}")
        if self.range_scale <= 0.0:
            raise SensorFaultError(f"SensorFault.range_scale must be > 0, got {self.range_scale!r}")
        s = self.max_range_sector_deg
        if s is not None and not (math.isfinite(float(s)) and 0.0 < float(s) <= 180.0):
            raise SensorFaultError(f"SensorFault.max_range_sector_deg must be in (0, 180], got {s!r}")

    @property
    def active(self) -> bool:
        return bool(self.dead_rows) or self.max_range_sector_deg is not None or self.range_bias_m != 0.0 \
            or self.range_scale != 1.0


def _new_ranges(xyz: np.ndarray, fault: SensorFault) -> np.ndarray:
    """The faulty range of each return (N,) (float64) from its sensor-frame position (N, 3)."""
    p = xyz.astype(np.float64)
    r = np.sqrt((p * p).sum(axis=1))
    out = r * float(fault.range_scale) + float(fault.range_bias_m)
    if fault.max_range_sector_deg is not None:
        az = np.degrees(libm.atan2(p[:, 1], p[:, 0]))
        out = np.where(np.abs(az) <= float(fault.max_range_sector_deg), float(fault.max_range_m), out)
    return out


def _moved(xyz: np.ndarray, new_r: np.ndarray) -> np.ndarray:
    p = xyz.astype(np.float64)
    r = np.sqrt((p * p).sum(axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(r > 0.0, new_r / r, 0.0)
    return (p * k[:, None]).astype(np.float32)


def _fault_range_image(frame: RangeImage, fault: SensorFault) -> RangeImage:
    spec = frame.spec
    rng, xyz, idx = frame.range_m.astype(np.float32).copy(), frame.xyz.astype(np.float32).copy(), frame.point_index.copy()
    valid = rng > 0
    flat = xyz[valid]
    new_r = _new_ranges(flat, fault)
    keep = (new_r >= spec.min_range_m) & (new_r <= spec.max_range_m)
    moved = _moved(flat, np.where(keep, new_r, 0.0))
    rng[valid] = np.where(keep, new_r, 0.0).astype(np.float32)
    xyz[valid] = moved
    dead = np.zeros(rng.shape, dtype=bool)
    dead[valid] = ~keep
    for r in fault.dead_rows:
        if r < rng.shape[0]:
            dead[r, :] = True
    rng[dead], xyz[dead], idx[dead] = 0.0, 0.0, -1
    return RangeImage(range_m=rng, xyz=xyz, point_index=idx, spec=spec, dropped=dict(frame.dropped))


def _fault_cloud(cloud: PointCloud, fault: SensorFault, n_beams: int) -> PointCloud:
    new_r = _new_ranges(cloud.xyz, fault)
    keep = np.isfinite(new_r)
    if fault.dead_rows:
        if cloud.ring is None:
            raise SensorFaultError("SensorFault.dead_rows needs a ring-labelled point cloud")
        ring = np.asarray(cloud.ring, dtype=np.int64)
        row = n_beams - 1 - ring if cloud.ring_order == "bottom_up" else ring
        keep &= ~np.isin(row, np.asarray(fault.dead_rows, dtype=np.int64))
    xyz = _moved(cloud.xyz, new_r)[keep]
    return PointCloud(xyz=xyz, intensity=None if cloud.intensity is None else cloud.intensity[keep],
                      ring=None if cloud.ring is None else cloud.ring[keep], ring_order=cloud.ring_order,
                      source=cloud.source)


def apply_fault(frame: RangeImage | PointCloud, fault: SensorFault | None, n_beams: int | None = None):
    """``frame`` as the faulty sensor delivers it (module docstring); unchanged without a fault.
    ``n_beams`` (a point cloud's beam count) maps a bottom-up ring to its row."""
    if fault is None or not fault.active:
        return frame
    if isinstance(frame, RangeImage):
        return _fault_range_image(frame, fault)
    if isinstance(frame, PointCloud):
        if fault.dead_rows and frame.ring_order == "bottom_up" and n_beams is None:
            raise SensorFaultError("apply_fault needs n_beams for a bottom-up ring order")
        return _fault_cloud(frame, fault, int(n_beams or 0))
    raise SensorFaultError(f"apply_fault needs a RangeImage or PointCloud, got {type(frame).__name__}")


def as_delivered(frame: RangeImage | PointCloud, mount) -> RangeImage | PointCloud:
    """``frame`` as the simulated sensor of ``mount`` (sim/world_config.py LidarMountConfig)
    delivers it: a pitched sensor's cast reported at its nominal beam inclinations
    (``mount.pitch_rad``; sim/lidar_pitch.py, the frame cast with ``cast_spec``), bounded
    worst-case noise with ``mount.noise_pattern`` (lidar/noise_patterns.py), then ``mount.fault``
    on top (a malfunction of a sensor that also has its stated noise)."""
    if getattr(mount, "pitch_rad", 0.0) != 0.0:
        from synsimplex.sim.lidar_pitch import as_reported

        frame = as_reported(frame, mount.spec, mount.pitch_rad)
    if mount.noise_pattern is not None:
        from synsimplex.lidar.noise_patterns import with_stated_bounded_noise

        frame = with_stated_bounded_noise(frame, mount.noise_pattern)
    if mount.fault is not None:
        frame = apply_fault(frame, mount.fault, mount.spec.n_beams)
    return frame


__all__ = ["SensorFault", "SensorFaultError", "apply_fault", "as_delivered"]
