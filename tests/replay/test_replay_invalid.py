"""Invalid drive logs: exit 2 with a message naming the field and the line (parametrized cases
and hypothesis over arbitrary JSON in each field); the parser never raises anything else."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synsimplex.cli import main
from synsimplex.replay.jsonl import parse_frame, parse_header
from synsimplex.replay.log import ReplayLogError, box_footprint

HEADER = {"sensor": "hdl32"}
BOX = {"center_xyz": [10.0, 0.0, 0.8], "size_xyz": [4.5, 1.9, 1.6], "yaw": 0.0}
LANES = [{"role": "ego", "left": [[0, 1.8], [50, 1.8]], "right": [[0, -1.8], [50, -1.8]]}]


def _frame(**over) -> dict:
    doc = {"t": 0.0, "points": "p.npy", "ego": {"speed_mps": 5.0}, "ml": {"obstacles": [BOX], "lanes": LANES}}
    doc.update(over)
    return doc


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    # returns on the hdl32 beams at 10 m (a cloud the sensor could give: no drop warning)
    from synsimplex.lidar.sensors import get_sensor

    rng = np.random.default_rng(0)
    incl = rng.choice(get_sensor("hdl32").inclinations, 2000)
    az = rng.uniform(-np.pi, np.pi, 2000)
    xyz = np.column_stack([10 * np.cos(az), 10 * np.sin(az), 10 * np.tan(incl)])
    np.save(tmp_path / "p.npy", xyz.astype(np.float32))
    return tmp_path


def _write(folder: Path, lines: list) -> Path:
    p = folder / "log.jsonl"
    p.write_text("\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines) + "\n", encoding="utf-8")
    return p


CASES = [
    ([], "the log is empty"),
    (["{not json"], "line 1: malformed JSON at line 1, column 2"),
    ([{}], "header lacks 'sensor'"),
    ([{"sensor": "nosuch"}], "line 1: sensor: unknown sensor 'nosuch'"),
    ([{"sensor": "hdl32", "extra": 1}], "header has unknown key(s) ['extra']"),
    ([{"sensor": "hdl32", "sensor_to_ego": {"xyz": [0, 0]}}], "sensor_to_ego.xyz must be a list of 3 numbers"),
    ([{"sensor": "hdl32", "vehicle": {"width_m": 0}}], "vehicle.width_m must be > 0"),
    ([HEADER], "the log has no frames"),
    ([HEADER, _frame(t="0")], "line 2: t must be a finite number, got '0'"),
    ([HEADER, _frame(), _frame(t=0.0)], "line 3: t must increase"),
    ([HEADER, _frame(ego={"speed_mps": -1})], "line 2: ego.speed_mps must be >= 0"),
    ([HEADER, _frame(ego={"speed_mps": True})], "ego.speed_mps must be a finite number, got True"),
    ([HEADER, {k: v for k, v in _frame().items() if k != "points"}], "line 2: frame lacks 'points'"),
    ([HEADER, _frame(points="missing.bin")], "line 2: points 'missing.bin': kitti file not found"),
    ([HEADER, _frame(format="las")], "line 2: format must be one of"),
    ([HEADER, _frame(ml={"obstacles": [dict(BOX, size_xyz=[4, -1, 1])]})], "ml.obstacles[0].size_xyz must be > 0"),
    ([HEADER, _frame(ml={"obstacles": [{"size_xyz": [1, 1, 1]}]})], "ml.obstacles[0] lacks 'center_xyz'"),
    ([HEADER, _frame(ml={"lanes": [dict(LANES[0], role="left")]})], "ml.lanes has no lane with role 'ego'"),
    ([HEADER, _frame(ml={"lanes": [LANES[0], LANES[0]]})], "ml.lanes[1].role 'ego' appears twice"),
    ([HEADER, _frame(ml={"lanes": [dict(LANES[0], left=[[0, 1]])]})], "ml.lanes[0].left must be a list of at least 2"),
    ([HEADER, _frame(ml={"boxes": []})], "ml has unknown key(s) ['boxes']"),
    ([HEADER, _frame(ego={})], "line 2: ego.speed_mps is missing; log it or pass --speed"),
]


@pytest.mark.parametrize("lines, fragment", CASES)
def test_invalid_jsonl_exits_2_naming_the_field(lines: list, fragment: str, folder: Path, capsys) -> None:
    log = _write(folder, lines)
    assert main(["replay", str(log), "--json", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and fragment in err, err


def test_valid_small_log_passes(folder: Path, capsys) -> None:
    # the same fixture, valid: the cases above fail for their own reason only
    log = _write(folder, [HEADER, _frame(), _frame(t=0.1)])
    assert main(["replay", str(log), "--json", "--no-progress"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["summary"]["frames"] == 2 and cap.err == ""


@pytest.mark.parametrize("extra, fragment", [(["--speed", "-1"], "--speed must be a finite speed"),
                                             (["--speed", "nan"], "--speed must be a finite speed"),
                                             (["--sensor", "hdl32"], "--sensor is for MCAP input")])
def test_invalid_options_exit_2(extra: list, fragment: str, folder: Path, capsys) -> None:
    log = _write(folder, [HEADER, _frame()])
    assert main(["replay", str(log), "--no-progress", *extra]) == 2
    assert fragment in capsys.readouterr().err


def test_missing_log_exits_2(tmp_path: Path, capsys) -> None:
    assert main(["replay", str(tmp_path / "nope.jsonl")]) == 2
    assert "log file not found" in capsys.readouterr().err


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
    max_leaves=8,
)
FIELDS = ["t", "points", "format", "ego", "ml", "ego.speed_mps", "ml.obstacles", "ml.lanes", "box.center_xyz",
          "box.size_xyz", "box.yaw", "lane.role", "lane.left"]


def _set(doc: dict, field: str, value) -> dict:
    doc = json.loads(json.dumps(doc))
    head, _, rest = field.partition(".")
    if head == "box":
        doc["ml"]["obstacles"][0][rest] = value
    elif head == "lane":
        doc["ml"]["lanes"][0][rest] = value
    elif rest:
        doc[head][rest] = value
    else:
        doc[head] = value
    return doc


@given(field=st.sampled_from(FIELDS), value=JSON_VALUES)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_json_in_any_frame_field_is_accepted_or_named(field: str, value, folder: Path) -> None:
    doc = _set(_frame(), field, value)
    try:
        frame = parse_frame(doc, folder, "log line 2")
    except ReplayLogError as exc:
        msg = str(exc)
        assert msg.startswith("log line 2: ")
        leaf = field.split(".")[-1]
        assert (f"{leaf} must" in msg or f"{leaf} has" in msg or f"{leaf}[" in msg or f"{leaf} '" in msg
                or f"{leaf} " in msg), msg  # the message names the field that is wrong
        return
    # accepted: every number that reached the frame is finite, speeds >= 0
    assert math.isfinite(frame.t_s)
    assert frame.speed_mps is None or (math.isfinite(frame.speed_mps) and frame.speed_mps >= 0)
    for fp in frame.ml_footprints or ():
        assert fp.shape == (4, 2) and np.isfinite(fp).all()
    for left, right in (frame.lanes or {}).values():
        assert np.isfinite(left).all() and np.isfinite(right).all()


@given(value=JSON_VALUES)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_json_header_is_accepted_or_named(value, folder: Path) -> None:
    for doc in (value, {"sensor": "hdl32", "sensor_to_ego": value}, {"sensor": "hdl32", "vehicle": value}):
        try:
            header = parse_header(doc, folder, "log line 1")
        except ReplayLogError as exc:
            assert str(exc).startswith("log line 1: ")
            continue
        assert all(math.isfinite(v) for v in header.sensor_to_ego.xyz) and math.isfinite(header.sensor_to_ego.yaw_deg)
        assert header.vehicle.width_m > 0 and header.vehicle.front_overhang_m(header.sensor_to_ego) >= 0


def test_box_footprint_matches_an_independent_rotation() -> None:
    fp = box_footprint({"center_xyz": [1.0, 2.0, 0.0], "size_xyz": [4.0, 2.0, 1.0], "yaw": math.pi / 2}, "b", "w")
    # a 4 x 2 box turned by 90 degrees spans 2 m in x and 4 m in y around (1, 2)
    assert np.allclose(sorted(fp[:, 0]), [0, 0, 2, 2]) and np.allclose(sorted(fp[:, 1]), [0, 0, 4, 4])
