"""The Foxglove MCAP output of `synsimplex replay --foxglove`, read back with the `mcap` reader."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np

from synsimplex.cli import main
from synsimplex.replay.foxglove import SCHEMAS, TOPICS


def _read(path: Path) -> tuple[dict, dict[str, list[dict]]]:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        channels = {c.topic: (summary.schemas[c.schema_id], c.message_encoding) for c in summary.channels.values()}
        msgs: dict[str, list[dict]] = {t: [] for t in channels}
        for _s, ch, m in reader.iter_messages():
            msgs[ch.topic].append(json.loads(m.data))
    return channels, msgs


def test_foxglove_output_has_the_channels_schemas_and_frames(nuscenes_log, tmp_path: Path, capsys) -> None:
    out = tmp_path / "replay.mcap"
    assert main(["replay", str(nuscenes_log(2)), "--speed", "12", "--json", "--no-progress", "--foxglove", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert not (tmp_path / "replay.mcap.tmp").exists()
    channels, msgs = _read(out)
    assert {t: (s.name, s.encoding, enc) for t, (s, enc) in channels.items()} == {
        t: (name, "jsonschema", "json") for t, name in TOPICS.items()
    }
    for _t, (schema, _enc) in channels.items():
        assert json.loads(schema.data) == SCHEMAS[schema.name]
    assert all(len(m) == 2 for m in msgs.values())  # one message per frame per topic

    # point cloud: 16-byte points x y z class, class in 0..3, as many as entered the range image
    pc = msgs["/lidar/points"][0]
    assert pc["frame_id"] == "ego" and pc["point_stride"] == 16
    assert [f["name"] for f in pc["fields"]] == ["x", "y", "z", "class"]
    pts = np.frombuffer(base64.b64decode(pc["data"]), dtype="<f4").reshape(-1, 4)
    assert len(pts) > 25000 and set(np.unique(pts[:, 3])) <= {0.0, 1.0, 2.0, 3.0}
    assert (pts[:, 3] == 3).any() == bool(doc["frames"][0]["critical"])
    # ground returns lie near the road plane of the ego frame (origin on the road in nuScenes)
    assert abs(float(np.median(pts[pts[:, 3] == 1, 2]))) < 0.3

    # scene: clear-all deletion, one entity per verified obstacle, the braking zone, the ego
    scene = msgs["/safety/scene"][0]
    assert scene["deletions"] == [{"timestamp": {"sec": 0, "nsec": 0}, "type": 1, "id": ""}]
    ids = [e["id"] for e in scene["entities"]]
    assert sum(i.startswith("obstacle/") for i in ids) == doc["frames"][0]["obstacles"]
    assert "ego" in ids and "braking_zone" in ids and sum(i.startswith("ml/") for i in ids) == 69
    assert {"lane/ego", "lane/left", "lane/right"} <= set(ids)
    ego = next(e for e in scene["entities"] if e["id"] == "ego")
    meta = {kv["key"]: kv["value"] for kv in ego["metadata"]}
    assert meta["decision"] == doc["frames"][0]["decision"]
    crit_ids = {f"obstacle/{c['id']}" for c in doc["frames"][0]["critical"]}
    for e in scene["entities"]:
        if e["id"].startswith("obstacle/"):
            (line,) = e["lines"]
            assert line["type"] == 2 and len(line["points"]) % 2 == 0
            assert (line["color"]["a"] == 1.0) == (e["id"] in crit_ids)  # bold = in the braking zone

    # decision channel = the --json record (+ level)
    dec = msgs["/safety/decision"]
    assert [d["decision"] for d in dec] == [f["decision"] for f in doc["frames"]]
    assert [d["level"] for d in dec] == [{"none": 0, "throttle_release": 1, "brake": 2}[f["decision"]] for f in doc["frames"]]


def test_foxglove_unwritable_target_exits_2(nuscenes_log, tmp_path: Path, capsys) -> None:
    target = tmp_path / "no" / "such" / "dir" / "out.mcap"
    assert main(["replay", str(nuscenes_log(1)), "--no-progress", "--foxglove", str(target)]) == 2
    assert "cannot write --foxglove" in capsys.readouterr().err
