"""Golden detections: the detector's full output on the shared real sweeps (nuScenes HDL-32E and a
KITTI HDL-64E sweep; CC BY-NC-SA, non-commercial), for every registered ground method, pinned by a
digest of the ground mask, the cluster labels and every obstacle record (the ``detect --json``
contract). A refactor or speed-up of the LiDAR kernels that claims "detections unchanged" is checked
here; a change that means to change them updates the digests with
``python -m tests.lidar.test_detect_golden`` and says what changed.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from synsimplex.lidar.ground_methods import METHODS
from synsimplex.lidar.io import read_points
from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
from synsimplex.lidar.sensors import get_sensor

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
SWEEPS = {"nuscenes": ("nuscenes-demo/LIDAR_TOP.pcd.bin", "hdl32"), "kitti-000000": ("kitti-sample/000000.bin", "hdl64")}

#: (sweep, method) -> (obstacles, digest); regenerate with ``python -m tests.lidar.test_detect_golden``
GOLDEN = {
    "kitti-000000/noise_aware": (354, "e5685d4ddbdb585e99798879edaf4613b4b2584232621fd5d9f1a11d09e7d601"),
    "kitti-000000/verified": (602, "d7da2fa95e537f6e05cd16fbbbc3a6342ad5037e432bfc2337248e895b6878bd"),
    "kitti-000000/smoothed": (353, "e56884c3377c7bc02448a78f228261594bd592786e22ab5526a1aefacf457d5b"),
    "nuscenes/noise_aware": (103, "7eae38fa08406d3c4a2e9007e21f384e787699fafab7c689a3f2c8d82d6eebca"),
    "nuscenes/verified": (197, "cd27b36cec2b287652b0a7690d9cffda6be12b931658a5abafbaafc7f44d7f17"),
    "nuscenes/smoothed": (102, "b8980fb059e9f524c3585ab3f156410ee52e5887b0e9a4c798992cdf4ba298d4"),
}


def detection_digest(detection) -> str:
    """sha256 of the ground mask, the labels and the obstacle records (4-decimal, as detect --json)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(detection.ground).tobytes())
    h.update(np.ascontiguousarray(detection.labels).tobytes())
    h.update(json.dumps([o.to_dict() for o in detection.obstacles], sort_keys=True).encode())
    return h.hexdigest()


def _detect(sweep: str, method: str):
    path, sensor = SWEEPS[sweep]
    cloud = read_points(SHARED / path)
    return LidarDetector(get_sensor(sensor), DetectorConfig(ground_method=method)).detect(cloud)


def _skip_without_data() -> None:
    if not SHARED.is_dir():
        pytest.skip("../shared/data is not beside this checkout")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("sweep", sorted(SWEEPS))
def test_detections_match_the_golden_digest(sweep: str, method: str) -> None:
    _skip_without_data()
    det = _detect(sweep, method)
    n, digest = GOLDEN[f"{sweep}/{method}"]
    assert len(det.obstacles) == n
    assert detection_digest(det) == digest, (
        f"{sweep}/{method}: the detections changed; if meant, run python -m tests.lidar.test_detect_golden")


def test_the_digest_sees_one_return_changed() -> None:
    """The oracle can fail: an obstacle's highest return raised by 1 cm changes the digest."""
    _skip_without_data()
    path, sensor = SWEEPS["nuscenes"]
    cloud = read_points(SHARED / path)
    detector = LidarDetector(get_sensor(sensor))
    base = detector.detect(cloud)
    rows, cols = np.nonzero(base.labels == base.labels[base.labels > 0][0])
    top = int(np.argmax(base.range_image.xyz[rows, cols, 2]))
    i = int(base.range_image.point_index[rows[top], cols[top]])
    xyz = cloud.xyz.copy()
    xyz[i, 2] += 0.01
    moved = type(cloud)(xyz=xyz, intensity=cloud.intensity, ring=cloud.ring, ring_order=cloud.ring_order,
                        source=cloud.source)
    assert detection_digest(detector.detect(moved)) != detection_digest(base)


if __name__ == "__main__":  # regenerate GOLDEN (then paste it above)
    for sweep in sorted(SWEEPS):
        for method in METHODS:
            det = _detect(sweep, method)
            print(f'    "{sweep}/{method}": ({len(det.obstacles)}, "{detection_digest(det)}"),')
    sys.exit(0)
