"""Sensor presets with published beam tables, and `sensors fit` (lidar/sensor_fit.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from synsimplex.cli import main
from synsimplex.lidar.io import PointCloud, PointCloudError, read_points
from synsimplex.lidar.sensor_fit import fit_spec
from synsimplex.lidar.sensors import get_sensor, preset_names

NEW_PRESETS = {"vlp-32c": 32, "os1-64": 64, "os1-128": 128, "pandar64": 64}


@pytest.mark.parametrize("name,beams", sorted(NEW_PRESETS.items()))
def test_new_presets_have_their_beam_count_and_a_cited_source(name: str, beams: int) -> None:
    spec = get_sensor(name)
    assert spec.n_beams == beams
    assert np.all(np.diff(spec.inclinations) < 0)  # top-down rows
    assert "datasheet" in spec.description.lower() or "manual" in spec.description.lower()


def test_vlp32c_table_is_the_published_non_uniform_one() -> None:
    degs = np.degrees(get_sensor("vlp-32c").inclinations)
    # the published extremes and the dense band around the horizon (1/3 deg from +1.667 to -4.667)
    assert degs[0] == pytest.approx(15.0) and degs[-1] == pytest.approx(-25.0)
    assert set(np.round(degs, 3)) >= {-15.639, -11.31, -8.843, -7.254, -6.148, 10.333, 4.667}
    steps = -np.diff(degs)
    assert steps.min() == pytest.approx(1 / 3, abs=2e-3) and steps.max() == pytest.approx(25.0 - 15.639)


def test_pandar64_table_endpoints_and_fine_band() -> None:
    degs = np.degrees(get_sensor("pandar64").inclinations)
    assert (degs[0], degs[-1]) == (pytest.approx(14.882), pytest.approx(-24.897))
    fine = -np.diff(degs[5:54])  # +2.028 .. -6.061: the 1/6-degree band
    assert np.all(np.abs(fine - 0.1667) < 0.01)


@pytest.mark.parametrize("name,beams", [("os1-64", 64), ("os1-128", 128)])
def test_ouster_tables_are_uniform_over_45_degrees(name: str, beams: int) -> None:
    degs = np.degrees(get_sensor(name).inclinations)
    assert np.allclose(-np.diff(degs), 45.0 / (beams - 1))
    assert degs[0] == pytest.approx(22.5) and degs[-1] == pytest.approx(-22.5)


def test_sensors_lists_every_preset(capsys) -> None:
    assert main(["sensors", "--json"]) == 0
    names = [s["name"] for s in json.loads(capsys.readouterr().out)]
    assert names == preset_names()
    assert set(NEW_PRESETS) <= set(names)


def _synthetic_scan(spec_name: str, n_cols: int, seed: int = 0) -> tuple[PointCloud, np.ndarray]:
    """Returns of a known beam table on a flat road at 1.8 m (ground rings) and a wall (the rest)."""
    rng = np.random.default_rng(seed)
    incl = get_sensor(spec_name).inclinations
    az = np.arange(n_cols) * 2 * np.pi / n_cols
    rows = []
    for r, b in enumerate(incl[::-1]):  # bottom-up rings
        keep = rng.random(n_cols) > 0.1  # 10 % dropout
        a = az[keep] + rng.normal(0, 1e-5, keep.sum())
        horiz = 1.8 / math.tan(-b) if b < -0.02 else 40.0
        horiz = min(horiz, 40.0)
        x, y = horiz * np.cos(a), horiz * np.sin(a)
        z = np.full(a.size, horiz * math.tan(b))
        rows.append(np.column_stack([x, y, z, np.zeros(a.size), np.full(a.size, r)]))
    arr = np.vstack(rows)
    return PointCloud(xyz=arr[:, :3], intensity=arr[:, 3], ring=arr[:, 4].astype(np.int32), source="synthetic"), incl


def test_fit_recovers_a_known_table_columns_and_height() -> None:
    cloud, incl = _synthetic_scan("vlp-32c", 1800)
    spec = fit_spec(cloud)
    assert spec.n_beams == 32 and spec.n_cols == 1800
    assert np.abs(spec.inclinations - incl).max() < 1e-6
    assert spec.mount_height_m == pytest.approx(1.8, abs=1e-4)


def test_fit_on_the_nuscenes_sweep_is_close_to_the_hdl32_preset(nuscenes_sweep: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "fit.json"
    assert main(["sensors", "fit", str(nuscenes_sweep), "--out", str(out), "--compare", "hdl32"]) == 0
    assert "largest beam difference to hdl32" in capsys.readouterr().err
    fitted = get_sensor(str(out))  # loadable as --sensor
    ref = get_sensor("hdl32")
    assert fitted.n_beams == 32
    assert np.degrees(np.abs(fitted.inclinations - ref.inclinations)).max() < 0.1  # measured 0.069 deg
    assert abs(fitted.n_cols - ref.n_cols) <= 0.01 * ref.n_cols  # measured 1081 vs 1084
    assert fitted.mount_height_m == pytest.approx(ref.mount_height_m, abs=0.1)  # measured 1.87 m


def test_fit_errors_name_the_problem(tmp_path: Path, capsys) -> None:
    xyz = np.random.default_rng(0).normal(size=(500, 3)).astype(np.float32)
    with pytest.raises(PointCloudError, match="no ring field"):
        fit_spec(PointCloud(xyz=xyz))
    with pytest.raises(PointCloudError, match="at least 2"):
        fit_spec(PointCloud(xyz=xyz[:30], ring=np.zeros(30, np.int32)))
    kitti = tmp_path / "a.bin"
    kitti.write_bytes(np.zeros((100, 4), np.float32).tobytes())
    assert main(["sensors", "fit", str(kitti)]) == 2
    assert "no ring field" in capsys.readouterr().err
    assert main(["sensors", "fit", str(kitti), "--mount-height", "-1"]) == 2
    assert "--mount-height" in capsys.readouterr().err


def test_fitted_nuscenes_spec_projects_the_sweep(nuscenes_sweep: Path) -> None:
    from synsimplex.lidar.range_image import project

    cloud = read_points(nuscenes_sweep)
    ri = project(cloud, fit_spec(cloud))
    assert ri.dropped["bad_ring"] == 0 and ri.valid.sum() > 0.9 * len(cloud) - sum(ri.dropped.values())


@pytest.mark.parametrize("name", sorted(NEW_PRESETS))
def test_new_presets_detect_a_car_ahead_end_to_end(name: str) -> None:
    from synsimplex.lidar.pipeline import LidarDetector
    from synsimplex.lidar.raycast import ground_box, simulate

    spec = get_sensor(name)
    cloud = simulate(spec, [ground_box(spec.mount_height_m, 15.0, 0.0, 4.5, 1.9, 1.5)])
    obstacles = LidarDetector(spec).detect(cloud).obstacles
    nearest = min(obstacles, key=lambda o: o.distance_m)
    ground = -spec.mount_height_m
    assert abs(nearest.distance_m - 12.75) < 0.1  # the car's rear face at 15 - 4.5 / 2
    assert nearest.z_min_m < ground + 0.5 and nearest.z_max_m > ground + 1.0  # the face, not a roof or ground strip
