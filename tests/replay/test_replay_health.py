"""Sensor health on real sweeps (issue 11): the ego's own body hides the lowest beams of a
roof-mounted LiDAR, so the health check must not expect ground returns there (a per-vehicle
self-occlusion distance), while a real blackout ahead must still make the layer brake.
Data: the shared nuScenes sweep (CC BY-NC-SA, non-commercial)."""

from __future__ import annotations

import json

import numpy as np
import pytest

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


# --- the per-beam conformance monitor in replay (issue 18) ---------------------------------------

def _sim_log(tmp_path, xyz: np.ndarray, speed: float, name: str = "sim"):
    """A one-frame JSONL log of a simulated hdl32 sweep (sensor frame = ego axes, no body)."""
    from tests.replay.conftest import write_jsonl

    np.save(tmp_path / f"{name}.npy", xyz.astype(np.float32))
    header = {"sensor": "hdl32", "sensor_to_ego": {"xyz": [0.0, 0.0, 1.84], "yaw_deg": 0.0},
              "vehicle": {"width_m": 2.0, "front_m": 2.4, "self_occlusion_m": 0.0}}
    frame = {"t": 0.0, "points": f"{name}.npy", "format": "npy", "ego": {"speed_mps": speed}}
    return write_jsonl(tmp_path / f"{name}.jsonl", header, [frame])


def _box_cloud(fault=None, noise_std_m: float = 0.0):
    """hdl32 sweep with a 4.5 x 1.8 x 1.0 m box whose rear face is 23 m ahead (d_det(1.0 m) = 28.8 m)."""
    from synsimplex.lidar.boxes import ground_box
    from synsimplex.lidar.raycast import simulate
    from synsimplex.lidar.sensors import get_sensor
    from synsimplex.sim.lidar_faults import apply_fault

    spec = get_sensor("hdl32")
    cloud = simulate(spec, [ground_box(spec.mount_height_m, 25.25, 0.0, 4.5, 1.8, 1.0)],
                     noise_std_m=noise_std_m, rng=np.random.default_rng(0))
    return apply_fault(cloud, fault, spec.n_beams).xyz


def _no_beam_check(monkeypatch):
    """The mutant: the replay's safety layer without the per-beam check."""
    import synsimplex.replay.runner as runner

    original = runner.SafetyConfig.for_architecture

    def without(arch, **kw):
        return original(arch, **kw, health_beam_check=False)

    monkeypatch.setattr(runner.SafetyConfig, "for_architecture", staticmethod(without))


FAULTS = {
    "dead row 10": ({"dead_rows": (10,)}, "dead beam"),
    "95 m ahead": ({"max_range_sector_deg": 20.0}, "beyond the road model"),
    "+3 m bias": ({"range_bias_m": 3.0}, "beyond the road model"),
    "x1.3 scale": ({"range_scale": 1.3}, "beyond the road model"),
    "x0.7 scale": ({"range_scale": 0.7}, "ground above the road model"),
}


def test_intact_box_frame_brakes(tmp_path, capsys):
    for speed in (15.0, 16.5):
        out = _replay(capsys, _sim_log(tmp_path, _box_cloud(), speed))["frames"][0]
        assert out["decision"] == "brake" and out["fault"] is None, out["reason"]


@pytest.mark.parametrize("name", list(FAULTS))
@pytest.mark.parametrize("speed", [15.0, 16.5])
def test_faulty_frames_brake_naming_the_test(tmp_path, capsys, name, speed):
    from synsimplex.sim.lidar_faults import SensorFault

    kw, test = FAULTS[name]
    out = _replay(capsys, _sim_log(tmp_path, _box_cloud(SensorFault(**kw)), speed))["frames"][0]
    assert out["decision"] == "brake" and out["fault"] == "lidar health" and test in out["reason"], out["reason"]
    assert "beam row" in out["reason"]


@pytest.mark.parametrize("name", ["dead row 10", "95 m ahead", "x1.3 scale"])
def test_faulty_frames_without_the_per_beam_check_miss_the_box(tmp_path, capsys, monkeypatch, name):
    """Mutant: the corridor-wide tests pass these frames and the box is gone: decision none."""
    from synsimplex.sim.lidar_faults import SensorFault

    _no_beam_check(monkeypatch)
    out = _replay(capsys, _sim_log(tmp_path, _box_cloud(SensorFault(**FAULTS[name][0])), 16.0))["frames"][0]
    assert out["decision"] == "none" and out["fault"] is None, out["reason"]


def test_noise_above_the_proofs_bound_brakes_in_replay(tmp_path, capsys):
    out = _replay(capsys, _sim_log(tmp_path, _box_cloud(noise_std_m=0.05), 16.0))["frames"][0]
    assert out["decision"] == "brake" and out["fault"] == "lidar health" and "range noise" in out["reason"]


def test_real_sweep_with_the_front_at_95_m_brakes(nuscenes_log, tmp_path, capsys, monkeypatch):
    """The nuScenes sweep with every return within ±20° of ahead moved along its ray to 95 m: the
    car 35.8 m ahead is gone; the monitor puts the frame out of the domain. Mutant: healthy."""
    from synsimplex.lidar.io import read_points

    log = nuscenes_log(1, ml=False)
    xyz = read_points(str(tmp_path / "LIDAR_TOP.pcd.bin")).xyz.astype(np.float64)
    ahead = np.abs(np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0])) - 90.0) <= 20.0
    xyz[ahead] *= (95.0 / np.linalg.norm(xyz[ahead], axis=1))[:, None]
    np.save(tmp_path / "far.npy", xyz.astype(np.float32))
    lines = log.read_text().splitlines()
    frame = json.loads(lines[1])
    frame.update({"points": "far.npy", "format": "npy"})
    log.write_text("\n".join([lines[0], json.dumps(frame)]) + "\n")
    out = _replay(capsys, log)["frames"][0]
    assert out["decision"] == "brake" and out["fault"] == "lidar health" and "beyond the road model" in out["reason"]
    _no_beam_check(monkeypatch)
    assert _replay(capsys, log)["frames"][0]["fault"] is None
