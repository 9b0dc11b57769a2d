"""The point-cloud container of every reader, its error type, and the byte-level helpers the
binary readers share (docs/lidar.md, "Input formats"; the formats are listed in
:mod:`synsimplex.lidar.io`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from synsimplex.errors import Error

RingOrder = Literal["bottom_up", "top_down"]
FORMATS = ("kitti", "nuscenes", "pcd", "npy")
_RING_ORDERS = ("bottom_up", "top_down")


class PointCloudError(Error, ValueError):
    """Invalid point data; the message names the field and the offending value."""


def _as_float32(name: str, arr: object, source: str) -> np.ndarray:
    a = np.asarray(arr)
    if a.dtype.kind not in "fiu":  # bool, complex, object, strings: refuse, never guess
        raise PointCloudError(f"{source}: PointCloud.{name} must be a real numeric array, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.float32)


@dataclass(frozen=True)
class PointCloud:
    """Points of one LiDAR sweep in the sensor frame.

    Attributes:
        xyz: (N, 3) float32 coordinates, m. Any real numeric dtype is converted to float32;
            other dtypes or shapes raise :class:`PointCloudError`. NaN/inf are kept as stored
            (the projection drops and counts them).
        intensity: (N,) float32 or None.
        ring: (N,) int32 laser index as stored, or None (then projection bins by inclination).
            Float rings (nuScenes stores them as float32) must be integral and >= 0.
        ring_order: ``"bottom_up"`` when ring 0 is the lowest beam (nuScenes), ``"top_down"``
            when ring 0 is the highest beam (= range-image row, as the ray-caster emits).
        source: file name or generator, for messages.
    """

    xyz: np.ndarray
    intensity: np.ndarray | None = None
    ring: np.ndarray | None = None
    ring_order: Literal["bottom_up", "top_down"] = "bottom_up"
    source: str = ""

    def __post_init__(self) -> None:
        src = self.source or "PointCloud"
        xyz = _as_float32("xyz", self.xyz, src)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise PointCloudError(f"{src}: PointCloud.xyz must have shape (N, 3), got {xyz.shape}")
        n = xyz.shape[0]
        object.__setattr__(self, "xyz", xyz)
        if self.intensity is not None:
            inten = _as_float32("intensity", self.intensity, src)
            if inten.shape != (n,):
                raise PointCloudError(f"{src}: PointCloud.intensity must have shape ({n},), got {inten.shape}")
            object.__setattr__(self, "intensity", inten)
        if self.ring is not None:
            object.__setattr__(self, "ring", _ring_to_int32(self.ring, n, src))
        if self.ring_order not in _RING_ORDERS:
            raise PointCloudError(f"{src}: PointCloud.ring_order must be one of {_RING_ORDERS}, got {self.ring_order!r}")

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


def _ring_to_int32(ring: object, n: int, source: str) -> np.ndarray:
    r = np.asarray(ring)
    if r.shape != (n,):
        raise PointCloudError(f"{source}: PointCloud.ring must have shape ({n},), got {r.shape}")
    if r.dtype.kind == "f":
        bad = ~np.isfinite(r) | (r != np.round(r))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise PointCloudError(f"{source}: ring must hold integer laser indices; point {i} has ring {r[i].item()!r}")
    elif r.dtype.kind not in "iu":
        raise PointCloudError(f"{source}: ring must be an integer array, got dtype {r.dtype}")
    if n and (r.min() < 0 or r.max() > np.iinfo(np.int32).max):
        i = int(np.argmin(r)) if r.min() < 0 else int(np.argmax(r))
        raise PointCloudError(f"{source}: ring must be a laser index >= 0; point {i} has ring {r[i].item()!r}")
    return np.ascontiguousarray(r, dtype=np.int32)


# --- byte helpers of the readers ------------------------------------------------------------------------------
def _read_bytes(path: str | os.PathLike[str], fmt: str) -> bytes:
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise PointCloudError(f"{fmt} file not found: {str(p)!r}") from None
    except IsADirectoryError:
        raise PointCloudError(f"{fmt} path is a directory, not a file: {str(p)!r}") from None
    except OSError as exc:
        raise PointCloudError(f"cannot read {fmt} file {str(p)!r}: {exc.strerror}") from None
    if not data:
        raise PointCloudError(f"{fmt} file {str(p)!r} is empty (0 bytes): no points")
    return data


def _records(data: bytes, n_values: int, path: str | os.PathLike[str], fmt: str) -> np.ndarray:
    record = 4 * n_values
    if len(data) % record:
        raise PointCloudError(
            f"{fmt} file {str(path)!r} has {len(data)} bytes, not a multiple of the {record}-byte record "
            f"(float32 x {n_values}); wrong format? (use --format kitti|nuscenes|pcd|npy)"
        )
    return np.frombuffer(data, dtype="<f4").reshape(-1, n_values)
