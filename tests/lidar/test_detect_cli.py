"""`synsimplex detect`: JSON contract, table, picture, annotations, errors (exit 2)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from synsimplex.cli import main
from synsimplex.lidar.io import PointCloud, PointCloudError, write_kitti_bin, write_pcd
from synsimplex.lidar.raycast import ground_box, simulate
from synsimplex.lidar.sensors import get_sensor


def test_json_contract_on_the_real_sweep(nuscenes_sweep: Path, capsys, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    # the nuScenes car: forward is +90° in LIDAR_TOP's frame, the body hides the ground within ~5.4 m
    assert main(["detect", str(nuscenes_sweep), "--sensor", "hdl32", "--json", "--forward", "90",
                 "--self-occlusion", "5.4"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == ["obstacles", "timing_ms", "points", "dropped", "health"]  # contract keys first, additive after
    assert doc["health"]["verdict"] == "ok"
    assert set(doc["timing_ms"]) == {"projection", "ground", "clustering", "obstacles", "total"}
    assert len(doc["obstacles"]) > 50
    dists = [o["distance"] for o in doc["obstacles"]]
    assert dists == sorted(dists)  # nearest first
    ids = [o["id"] for o in doc["obstacles"]]
    assert len(set(ids)) == len(ids) and all(isinstance(i, int) and i > 0 for i in ids)
    assert doc["points"] == 34688
    assert set(doc["dropped"]) == {"nonfinite", "too_close", "out_of_range", "off_beam", "bad_ring", "duplicate_cell"}
    assert doc["points"] - sum(doc["dropped"].values()) > 25000  # what entered the image
    assert "warning" not in capsys.readouterr().err  # a normal sweep (25 % dropped) is not warned about
    for o in doc["obstacles"]:
        assert list(o) == ["id", "footprint", "z_min", "z_max", "points", "distance"]
        poly = Polygon(o["footprint"])
        assert poly.is_valid and poly.area > 0
        assert o["z_min"] <= o["z_max"] and o["points"] >= 10 and o["distance"] >= 0
    assert not list(tmp_path.iterdir())  # --json alone writes no picture


def test_wrong_format_or_sensor_warns_on_stderr(nuscenes_sweep: Path, capsys) -> None:
    # nuScenes' 5-float records read as KITTI's 4-float records: 81 % of the points are lost
    assert main(["detect", str(nuscenes_sweep), "--sensor", "hdl32", "--format", "kitti", "--json", "--no-image"]) == 0
    cap = capsys.readouterr()
    assert "warning:" in cap.err and "did not enter the range image" in cap.err and "wrong --format or --sensor" in cap.err
    doc = json.loads(cap.out)
    assert sum(doc["dropped"].values()) > 0.5 * doc["points"]
    # a 32-ring sweep on a 64-beam spec drops nothing but maps rings to wrong rows
    assert main(["detect", str(nuscenes_sweep), "--sensor", "hdl64", "--json", "--no-image"]) == 0
    assert "rings go up to 31 but the sensor spec has 64 beams" in capsys.readouterr().err


def test_table_picture_and_annotations(nuscenes_sweep: Path, capsys, tmp_path: Path) -> None:
    assert main(["detect", str(nuscenes_sweep), "--sensor", "hdl32", "--out", str(tmp_path), "--rows", "5"]) == 0
    out = capsys.readouterr().out
    assert "obstacles in LIDAR_TOP.pcd.bin" in out and "distance m" in out
    # annotations.json next to the scan: what the count counts, and that real_data's recall differs (issue 21)
    assert "annotated boxes covered: 13/69: every box in the file, at any distance" in " ".join(out.split())
    assert "experiments/real_data.py" in out
    png = tmp_path / "LIDAR_TOP-bev.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # smoothed + explicit picture path + options
    img = tmp_path / "s.png"
    args = ["detect", str(nuscenes_sweep), "--sensor", "hdl32", "--ground-method", "smoothed", "--image", str(img),
            "--beta", "8", "--ground-angle", "12", "--min-cluster", "5", "--max-cluster", "5000", "--mount-height", "1.9"]
    assert main(args) == 0 and img.exists()


def test_format_override_and_other_formats(tmp_path: Path, capsys, nuscenes_sweep: Path) -> None:
    spec = get_sensor("hdl64")
    cloud = simulate(spec, [ground_box(spec.mount_height_m, 10.0, 0.0, 4.5, 1.9, 1.5)])
    write_kitti_bin(cloud, tmp_path / "scan.bin")
    with pytest.raises(PointCloudError, match="top_down"):  # PCD rings are bottom-up
        write_pcd(cloud, tmp_path / "scan.pcd")
    write_pcd(PointCloud(xyz=cloud.xyz), tmp_path / "scan.pcd")  # no ring: binned by inclination
    for name in ("scan.bin", "scan.pcd"):
        assert main(["detect", str(tmp_path / name), "--sensor", "hdl64", "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        near = min(doc["obstacles"], key=lambda o: o["distance"])
        assert near["distance"] == pytest.approx(7.75, abs=0.05)  # the car's rear face at x = 10 − 2.25
    # a nuScenes sweep renamed to .bin is read as KITTI unless told
    renamed = tmp_path / "sweep.bin"
    shutil.copy(nuscenes_sweep, renamed)
    assert main(["detect", str(renamed), "--sensor", "hdl32", "--format", "nuscenes", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["obstacles"]) > 50


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--sensor", "hdl99"], "unknown sensor 'hdl99'"),
        (["--sensor", "hdl32", "--ground-angle", "95"], "ground_angle_deg must be in"),
        (["--sensor", "hdl32", "--min-cluster", "50", "--max-cluster", "10"], "min_cluster_size"),
        (["--sensor", "hdl32", "--smooth-window", "4"], "smooth_window"),
        (["--sensor", "hdl32", "--mount-height", "-1"], "--mount-height"),
    ],
)
def test_bad_options_exit_2(extra: list[str], match: str, nuscenes_sweep: Path, capsys) -> None:
    assert main(["detect", str(nuscenes_sweep), *extra, "--json"]) == 2
    assert match in capsys.readouterr().err


def test_bad_files_exit_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "odd.bin"
    bad.write_bytes(b"\0" * 18)
    assert main(["detect", str(bad), "--sensor", "hdl64"]) == 2
    err = capsys.readouterr().err
    assert "odd.bin" in err and "18 bytes" in err and "kitti" in err
    assert main(["detect", str(tmp_path / "none.pcd.bin"), "--sensor", "hdl32"]) == 2
    assert "not found" in capsys.readouterr().err
    np.save(tmp_path / "wide.npy", np.zeros((5, 7)))
    assert main(["detect", str(tmp_path / "wide.npy"), "--sensor", "hdl32"]) == 2
    assert "(N, 3..5)" in capsys.readouterr().err
    ann = tmp_path / "ann.json"
    ann.write_text("{}")
    np.save(tmp_path / "ok.npy", np.array([[5.0, 0, -1.0]] * 3))
    assert main(["detect", str(tmp_path / "ok.npy"), "--sensor", "hdl32", "--annotations", str(ann), "--no-image"]) == 2
    assert "'boxes' list" in capsys.readouterr().err


def test_help(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["detect", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for word in ("--format", "--mount-height", "--ground-method", "--beta", "--annotations", "pcd.bin", "examples"):
        assert word in out


def test_bench_lidar_smoke(nuscenes_sweep: Path, capsys) -> None:
    """Structure only (timings are figures, not pass/fail): both frames, the three ground methods
    (the default noise_aware first), rays/s."""
    assert main(["bench", "lidar", "--scan", str(nuscenes_sweep), "--repeats", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [(c["frame"].split()[0], c["method"]) for c in res["cases"]] == [
        ("LIDAR_TOP.pcd.bin", "noise_aware"), ("LIDAR_TOP.pcd.bin", "verified"), ("LIDAR_TOP.pcd.bin", "smoothed"),
        ("simulated", "noise_aware"), ("simulated", "verified"), ("simulated", "smoothed"),
    ]
    assert all(c["obstacles"] > 0 and c["median_ms"]["total"] > 0 for c in res["cases"])
    assert res["raycast"]["rays"] == 64 * 2048 and res["raycast"]["rays_per_s"] > 0
    assert main(["bench", "lidar", "--repeats", "0"]) == 2


def test_json_health_verdict_blind_file_and_real_sweep(nuscenes_sweep: Path, capsys, tmp_path: Path) -> None:
    """Issue 11: a blind sensor must not read as an empty road. An all-NaN KITTI file is judged
    blind (and warned about); the real sweep is healthy once the car's forward azimuth (+90° in
    nuScenes' LIDAR_TOP frame) and the body's self-occlusion are given; without the occlusion the
    hood-hidden lowest beams make the check refuse it (the check is not blind to missing cells)."""
    blind = tmp_path / "allnan.bin"
    np.full((5000, 4), np.nan, dtype=np.float32).tofile(blind)
    assert main(["detect", str(blind), "--sensor", "hdl32", "--json", "--no-image"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc["obstacles"] == [] and doc["health"]["verdict"] == "blind" and not doc["health"]["ok"]
    assert doc["dropped"]["nonfinite"] == 5000 and "sensor health" in cap.err
    base = ["detect", str(nuscenes_sweep), "--sensor", "hdl32", "--json", "--no-image", "--forward", "90"]
    assert main([*base, "--self-occlusion", "5.4"]) == 0
    assert json.loads(capsys.readouterr().out)["health"]["ok"]
    assert main(base) == 0
    assert not json.loads(capsys.readouterr().out)["health"]["ok"]
    assert main([*base, "--self-occlusion", "-1"]) == 2


def test_table_shows_the_sensor_health_verdict(nuscenes_sweep: Path, capsys) -> None:
    """Issue 21: the README promises the verdict for the table too, not only with --json; it is
    the JSON's verdict (healthy with the car's forward and self-occlusion, a dropout without)."""
    base = ["detect", str(nuscenes_sweep), "--sensor", "hdl32", "--no-image", "--rows", "1", "--forward", "90"]
    assert main([*base, "--self-occlusion", "5.4"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "sensor health: ok, braking corridor ahead (--forward 90 deg): 662/704 corridor cells valid" in out
    assert main(base) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "sensor health: DROPOUT, braking corridor ahead (--forward 90 deg): dropout: 968/1860" in out
    assert "a safety layer would brake" in out
