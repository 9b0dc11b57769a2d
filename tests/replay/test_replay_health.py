"""Sensor health on real sweeps (issue 11): the ego's own body hides the lowest beams of a
roof-mounted LiDAR, so the health check must not expect ground returns there (a per-vehicle
self-occlusion distance), while a real blackout ahead must still make the layer brake.
Data: the shared nuScenes sweep (CC BY-NC-SA, non-commercial)."""

from __future__ import annotations

import json

import numpy as np

from synsimplex.cli import main
from synsimplex.replay.jsonl import JsonlLog
from synsimplex.replay.log import BONNET_HEIGHT_M
from tests.replay.conftest import NUSCENES_POSE, NUSCENES_VEHICLE


def _replay(capsys, log) -> dict:
    assert main(["replay", str(log), "--json", "--no-progress"]) == 0
    return json.loads(capsys.readouterr().out)


def _rewrite_header(log, **vehicle) -> None:
    lines = log.read_text().splitlines()
    header = json.loads(lines[0])
    header["vehicle"] = {**header["vehicle"], **vehicle}
    log.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")


def test_default_self_occlusion_is_the_ray_over_the_bonnet(nuscenes_log):
    header = JsonlLog(nuscenes_log(1)).header
    o = NUSCENES_VEHICLE["front_m"] - NUSCENES_POSE["xyz"][0]
    h = header.spec.mount_height_m
    assert abs(header.vehicle.self_occlusion(header.sensor_to_ego, h) - o * h / (h - BONNET_HEIGHT_M)) < 1e-9


def test_real_sweep_is_healthy_only_with_the_vehicle_self_occlusion(nuscenes_log, capsys):
    """With the body's self-occlusion the real sweep is healthy (no lidar-health fault); the mutant
    without it (0 m: every flat-ground cell expected) calls the hood-hidden beams a dropout."""
    log = nuscenes_log(1, ml=False)
    frame = _replay(capsys, log)["frames"][0]
    assert frame["fault"] is None, frame["reason"]
    _rewrite_header(log, self_occlusion_m=0.0)
    frame = _replay(capsys, log)["frames"][0]
    assert frame["fault"] == "lidar health" and frame["decision"] == "brake", frame["reason"]


def test_front_blackout_in_a_real_sweep_brakes(nuscenes_log, tmp_path, capsys):
    """A 20° sector ahead of the ego (NaN returns) in the real sweep: the layer cannot see the
    corridor there and brakes, whatever the self-occlusion (issue 11 item 1)."""
    from synsimplex.lidar.io import read_points

    log = nuscenes_log(1, ml=False)
    cloud = read_points(str(tmp_path / "LIDAR_TOP.pcd.bin"))
    xyz = cloud.xyz.astype(np.float32).copy()
    # ego forward = sensor +y for nuScenes (sensor_to_ego yaw -90°: x_ego = y_sensor), bearing +90°
    bearing = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))
    xyz[np.abs(bearing - 90.0) < 10.0] = np.nan
    np.save(tmp_path / "blackout.npy", xyz)
    lines = log.read_text().splitlines()
    frame = json.loads(lines[1])
    frame.update({"points": "blackout.npy", "format": "npy"})
    log.write_text("\n".join([lines[0], json.dumps(frame)]) + "\n")
    out = _replay(capsys, log)["frames"][0]
    assert out["decision"] == "brake" and out["fault"] == "lidar health", out["reason"]
