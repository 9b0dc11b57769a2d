"""Recall of the detector on the real nuScenes sweep against its annotated boxes.

Definitions (docs/lidar.md, "Recall on the real nuScenes sweep"):

* a box is **covered** when one obstacle has ≥ 3 returns inside the box grown by 10 cm
  (:func:`synsimplex.lidar.obstacles.covering_obstacle`);
* **all**: every annotated box except the class ``ignored``;
* **visible**: ≥ 10 annotated LiDAR returns (the minimum cluster size; fewer can never be a cluster,
  and occlusion is not part of the detectability model);
* **in envelope**: visible, and the box's height is at least the guaranteed-detection height
  ``detectability.box_required_height`` for its footprint and yaw, evaluated on flat ground at
  the box's own base (sensor height = −z of the box bottom). The nuScenes LIDAR_TOP is pitched
  ~1.4° (lidar2ego), so the ground ahead lies up to ~1 m above the nominal −1.84 m plane in the
  LiDAR frame; the box base is the best local ground estimate.

The measured figures are asserted with a small margin, so a regression (one more missed box in a
group of ~14) fails. Run ``python tests/lidar/test_nuscenes_real.py`` to print the tables.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

from synsimplex.lidar.detectability import box_required_height
from synsimplex.lidar.io import read_points
from synsimplex.lidar.annotated_boxes import AnnotatedBox, covering_obstacle, load_annotations
from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
from synsimplex.lidar.raycast import ground_box
from synsimplex.lidar.sensors import LidarSpec, get_sensor

VISIBLE_MIN_POINTS = 10
BANDS_M = ((0.0, 10.0), (10.0, 20.0), (20.0, 30.0), (30.0, 50.0), (50.0, 100.0))


@dataclass(frozen=True)
class BoxResult:
    box: AnnotatedBox
    covered: bool
    visible: bool
    in_envelope: bool
    h_req_m: float


def in_envelope(spec: LidarSpec, box: AnnotatedBox, method: str) -> tuple[bool, float]:
    base_h = -(box.center_xyz[2] - 0.5 * box.size_xyz[2])  # sensor height above the box base
    if base_h <= 0:
        return False, float("inf")
    local = spec.with_mount_height(base_h)
    # 1 µm clearance: ground_box's centre arithmetic may put the bottom a rounding error below z = −H
    gb = ground_box(base_h, box.center_xyz[0], box.center_xyz[1], *box.size_xyz, yaw_rad=box.yaw_rad, gap_m=1e-6)
    h_req = box_required_height(local, gb, config=DetectorConfig(ground_method=method))
    return box.size_xyz[2] >= h_req, float(h_req)


def evaluate(sweep: Path, annotations: Path, method: str) -> tuple[list[BoxResult], int]:
    spec = get_sensor("hdl32")
    det = LidarDetector(spec, DetectorConfig(ground_method=method)).detect(read_points(sweep))
    boxes, _ = load_annotations(str(annotations))
    out = []
    for b in boxes:
        if b.label == "ignored":
            continue
        visible = b.valid and b.num_lidar_pts >= VISIBLE_MIN_POINTS
        env, h_req = in_envelope(spec, b, method) if visible else (False, float("nan"))
        out.append(BoxResult(b, covering_obstacle(b, det.obstacles) is not None, visible, env, h_req))
    return out, len(det.obstacles)


def recall(results: list[BoxResult], group: str) -> tuple[int, int]:
    sel = [r for r in results if group == "all" or (group == "visible" and r.visible) or (group == "in envelope" and r.in_envelope)]
    return sum(r.covered for r in sel), len(sel)


def _fmt(k: int, n: int) -> str:
    return f"{k}/{n} ({k / n:.2f})" if n else "–"


def tables(results: list[BoxResult]) -> str:
    lines = ["| group | all | visible (≥ 10 pts) | in envelope |", "|---|---|---|---|"]
    lines.append("| **total** | " + " | ".join(_fmt(*recall(results, g)) for g in ("all", "visible", "in envelope")) + " |")
    by_class: dict[str, list[BoxResult]] = defaultdict(list)
    for r in results:
        by_class[r.box.label].append(r)
    for label in sorted(by_class):
        lines.append(f"| {label} | " + " | ".join(_fmt(*recall(by_class[label], g)) for g in ("all", "visible", "in envelope")) + " |")
    for lo, hi in BANDS_M:
        band = [r for r in results if lo <= r.box.distance_m < hi]
        lines.append(f"| {lo:.0f}–{hi:.0f} m | " + " | ".join(_fmt(*recall(band, g)) for g in ("all", "visible", "in envelope")) + " |")
    return "\n".join(lines)


# measured (verified / smoothed): see docs/lidar.md; asserted with a margin below
EXPECTED = {
    "verified": {"all": 0.32, "visible": 0.85, "in envelope": 0.90},
    "smoothed": {"all": 0.17, "visible": 0.75},
}


@pytest.mark.parametrize("method", ["verified", "smoothed"])
def test_recall_on_the_real_sweep(method: str, nuscenes_sweep: Path, nuscenes_annotations: Path) -> None:
    results, _ = evaluate(nuscenes_sweep, nuscenes_annotations, method)
    assert len(results) == 68
    for group, floor in EXPECTED[method].items():
        k, n = recall(results, group)
        assert n > 0 and k / n >= floor, f"{method} recall on {group} boxes: {k}/{n} < {floor}\n{tables(results)}"


def test_envelope_boxes_are_the_visible_near_ones(nuscenes_sweep: Path, nuscenes_annotations: Path) -> None:
    results, _ = evaluate(nuscenes_sweep, nuscenes_annotations, "verified")
    env = [r for r in results if r.in_envelope]
    assert 10 <= len(env) <= 16
    assert all(r.visible and r.box.size_xyz[2] >= r.h_req_m for r in env)
    # the large, close objects are inside and found: the truck at 10.6 m, the car at 19.3 m
    for label, lo, hi in (("truck", 10.0, 11.0), ("car", 19.0, 20.0)):
        (r,) = [r for r in results if r.box.label == label and lo <= r.box.distance_m < hi]
        assert r.in_envelope and r.covered


if __name__ == "__main__":  # print the tables for docs/lidar.md
    here = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "nuscenes-demo"
    for m in ("verified", "smoothed"):
        res, n_obs = evaluate(here / "LIDAR_TOP.pcd.bin", here / "annotations.json", m)
        print(f"\n### {m} ({n_obs} obstacles)\n")
        print(tables(res))
    sys.exit(0)
