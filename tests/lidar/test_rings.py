"""Ring recovery from the native point order of ring-less scans (lidar/rings.py, docs/lidar.md)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from synsimplex.lidar.io import PointCloud, read_kitti_bin, write_kitti_bin
from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
from synsimplex.lidar.range_image import project
from synsimplex.lidar.rings import recover_rings_from_order
from synsimplex.lidar.sensors import get_sensor

KITTI = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "kitti-sample"
needs_kitti = pytest.mark.skipif(not (KITTI / "000000.bin").exists(), reason="shared KITTI sample not present")


def _native_cloud(spec, start_deg: float = 0.2, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A scan laser by laser (top first), each laser's azimuths increasing from ``start_deg``, at
    random ranges; returns (xyz, the true laser index)."""
    rng = np.random.default_rng(seed)
    pts, ring = [], []
    for k, inc in enumerate(spec.beam_inclinations_rad):
        n = int(rng.integers(1500, 2100))
        az = np.radians(start_deg) + np.sort(rng.uniform(0, 2 * math.pi - 0.01, n))
        d = rng.uniform(3.0, 60.0, n)
        pts.append(np.c_[d * math.cos(inc) * np.cos(az), d * math.cos(inc) * np.sin(az), d * math.sin(inc) * np.ones(n)])
        ring.append(np.full(n, k))
    return np.vstack(pts).astype(np.float32), np.concatenate(ring)


def test_native_order_gives_the_true_laser() -> None:
    spec = get_sensor("hdl64")
    xyz, truth = _native_cloud(spec)
    found = recover_rings_from_order(xyz, spec.n_beams)
    assert found.reason == "" and found.n_segments == 64
    np.testing.assert_array_equal(found.ring, truth)


def test_not_native_orders_are_refused() -> None:
    spec = get_sensor("hdl64")
    xyz, _ = _native_cloud(spec, seed=1)
    shuffled = xyz[np.random.default_rng(2).permutation(len(xyz))]
    assert recover_rings_from_order(shuffled).ring is None
    # bottom laser first: the wrap-arounds still cut 64 segments, but the inclinations rise
    by_laser = np.split(xyz, np.flatnonzero(np.diff(np.mod(np.arctan2(xyz[:, 1], xyz[:, 0]), 2 * np.pi)) < -np.pi) + 1)
    flipped = recover_rings_from_order(np.vstack(by_laser[::-1]))
    assert flipped.ring is None and "median inclination" in flipped.reason
    # a laser missing entirely (63 segments): the index would shift every laser below it
    assert "63" in recover_rings_from_order(np.vstack(by_laser[1:])).reason
    # a laser running backwards in azimuth
    back = np.vstack([by_laser[0][::-1]] + by_laser[1:])
    assert recover_rings_from_order(back).ring is None


def test_reader_warns_and_bins_when_not_native(tmp_path: Path) -> None:
    spec = get_sensor("hdl64")
    xyz, truth = _native_cloud(spec, seed=3)
    write_kitti_bin(PointCloud(xyz=xyz), tmp_path / "native.bin")
    back = read_kitti_bin(tmp_path / "native.bin")
    np.testing.assert_array_equal(back.ring, truth)
    assert back.ring_order == "top_down"
    write_kitti_bin(PointCloud(xyz=xyz[::-1].copy()), tmp_path / "reversed.bin")
    with pytest.warns(UserWarning, match=r"reversed\.bin.*binning by inclination"):
        assert read_kitti_bin(tmp_path / "reversed.bin").ring is None
    assert read_kitti_bin(tmp_path / "native.bin", recover_rings=False).ring is None


@needs_kitti
@pytest.mark.parametrize("name", ["000000", "000001", "000002"])
def test_kitti_sweeps_rings_recovered(name: str) -> None:
    cloud = read_kitti_bin(KITTI / f"{name}.bin")
    assert cloud.ring is not None and cloud.ring.min() == 0 and cloud.ring.max() == 63
    ri = project(cloud, get_sensor("hdl64"))
    binned = project(PointCloud(xyz=cloud.xyz), get_sensor("hdl64"))
    assert ri.dropped["off_beam"] == 0 < binned.dropped["off_beam"]
    assert ri.n_valid > binned.n_valid + 10_000  # measured: +15,897 / +12,547 / +16,375 cells


@needs_kitti
def test_recovered_rings_stop_smoothed_ground_phantoms() -> None:
    """000002: with inclination binning the smoothed method clusters ~45 % of the returns that the
    verified rule calls ground beyond 12 m (ring-shaped phantoms); with recovered rings < 1 %."""
    spec = get_sensor("hdl64")
    cloud = read_kitti_bin(KITTI / "000002.bin")
    smoothed = LidarDetector(spec, DetectorConfig(ground_method="smoothed"))
    rates = []
    for c in (cloud, PointCloud(xyz=cloud.xyz)):
        ri = project(c, spec)
        far = np.hypot(ri.xyz[..., 0], ri.xyz[..., 1]) > 12.0
        ground = LidarDetector(spec, DetectorConfig(ground_method="verified")).detect(ri).ground & far
        rates.append(float((ground & (smoothed.detect(ri).labels > 0)).sum() / ground.sum()))
    assert rates[0] < 0.01 and rates[1] > 0.2, rates
