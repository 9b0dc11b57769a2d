"""Derive a :class:`~synsimplex.lidar.sensors.LidarSpec` from a ring-labelled scan
(``synsimplex sensors fit``; docs/replay.md "Your sensor").

* beam table: the median inclination ``atan2(z, hypot(x, y))`` of each ring's returns (the median
  is robust to the few returns a ring gets from the ego body or from multipath);
* columns: 2π over the azimuth step between consecutive returns of a ring: the median step,
  refined by the mean over all gaps of 1..4 steps (missing returns make multi-step gaps; the
  mean removes the azimuth jitter), then the median over the rings;
* mount height: the median −z of the lowest ring's returns between 2 and 30 m (that ring sees the
  road around the car on a flat road); pass ``mount_height_m`` when the scan is not on flat road;
* max range: the largest return range, rounded up to 10 m.

A fitted spec is what the sensor did in that scan, not its datasheet: check it against the
manufacturer's table where one exists (``synsimplex sensors``).
"""

from __future__ import annotations

import math

import numpy as np

from synsimplex import libm
from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.sensors import LidarSpec, SpecError

MIN_RETURNS_PER_RING = 20  # fewer returns than this: the ring's median is not a measurement


def ring_inclinations_deg(cloud: PointCloud) -> dict[int, float]:
    """Median inclination (deg) of every ring with at least :data:`MIN_RETURNS_PER_RING` finite returns."""
    ring, xyz = _finite_ring_points(cloud)
    incl = np.degrees(libm.atan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
    out: dict[int, float] = {}
    for r in np.unique(ring):
        sel = incl[ring == r]
        if sel.size >= MIN_RETURNS_PER_RING:
            out[int(r)] = float(np.median(sel))
    return out


def azimuth_columns(cloud: PointCloud) -> int:
    """Columns over 360° from the median azimuth step between consecutive returns of a ring."""
    ring, xyz = _finite_ring_points(cloud)
    az = libm.atan2(xyz[:, 1], xyz[:, 0])
    steps = []
    for r in np.unique(ring):
        a = np.sort(az[ring == r])
        if a.size < MIN_RETURNS_PER_RING:
            continue
        d = np.diff(a)
        d = d[d > 1e-6]  # several returns at one azimuth (dual return) are one column
        if d.size:
            # refine the median step with every gap of 1..4 steps (dropouts), which averages the
            # azimuth jitter out: the median alone is off by the jitter of one pair
            step0 = float(np.median(d))
            k = np.round(d / step0)
            use = (k >= 1) & (k <= 4)
            steps.append(float(d[use].sum() / k[use].sum()))
    if not steps:
        raise PointCloudError(f"{cloud.source}: no ring has {MIN_RETURNS_PER_RING} returns: cannot measure the azimuth step")
    return int(round(2.0 * math.pi / float(np.median(steps))))


def fit_spec(
    cloud: PointCloud,
    *,
    name: str = "fitted",
    mount_height_m: float | None = None,
    rotation_hz: float = 10.0,
) -> LidarSpec:
    """The spec of the sensor that produced ``cloud`` (see the module docstring for each field).

    Raises :class:`PointCloudError` when the cloud has no ring field or too few returns per ring,
    :class:`SpecError` when the fitted table is not a valid beam table (two rings at the same
    median inclination: the ring field is not a laser index).
    """
    incl = ring_inclinations_deg(cloud)
    if len(incl) < 2:
        raise PointCloudError(
            f"{cloud.source}: {len(incl)} ring(s) with >= {MIN_RETURNS_PER_RING} returns; a beam table needs at least 2"
        )
    n_cols = azimuth_columns(cloud)
    ring, xyz = _finite_ring_points(cloud)
    if mount_height_m is None:
        mount_height_m = _mount_height(cloud, ring, xyz, min(incl, key=incl.get))
    rng = np.linalg.norm(xyz, axis=1)
    max_range = float(math.ceil(float(rng.max()) / 10.0) * 10.0)
    degs = sorted(incl.values(), reverse=True)
    try:
        return LidarSpec(
            name=name,
            beam_inclinations_rad=tuple(math.radians(d) for d in degs),
            n_cols=n_cols,
            mount_height_m=float(mount_height_m),
            max_range_m=max(max_range, 10.0),
            rotation_hz=rotation_hz,
            description=f"fitted from {cloud.source}: {len(degs)} rings (median inclination each), {n_cols} columns "
            f"(median azimuth step), mount height {float(mount_height_m):.3f} m",
            beam_table_source=f"fitted from scan: {cloud.source}",
        )
    except SpecError as exc:
        raise SpecError(f"{cloud.source}: the fitted spec is invalid ({exc}); is the ring field a laser index?") from None


def _finite_ring_points(cloud: PointCloud) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(cloud, PointCloud):
        raise PointCloudError(f"fit_spec needs a PointCloud, got {type(cloud).__name__}")
    if cloud.ring is None:
        raise PointCloudError(
            f"{cloud.source}: the scan has no ring field; `sensors fit` needs a ring-labelled scan "
            "(nuScenes .pcd.bin, PCD with a ring field, or an (N, 5) .npy)"
        )
    ok = np.all(np.isfinite(cloud.xyz), axis=1) & (np.linalg.norm(cloud.xyz, axis=1) > 1e-3)
    if not ok.any():
        raise PointCloudError(f"{cloud.source}: no finite return: nothing to fit")
    return cloud.ring[ok], cloud.xyz[ok].astype(np.float64)


def _mount_height(cloud: PointCloud, ring: np.ndarray, xyz: np.ndarray, lowest_ring: int) -> float:
    sel = xyz[ring == lowest_ring]
    horiz = np.hypot(sel[:, 0], sel[:, 1])
    road = sel[(horiz >= 2.0) & (horiz <= 30.0)]
    if road.shape[0] < MIN_RETURNS_PER_RING:
        raise PointCloudError(
            f"{cloud.source}: the lowest ring has {road.shape[0]} returns between 2 and 30 m: "
            "cannot estimate the mount height; pass it (--mount-height M)"
        )
    h = float(np.median(-road[:, 2]))
    if not h > 0:
        raise PointCloudError(f"{cloud.source}: estimated mount height {h:.3f} m is not > 0; pass it (--mount-height M)")
    return h


__all__ = ["MIN_RETURNS_PER_RING", "azimuth_columns", "fit_spec", "ring_inclinations_deg"]
