"""KITTI and nuScenes binary readers, the format dispatch (:func:`read_points`), the drop
warnings and the binary writers (docs/lidar.md, "Input formats"; the formats and the bad-input
policy are listed in :mod:`synsimplex.lidar.io`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from synsimplex.lidar.io.arrays import read_npy
from synsimplex.lidar.io.pcd import read_pcd
from synsimplex.lidar.io.point_cloud import FORMATS, PointCloud, PointCloudError, RingOrder, _read_bytes, _records


# --- readers ------------------------------------------------------------------------------
# --- KITTI loader (lidargeo: ring recovery, lidar/rings.py) -------------------------------
def read_kitti_bin(path: str | os.PathLike[str], *, recover_rings: bool = True) -> PointCloud:
    """Read a KITTI Velodyne scan: float32 × 4 (x, y, z m, intensity) per point, no ring field.

    With ``recover_rings`` (default) the laser index is recovered from the native point order
    (laser by laser, :func:`synsimplex.lidar.rings.recover_rings_from_order`; ring 0 = top laser,
    ``top_down``). When the order is not native the cloud has no ring (the projection bins by
    inclination) and a :class:`UserWarning` names the file and the reason.
    """
    import warnings

    from synsimplex.lidar.rings import recover_rings_from_order

    arr = _records(_read_bytes(path, "kitti"), 4, path, "kitti")
    ring = None
    if recover_rings:
        found = recover_rings_from_order(arr[:, :3])
        ring = found.ring
        if ring is None:
            warnings.warn(
                f"kitti file {str(path)!r}: laser index not recoverable from the point order ({found.reason}); "
                "binning by inclination against the sensor's nominal beam table",
                UserWarning,
                stacklevel=2,
            )
    return PointCloud(xyz=arr[:, :3], intensity=arr[:, 3], ring=ring, ring_order="top_down", source=str(path))
# --- end of KITTI loader -------------------------------------------------------------------


def read_nuscenes_bin(path: str | os.PathLike[str]) -> PointCloud:
    """Read a nuScenes LiDAR sweep: float32 × 5 (x, y, z m, intensity, ring) per point.

    nuScenes' ring 0 is the *bottom* beam, hence ``ring_order="bottom_up"`` (row = beams − 1 − ring).
    """
    arr = _records(_read_bytes(path, "nuscenes"), 5, path, "nuscenes")
    return PointCloud(xyz=arr[:, :3], intensity=arr[:, 3], ring=arr[:, 4], ring_order="bottom_up", source=str(path))


DROP_WARN_SHARE = 0.5
"""A scan whose projection drops more than this share of its points gets a warning: a normal
sweep drops ~20-25 % (ego-body returns, several returns per cell: nuScenes 25 %, KITTI 21 %);
a wrong ``--format`` or ``--sensor`` drops 60-85 % (nuScenes read as KITTI: 80 %)."""


def drop_warnings(n_points: int, dropped: dict[str, int], source: str, *, n_beams: int | None = None,
                  ring: np.ndarray | None = None) -> list[str]:
    """Warnings for a projection that lost a large share of the scan (wrong --format / --sensor).

    ``dropped`` are the projection's drop counts (:attr:`RangeImage.dropped`); ``ring`` and
    ``n_beams`` add the check that a ring-labelled scan uses the spec's beam count (a 32-ring scan
    on a 64-beam spec maps every ring to a wrong row without dropping a point). The caller prints
    them (stderr) and reports the counts (``detect --json``: ``"dropped"``).
    """
    out: list[str] = []
    n = max(int(n_points), 1)
    lost = sum(int(v) for v in dropped.values())
    if lost > DROP_WARN_SHARE * n:
        parts = ", ".join(f"{k} {100.0 * v / n:.0f} %" for k, v in dropped.items() if v)
        worst = max(dropped, key=lambda k: dropped[k])
        hint = ("most returns are NaN/inf: a blind, blocked or failed sensor?" if worst == "nonfinite"
                else "wrong --format or --sensor?")
        out.append(
            f"{source}: {100.0 * lost / n:.0f} % of the {n_points} points did not enter the range image ({parts}); "
            f"a normal sweep loses ~20-25 %: {hint}"
        )
    if ring is not None and n_beams is not None and len(ring):
        used = int(ring.max()) + 1
        if used <= 0.75 * n_beams:  # top rings may see only sky, but not a quarter of the beams
            out.append(f"{source}: the scan's rings go up to {used - 1} but the sensor spec has {n_beams} beams: wrong --sensor?")
    return out


def detect_format(path: str | os.PathLike[str]) -> str:
    """Format from the file name: ``.pcd.bin`` → nuscenes, ``.bin`` → kitti, ``.pcd`` → pcd, ``.npy`` → npy."""
    name = Path(path).name.lower()
    if name.endswith(".pcd.bin"):
        return "nuscenes"
    if name.endswith(".bin"):
        return "kitti"
    if name.endswith(".pcd"):
        return "pcd"
    if name.endswith(".npy"):
        return "npy"
    raise PointCloudError(
        f"cannot tell the point format of {str(path)!r} from its suffix; pass format= one of {', '.join(FORMATS)} "
        "(CLI: --format)"
    )


def read_points(path: str | os.PathLike[str], format: str | None = None) -> PointCloud:  # noqa: A002 - CLI name
    """Read a point file; the format comes from the suffix (see :func:`detect_format`) unless given.

    ``format`` is one of ``kitti``, ``nuscenes``, ``pcd``, ``npy`` (needed when the suffix is
    ambiguous, e.g. a nuScenes sweep renamed to ``.bin``).
    """
    fmt = detect_format(path) if format is None else str(format).lower()
    readers = {"kitti": read_kitti_bin, "nuscenes": read_nuscenes_bin, "pcd": read_pcd, "npy": read_npy}
    if fmt not in readers:
        raise PointCloudError(f"format must be one of {', '.join(FORMATS)}, got {format!r}")
    return readers[fmt](path)


# --- writers (round trips, simulated scans) ----------------------------------------------
def _columns(cloud: PointCloud, with_ring: bool) -> np.ndarray:
    n = len(cloud)
    inten = cloud.intensity if cloud.intensity is not None else np.zeros(n, np.float32)
    cols = [cloud.xyz, inten[:, None]]
    if with_ring:
        if cloud.ring is None:
            raise PointCloudError(f"{cloud.source or 'PointCloud'}: this format stores a ring index; the cloud has none")
        cols.append(cloud.ring[:, None].astype(np.float32))
    return np.ascontiguousarray(np.hstack(cols), dtype="<f4")


def write_kitti_bin(cloud: PointCloud, path: str | os.PathLike[str]) -> None:
    """Write x, y, z, intensity as float32 × 4 (KITTI layout); a missing intensity is written as 0."""
    Path(path).write_bytes(_columns(cloud, with_ring=False).tobytes())


def write_nuscenes_bin(cloud: PointCloud, path: str | os.PathLike[str]) -> None:
    """Write float32 × 5 (nuScenes layout); the ring is converted to bottom-up numbering."""
    if cloud.ring is not None and cloud.ring_order != "bottom_up":
        raise PointCloudError(
            f"{cloud.source or 'PointCloud'}: nuScenes rings are bottom-up; this cloud's ring_order is "
            f"{cloud.ring_order!r} (convert the ring with the number of beams first)"
        )
    Path(path).write_bytes(_columns(cloud, with_ring=True).tobytes())


def write_npy(cloud: PointCloud, path: str | os.PathLike[str]) -> None:
    """Write an (N, 4) or (N, 5) float32 array (x, y, z, intensity[, ring as stored])."""
    np.save(Path(path), _columns(cloud, with_ring=cloud.ring is not None), allow_pickle=False)


def ring_to_row(ring: np.ndarray, ring_order: RingOrder, n_beams: int) -> np.ndarray:
    """Range-image row of each ring index (row 0 = top beam): bottom-up rings map to n_beams − 1 − ring."""
    if ring_order == "bottom_up":
        return (n_beams - 1 - ring).astype(np.int32)
    return ring.astype(np.int32)
