"""Point clouds from arrays: ``.npy`` files, (N, 3..5) numeric arrays and CARLA
``sensor.lidar.ray_cast`` buffers (left-handed y flipped; docs/lidar.md, "Input formats").
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from synsimplex.lidar.io.point_cloud import PointCloud, PointCloudError, RingOrder


def read_npy(path: str | os.PathLike[str], *, ring_order: RingOrder = "bottom_up") -> PointCloud:
    """Read a ``.npy`` array of shape (N, 3..5): x, y, z [m], optional intensity, optional ring.

    Pickled (object) arrays are refused. ``ring_order`` says which beam ring 0 is (default:
    the nuScenes/Velodyne convention, ring 0 = bottom beam).
    """
    spath = str(path)
    p = Path(path)
    if not p.is_file():
        raise PointCloudError(f"npy file not found: {spath!r}")
    try:
        arr = np.load(p, allow_pickle=False)
    except ValueError as exc:
        raise PointCloudError(f"npy file {spath!r} cannot be read without pickle (object array?): {exc}") from None
    except (OSError, EOFError) as exc:
        raise PointCloudError(f"npy file {spath!r} is not a valid .npy file: {exc}") from None
    return from_array(arr, source=spath, ring_order=ring_order)


def from_array(arr: np.ndarray, *, source: str = "array", ring_order: RingOrder = "bottom_up") -> PointCloud:
    """Build a cloud from an (N, 3..5) numeric array: x, y, z [m], optional intensity, optional ring."""
    a = np.asarray(arr)
    if a.dtype.names is not None or a.dtype.kind not in "fiu":
        raise PointCloudError(f"{source}: point array must be a plain real numeric array, got dtype {a.dtype}")
    if a.ndim != 2 or not 3 <= a.shape[1] <= 5:
        raise PointCloudError(f"{source}: point array must have shape (N, 3..5) (x, y, z[, intensity[, ring]]), got {a.shape}")
    if a.shape[0] == 0:
        raise PointCloudError(f"{source}: point array is empty (shape {a.shape}): no points")
    return PointCloud(
        xyz=a[:, :3],
        intensity=a[:, 3] if a.shape[1] >= 4 else None,
        ring=a[:, 4] if a.shape[1] == 5 else None,
        ring_order=ring_order,
        source=source,
    )


def from_carla_buffer(
    raw: bytes | bytearray | memoryview | np.ndarray,
    channels: Sequence[int] | None = None,
    *,
    source: str = "carla",
) -> PointCloud:
    """Convert a CARLA ``sensor.lidar.ray_cast`` measurement to a right-handed cloud.

    ``raw`` is ``measurement.raw_data`` (bytes: float32 × 4 per point: x, y, z m, intensity) or
    the same values as an array of shape (N*4,) or (N, 4). CARLA's frame is left-handed (y to
    the right), so y is negated (x forward, y left, z up). ``channels`` optionally gives the
    point count of each channel (``[measurement.get_point_count(i) for i in range(n)]``); the
    points are stored channel by channel and CARLA's channel 0 is the *top* beam (upper_fov),
    so the ring becomes the channel index with ``ring_order="top_down"``.
    """
    if isinstance(raw, (bytes, bytearray, memoryview)):
        buf = bytes(raw)
        if not buf:
            raise PointCloudError(f"{source}: CARLA buffer is empty: no points")
        if len(buf) % 16:
            raise PointCloudError(
                f"{source}: CARLA buffer has {len(buf)} bytes, not a multiple of 16 (float32 x 4 per point)"
            )
        arr = np.frombuffer(buf, dtype="<f4").reshape(-1, 4)
    else:
        a = np.asarray(raw)
        if a.dtype.kind not in "fiu":
            raise PointCloudError(f"{source}: CARLA array must be numeric, got dtype {a.dtype}")
        if a.ndim == 1:
            if a.size % 4:
                raise PointCloudError(f"{source}: CARLA array has {a.size} values, not a multiple of 4 (x, y, z, intensity)")
            a = a.reshape(-1, 4)
        if a.ndim != 2 or a.shape[1] != 4:
            raise PointCloudError(f"{source}: CARLA array must have shape (N, 4) or (N*4,), got {np.asarray(raw).shape}")
        if a.shape[0] == 0:
            raise PointCloudError(f"{source}: CARLA buffer is empty: no points")
        arr = a.astype(np.float32)
    xyz = np.array(arr[:, :3], dtype=np.float32)
    xyz[:, 1] *= -1.0  # left-handed (y right) -> right-handed (y left)
    ring = None
    if channels is not None:
        counts = np.asarray(channels)
        if counts.ndim != 1 or counts.dtype.kind not in "iu" or (counts < 0).any():
            raise PointCloudError(f"{source}: channels must be a list of point counts >= 0 per channel, got {channels!r}")
        if int(counts.sum()) != xyz.shape[0]:
            raise PointCloudError(
                f"{source}: channels point counts sum to {int(counts.sum())}, but the buffer holds {xyz.shape[0]} points"
            )
        ring = np.repeat(np.arange(counts.size, dtype=np.int32), counts)
    return PointCloud(xyz=xyz, intensity=arr[:, 3], ring=ring, ring_order="top_down", source=source)
