"""`synsimplex replay` on JSONL logs written from the shared sweeps: the JSON contract, the
sensor_to_ego transform, architectures, and the --speed what-if."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from synsimplex.cli import main
from synsimplex.replay.jsonl import JsonlLog
from synsimplex.replay.log import box_footprint
from synsimplex.replay.runner import ReplayConfig, ReplayRunner

SEVERITY = {"none": 0, "throttle_release": 1, "brake": 2}


def _replay_json(capsys, *args: str) -> dict:
    assert main(["replay", *args, "--json", "--no-progress"]) == 0
    return json.loads(capsys.readouterr().out)


def _check_contract(doc: dict, n_frames: int) -> None:
    assert list(doc) == ["frames", "summary"]
    assert len(doc["frames"]) == n_frames
    for f in doc["frames"]:
        assert {"t", "decision", "obstacles", "critical"} <= set(f)
        assert isinstance(f["t"], float) and f["decision"] in SEVERITY and isinstance(f["obstacles"], int)
        for c in f["critical"]:
            assert {"distance", "z_min", "z_max", "zone", "covered"} <= set(c)
            assert all(isinstance(c[k], float) for k in ("distance", "z_min", "z_max"))
            assert c["zone"] in (1, 2, 3, None) and isinstance(c["covered"], bool)
            assert (c["zone"] is None) == c["covered"]  # covered obstacles are not zoned
            assert c["z_min"] <= c["z_max"] and c["distance"] >= 0
    s = doc["summary"]
    assert {"frames", "none", "throttle_release", "brake"} <= set(s)
    assert s["frames"] == n_frames == s["none"] + s["throttle_release"] + s["brake"]
    for d in SEVERITY:
        assert s[d] == sum(f["decision"] == d for f in doc["frames"])
    ts = [f["t"] for f in doc["frames"]]
    assert ts == sorted(ts)


def test_nuscenes_jsonl_contract_and_perfect_ml(nuscenes_log, capsys) -> None:
    doc = _replay_json(capsys, str(nuscenes_log(2)))
    _check_contract(doc, 2)
    f0, f1 = doc["frames"]
    assert f0["obstacles"] > 50 and f0["critical"] == f1["critical"]  # the same sweep twice: same answer
    # an unseen critical obstacle must brake under PS; no unseen critical one must mean "none"
    for f in doc["frames"]:
        unseen = [c for c in f["critical"] if not c["covered"]]
        assert (f["decision"] == "brake") == bool(unseen)


def test_kitti_jsonl_with_annotations(kitti_log, capsys) -> None:
    doc = _replay_json(capsys, str(kitti_log()), "--arch", "ss-m2s")
    _check_contract(doc, 3)
    assert [f["t"] for f in doc["frames"]] == [0.0, 0.1, 0.2]
    # the annotated objects (velodyne frame = ego axes) cover the clusters lying mostly inside them
    log = JsonlLog(kitti_log())
    runner = ReplayRunner(log.header)
    inside = 0
    for frame in log:
        result = runner.step(frame)
        for box in (Polygon(fp) for fp in result.ml_footprints):
            for o in result.obstacles:
                fp = Polygon(o.footprint_xy)
                if fp.intersection(box).area > 0.5 * fp.area:
                    inside += 1
                    assert o.covered, (frame.where, o.obstacle_id, o.coverage)
    assert inside >= 5  # measured: 10 clusters in the 6 annotated boxes of the three sweeps


def _centroid_error_m(log_path: Path, lidar2ego: np.ndarray) -> float:
    """Median distance from each verified obstacle of the raw sweep, moved into ego axes with
    nuScenes' own calibration matrix (an oracle independent of sensor_to_ego), to the nearest
    obstacle the replay placed (ego axes, sensor origin)."""
    log = JsonlLog(log_path)
    frame = next(iter(log))
    runner = ReplayRunner(log.header)
    result = runner.step(frame)
    placed = np.array([Polygon(o.footprint_xy).centroid.coords[0] for o in result.obstacles])
    if placed.size == 0:
        # nothing placed: the frame was refused (a mount this far off puts the corridor's beams
        # outside the road model, issue 18's per-beam monitor), as bad as any placement error
        return math.inf
    # the replay's own detector (same ground method), run on the raw sweep in the sensor frame
    raw = runner.detector.inner.detect(frame.cloud).obstacles
    ref = np.array([o.footprint.centroid.coords[0] for o in raw if o.n_points >= 30])
    moved = ref @ lidar2ego[:2, :2].T
    return float(np.median([np.min(np.hypot(*(placed - p).T)) for p in moved]))


def test_sensor_to_ego_places_the_clusters_like_the_calibration(nuscenes_log, tmp_path: Path, shared_data: Path) -> None:
    lidar2ego = np.array(json.loads((shared_data / "nuscenes-demo" / "annotations.json").read_text())["lidar2ego"])
    good = nuscenes_log(1)
    # the log's yaw is -90° against the calibration's -89.88°: 0.12° moves a cluster 25 m out by
    # ~5 cm, so 8 cm; the mutant below is off by metres
    assert _centroid_error_m(good, lidar2ego) < 0.08
    # mutant: the same log without the yaw (nuScenes' sensor x points right, not forward)
    lines = good.read_text().splitlines()
    header = json.loads(lines[0])
    header["sensor_to_ego"] = {"xyz": header["sensor_to_ego"]["xyz"], "yaw_deg": 0.0}
    bad = tmp_path / "noyaw.jsonl"
    bad.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    assert _centroid_error_m(bad, lidar2ego) > 1.0


def test_m2s_never_more_severe_than_ps_on_the_same_frames(nuscenes_log, capsys) -> None:
    log = str(nuscenes_log(1, boxes=False))  # lanes only: every verified obstacle is unseen, zoned by M2S
    ps = _replay_json(capsys, log, "--arch", "ps", "--speed", "12")
    m2s = _replay_json(capsys, log, "--arch", "ss-m2s", "--speed", "12")
    ss = _replay_json(capsys, log, "--arch", "ss", "--speed", "12")
    for a, b, c in zip(ps["frames"], m2s["frames"], ss["frames"]):
        assert SEVERITY[b["decision"]] <= SEVERITY[a["decision"]]
        assert c["decision"] in SEVERITY
        assert all(x["zone"] in (1, None) for x in a["critical"])  # PS: the whole view is zone 1
        assert {x["zone"] for x in b["critical"]} <= {1, 2, 3, None}


def _annotated_critical(log_path: Path, speed: float) -> list:
    """Critical obstacles of frame 0 that overlap an annotated box (a real object), and the result."""
    log = JsonlLog(log_path)
    runner = ReplayRunner(log.header, ReplayConfig(speed_override_mps=speed))
    frame = next(iter(log))
    result = runner.step(frame)
    return result, [o for o in result.critical if any(Polygon(o.footprint_xy).intersects(b) for b in _boxes())]


_BOXES: list = []


def _boxes() -> list:
    return _BOXES


def test_what_if_speed_makes_a_real_obstacle_critical_and_brakes(nuscenes_log, nuscenes_boxes_ego, capsys) -> None:
    # the ML layer missed everything (no ml field): annotated objects are unseen verified obstacles
    log = nuscenes_log(1, speed=0.5, ml=False)
    sensor_xy = np.array([0.9437, 0.0])
    _BOXES[:] = [Polygon(box_footprint(b, "box", "test") - sensor_xy) for b in nuscenes_boxes_ego]
    slow, real_slow = _annotated_critical(log, 0.5)
    assert real_slow == []  # at walking pace no annotated object is within the braking zone
    fast, real_fast = _annotated_critical(log, 20.0)
    assert real_fast and all(not o.covered and o.zone == 1 for o in real_fast)
    assert fast.decision == "brake"
    doc = _replay_json(capsys, str(log), "--speed", "20")
    assert doc["frames"][0]["decision"] == "brake" and doc["summary"]["brake"] == 1
    ids = {c["id"] for c in doc["frames"][0]["critical"]}
    assert {o.obstacle_id for o in real_fast} <= ids


def test_table_output_and_progress_lines(nuscenes_log, capsys) -> None:
    assert main(["replay", str(nuscenes_log(2, ml=False))]) == 0
    cap = capsys.readouterr()
    assert "replay of" in cap.out and "2 frames:" in cap.out
    assert "replay: 2/2 frames" in cap.err  # not a terminal: a plain progress line on stderr


def test_table_prints_the_reason_whole(capsys) -> None:
    """Issue 21: the table cut reasons mid-word ('ML control already respects the respons')."""
    from types import SimpleNamespace

    from synsimplex.commands.replay import _print_table

    reason = ("ML control already respects the response: throttle released, no brake needed because the nearest "
              "unseen obstacle lies beyond the braking distance at this speed (zone 2, 41.3 m)")
    row = SimpleNamespace(t_s=0.0, speed_mps=10.0, decision="none", obstacles=(), critical=(), reason=reason)
    args = SimpleNamespace(log="drive.jsonl", arch="ss", speed=None)
    _print_table([row], {"frames": 1, "none": 1, "throttle_release": 0, "brake": 0}, args)
    out = capsys.readouterr().out
    why = [line.split("│")[-2].strip() for line in out.splitlines() if line.count("│") >= 7]
    assert " ".join(w for w in why if w) == reason  # every word, whole, in order


def test_wrong_format_in_a_log_warns_once(nuscenes_log, capsys) -> None:
    log = nuscenes_log(2, ml=False)
    log.write_text(log.read_text().replace('"format": "nuscenes"', '"format": "kitti"'))
    assert main(["replay", str(log), "--json", "--no-progress"]) == 0
    cap = capsys.readouterr()
    assert cap.err.count("did not enter the range image") == 1  # once, not once per frame
    frames = json.loads(cap.out)["frames"]
    assert all(any("wrong --format or --sensor" in w for w in f["warnings"]) for f in frames)
