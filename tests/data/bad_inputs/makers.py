"""Hostile files built at test time (issue 21): too big, too deep or binary to keep in the repository.

``tests/bad_inputs.yaml`` names them in a case's ``make:`` list; :func:`make` writes each into the
case's temporary folder (``{tmp}`` in its argv). Every maker is a pure function of its name.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[3]
NUSCENES = (REPO / ".." / "shared" / "data" / "nuscenes-demo" / "LIDAR_TOP.pcd.bin").resolve()
HEADER = {"sensor": "hdl32", "sensor_to_ego": {"xyz": [0.9, 0.0, 1.84], "yaw_deg": -90.0},
          "vehicle": {"width_m": 1.73, "front_m": 3.3}}


def _frame(**over) -> dict:
    return {"t": 0.0, "points": str(NUSCENES), "ego": {"speed_mps": 5.0}, **over}


def _jsonl(path: Path, header: dict, frame_lines: list[str]) -> None:
    path.write_text("\n".join([json.dumps(header), *frame_lines]) + "\n", encoding="utf-8")


def _alias_bomb(key_line: str) -> str:
    """~600 bytes: nine levels of nine aliases each expand to 9^9 = 387 million strings."""
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 9):
        prev, cur = chr(96 + i), chr(97 + i)
        lines.append(f"{cur}: &{cur} [" + ",".join([f"*{prev}"] * 9) + "]")
    return key_line + "\n" + "\n".join("  " + ln for ln in lines) + "\n"


def _small_cloud(n: int = 64) -> np.ndarray:
    rng = np.random.default_rng(0)
    pts = np.zeros((n, 5), dtype="<f4")
    pts[:, :3] = rng.uniform(-20.0, 20.0, (n, 3))
    pts[:, 4] = np.arange(n) % 32
    return pts


def _mcap(path: Path, ml_text: str | None, *, corrupt: bool = False) -> None:
    from mcap_ros2.writer import Writer

    from tests.replay.conftest import POINTCLOUD2_MSGDEF, STRING_MSGDEF, pointcloud2
    from synsimplex.lidar.io import PointCloud

    a = _small_cloud()
    cloud = PointCloud(xyz=a[:, :3], intensity=a[:, 3], ring=a[:, 4].astype(np.int32))
    with path.open("wb") as fh:
        w = Writer(fh)
        pc = w.register_msgdef("sensor_msgs/msg/PointCloud2", POINTCLOUD2_MSGDEF)
        st = w.register_msgdef("std_msgs/msg/String", STRING_MSGDEF)
        for i in range(2):
            t = 10**9 + i * 10**8
            w.write_message("/points", pc, pointcloud2(cloud, t), log_time=t)
            if ml_text is not None:
                w.write_message("/synsimplex/ml", st, {"data": ml_text}, log_time=t)
        w.finish()
    if corrupt:  # flip bytes inside the first zstd frame of a chunk
        data = bytearray(path.read_bytes())
        i = data.find(bytes([0x28, 0xB5, 0x2F, 0xFD]))
        assert i > 0, "no zstd chunk in the MCAP"
        for k in range(i + 8, min(i + 60, len(data))):
            data[k] ^= 0x5A
        path.write_bytes(bytes(data))


def _deep_graph_yaml(depth: int) -> str:
    return "name: deep\nnodes: " + "[" * depth + "a" + "]" * depth + "\nsimplex: {covered: a, monitor: b}\n"


MAKERS = {
    # YAML: aliases, NUL, depth
    "alias_bomb_graph.yaml": lambda p: p.write_text(_alias_bomb("name:") + "nodes: [a]\nsimplex: {covered: a, monitor: b}\n"),
    "alias_bomb_campaign.yaml": lambda p: p.write_text("name: bomb\nscenario: exp1_in_lane\nepisodes: 1\narchitectures: [ps]\n"
                                                       + _alias_bomb("set:")),
    "nul_graph.yaml": lambda p: p.write_bytes(b"name: a\x00b\nnodes: [a]\nsimplex: {covered: a, monitor: b}\n"),
    "deep_graph.yaml": lambda p: p.write_text(_deep_graph_yaml(5000)),
    "deep_graph.json": lambda p: p.write_text('{"name": "deep", "nodes": ' + "[" * 5000 + '"a"' + "]" * 5000 + "}"),
    # JSONL drive logs
    "dup_t.jsonl": lambda p: _jsonl(p, HEADER, ['{"t": 0.0, "t": -5, "points": %s}' % json.dumps(str(NUSCENES))]),
    "huge_speed.jsonl": lambda p: _jsonl(p, HEADER, [json.dumps(_frame()).replace('"speed_mps": 5.0', '"speed_mps": ' + "9" * 400)]),
    "huge_t.jsonl": lambda p: _jsonl(p, HEADER, [json.dumps(_frame()).replace('"t": 0.0', '"t": ' + "9" * 400)]),
    "deep_ml.jsonl": lambda p: _jsonl(p, HEADER, [json.dumps(_frame())[:-1] + ', "ml": ' + "[" * 100_000 + "]" * 100_000 + "}"]),
    "front_1e9.jsonl": lambda p: _jsonl(p, {**HEADER, "vehicle": {"width_m": 1.73, "front_m": 1e9}}, [json.dumps(_frame())]),
    "front_40.jsonl": lambda p: _jsonl(p, {**HEADER, "vehicle": {"width_m": 1.73, "front_m": 40}}, [json.dumps(_frame())]),
    "occlusion_40.jsonl": lambda p: _jsonl(p, {**HEADER, "vehicle": {"width_m": 1.73, "self_occlusion_m": 40}},
                                           [json.dumps(_frame())]),
    "box_2e9.jsonl": lambda p: _jsonl(p, HEADER, [json.dumps(_frame(ml={"obstacles": [
        {"center_xyz": [10.0, 0.0, 0.5], "size_xyz": [2e9, 2e9, 2e9], "yaw": 0.0}]}))]),
    "ring_1e9.jsonl": lambda p: (_ring_file(p.with_name("ring.pcd.bin")),
                                 _jsonl(p, HEADER, [json.dumps(_frame(points="ring.pcd.bin"))])),
    # MCAP / rosbag
    "corrupt_zstd.mcap": lambda p: _mcap(p, None, corrupt=True),
    "deep_ml.mcap": lambda p: _mcap(p, "[" * 100_000 + "]" * 100_000),
    "huge_ml.mcap": lambda p: _mcap(p, '{"obstacles": [{"center_xyz": [' + "9" * 400 + ', 0, 0], "size_xyz": [1, 1, 1]}]}'),
    "victim.mcap": lambda p: _mcap(p, None),
    "random.bag": lambda p: p.write_bytes(np.random.default_rng(1).bytes(3000)),
    # a campaign folder whose records.jsonl is corrupt before its last line
    "corrupt_campaign": lambda p: (p.mkdir(), (p / "records.jsonl").write_bytes(b"{not json\n" + b'{"key": "x"}\n')),
    # a PCD header asking for a 1e12-value field in a 150-byte file (numpy: "dimension does not fit")
    "huge_count.pcd": lambda p: p.write_bytes(b"VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\n"
                                              b"COUNT 1 1 1 1000000000000\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n"
                                              + bytes(16)),
    # a KITTI scan in no laser order: reading it warns (UserWarning) before anything else fails
    "shuffled.bin": lambda p: p.write_bytes(_small_cloud(512)[:, :4].tobytes()),
}


def _ring_file(path: Path) -> None:
    pts = _small_cloud()
    pts[0, 4] = 1e9  # exactly representable in float32
    path.write_bytes(pts.tobytes())


def make(names: list[str], folder: Path) -> None:
    for name in names:
        MAKERS[name](Path(folder) / name)
