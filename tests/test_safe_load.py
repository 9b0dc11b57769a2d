"""synsimplex.safe_load and the readers built on it (issue 21): arbitrary bytes and arbitrary
JSON/YAML values give a valid result or the project's Error — never a traceback — and every
limit is refused with one line naming the source.

Oracles are independent of the readers: ``json``'s own encoder builds the documents, Python's
structural comparison checks round trips, and the limits are checked on documents built to sit
just inside and just outside them.
"""

from __future__ import annotations

import json
import string
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synsimplex.errors import Error
from synsimplex.safe_load import (
    MAX_DEPTH,
    MAX_INT_DIGITS,
    LoadError,
    OutputPathError,
    check_output_path,
    iter_json_lines,
    load_file,
    load_json,
    load_yaml,
)

_SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

_scalars = st.one_of(st.none(), st.booleans(), st.integers(-(10**18), 10**18),
                     st.floats(allow_nan=False, allow_infinity=False), st.text(string.printable, max_size=20))
_values = st.recursive(_scalars, lambda kids: st.one_of(
    st.lists(kids, max_size=4), st.dictionaries(st.text(string.ascii_letters, min_size=1, max_size=8), kids, max_size=4)),
    max_leaves=25)


def _one_line_error(fn, *args):
    """``fn(*args)`` or the project's Error with a one-line message; anything else fails the test."""
    try:
        return fn(*args)
    except Error as exc:
        assert "\n" not in str(exc), str(exc)
        return exc


# --- the module's own readers -------------------------------------------------------------------
@_SETTINGS
@given(st.binary(max_size=400))
def test_arbitrary_bytes_never_raise_anything_but_the_error(data):
    _one_line_error(load_json, data, "x.json")
    _one_line_error(load_yaml, data, "x.yaml")


@_SETTINGS
@given(_values)
def test_json_values_round_trip_through_both_loaders(value):
    text = json.dumps(value)
    assert load_json(text, "x.json") == value
    got = _one_line_error(load_yaml, text, "x.yaml")  # YAML 1.1 reads most JSON; never a traceback
    if not isinstance(got, Error) and not _has_float(value):
        assert got == value


def _has_float(v):
    if isinstance(v, float):
        return True
    if isinstance(v, dict):
        return any(_has_float(x) for x in v.values())
    if isinstance(v, list):
        return any(_has_float(x) for x in v)
    return False


@_SETTINGS
@given(_values)
def test_yaml_dump_of_any_value_loads_back(value):
    text = yaml.safe_dump(value)
    assert load_yaml(text, "x.yaml") == value


@pytest.mark.parametrize("depth,ok", [(MAX_DEPTH, True), (MAX_DEPTH + 1, False), (5000, False), (100_000, False)])
def test_depth_limit_at_its_edge(depth, ok):
    text = "[" * depth + "]" * depth
    for loader in (load_json, load_yaml):
        if ok:
            assert loader(text, "d") is not None
        else:
            with pytest.raises(LoadError, match=f"d: nested more than {MAX_DEPTH} levels deep"):
                loader(text, "d")


@pytest.mark.parametrize("digits,ok", [(MAX_INT_DIGITS, True), (MAX_INT_DIGITS + 1, False), (400, False), (5000, False)])
def test_integer_limit_at_its_edge_names_the_field(digits, ok):
    for loader, text in ((load_json, '{"ego": {"speed_mps": %s}}'), (load_yaml, "ego: {speed_mps: %s}")):
        doc = text % ("9" * digits)
        if ok:
            assert loader(doc, "f")["ego"]["speed_mps"] == int("9" * digits)
        else:
            with pytest.raises(LoadError, match=r"f: (ego\.speed_mps: )?an integer of \d+ digits"):
                loader(doc, "f")


def test_duplicate_keys_refused_in_both_languages():
    with pytest.raises(LoadError, match="duplicate key 't'"):
        load_json('{"t": 0.0, "t": -5}', "x")
    with pytest.raises(LoadError, match="duplicate key 't' at line 2"):
        load_yaml("t: 0.0\nt: -5\n", "x")


def test_an_alias_bomb_is_refused_before_it_expands():
    from tests.data.bad_inputs.makers import _alias_bomb

    text = _alias_bomb("name:")
    assert len(text) < 700
    with pytest.raises(LoadError, match="anchors and aliases are not accepted"):
        load_yaml(text, "bomb")
    with pytest.raises(LoadError, match="anchors and aliases"):  # an anchor alone, too
        load_yaml("a: &x 1\n", "a")


def test_a_nul_is_one_line_naming_its_position():
    with pytest.raises(LoadError, match=r"^g: not valid YAML text \(character #x0000 at position 7"):
        load_yaml("name: a\x00b\n", "g")


def test_files_and_lines(tmp_path):
    p = tmp_path / "a.json"
    p.write_text('{"a": 1}')
    assert load_file(p, "spec") == {"a": 1}
    with pytest.raises(LoadError, match="spec not found"):
        load_file(tmp_path / "none.yaml", "spec")
    with pytest.raises(LoadError, match="is a folder"):
        load_file(tmp_path, "spec")
    (tmp_path / "b.jsonl").write_bytes(b'{"a": 1}\n\n\xff\n')
    got = []
    with pytest.raises(LoadError, match=r"b\.jsonl line 3: not UTF-8"):
        for no, line in iter_json_lines(tmp_path / "b.jsonl", "log"):
            got.append((no, load_json(line)))
    assert got == [(1, {"a": 1})]


def test_output_paths(tmp_path):
    src = tmp_path / "drive.mcap"
    src.write_bytes(b"x")
    with pytest.raises(OutputPathError, match="is the input"):
        check_output_path(src, (src,), "--foxglove")
    with pytest.raises(OutputPathError, match="is the input"):  # another spelling of the same file
        check_output_path(tmp_path / "." / "drive.mcap", (src,), "--foxglove")
    with pytest.raises(OutputPathError, match="not a regular file"):
        check_output_path("/dev/null", (), "--plot")
    with pytest.raises(OutputPathError, match="not a regular file"):
        check_output_path(tmp_path, (), "--plot")
    (tmp_path / "bag").mkdir()
    with pytest.raises(OutputPathError, match="inside the input folder"):
        check_output_path(tmp_path / "bag" / "out.mcap", (tmp_path / "bag",), "--foxglove")
    assert check_output_path(tmp_path / "new.png", (src,), "--plot") == tmp_path / "new.png"
    (tmp_path / "old.png").write_bytes(b"")
    assert check_output_path(tmp_path / "old.png", (src,), "--plot").name == "old.png"  # a file is replaced


# --- the readers built on it: arbitrary content never leaks a traceback ---------------------------
@_SETTINGS
@given(st.binary(max_size=300))
def test_graph_files_of_arbitrary_bytes(tmp_path, data):
    from synsimplex.core.faultgraph import AutonomyGraph

    for name in ("g.yaml", "g.json"):
        p = tmp_path / name
        p.write_bytes(data)
        _one_line_error(AutonomyGraph.load, p)


@_SETTINGS
@given(_values)
def test_graph_files_of_arbitrary_values(tmp_path, value):
    from synsimplex.core.faultgraph import AutonomyGraph

    p = tmp_path / "g.yaml"
    p.write_text(yaml.safe_dump({"nodes": value, "simplex": {"covered": "a", "monitor": "b"}}))
    _one_line_error(AutonomyGraph.load, p)


@_SETTINGS
@given(st.binary(max_size=300))
def test_campaign_specs_and_scenarios_of_arbitrary_bytes(tmp_path, data):
    from synsimplex.experiments.campaign import load_campaign_spec
    from synsimplex.sim.scenarios import load_scenario

    p = tmp_path / "spec.yaml"
    p.write_bytes(data)
    _one_line_error(load_campaign_spec, p)
    _one_line_error(load_scenario, p)


@_SETTINGS
@given(_values)
def test_campaign_specs_of_arbitrary_values(tmp_path, value):
    from synsimplex.experiments.campaign import load_campaign_spec

    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump({"name": "t", "scenario": "exp1_in_lane", "episodes": 1, "set": value}))
    _one_line_error(load_campaign_spec, p)


def _jsonl_frames(log: Path) -> list:
    from synsimplex.replay.jsonl import JsonlLog

    return list(JsonlLog(log))


@_SETTINGS
@given(st.binary(max_size=300), st.booleans())
def test_jsonl_logs_of_arbitrary_bytes(tmp_path, data, after_a_header):
    from tests.data.bad_inputs.makers import HEADER

    log = tmp_path / "drive.jsonl"
    log.write_bytes((json.dumps(HEADER).encode() + b"\n" if after_a_header else b"") + data)
    _one_line_error(_jsonl_frames, log)


@_SETTINGS
@given(_values, st.sampled_from(["t", "ego", "ml", "points", "format"]))
def test_jsonl_frames_of_arbitrary_values(tmp_path, value, key):
    from tests.data.bad_inputs.makers import HEADER, NUSCENES

    frame = {"t": 0.0, "points": str(NUSCENES), key: value}
    log = tmp_path / "drive.jsonl"
    log.write_text(json.dumps(HEADER) + "\n" + json.dumps(frame) + "\n")
    _one_line_error(_jsonl_frames, log)


@_SETTINGS
@given(_values)
def test_ml_messages_of_arbitrary_values(value):
    from synsimplex.replay.pointcloud2 import ml_of

    _one_line_error(ml_of, json.dumps(value).encode(), "message 0")
    _one_line_error(ml_of, json.dumps({"obstacles": [value]}).encode(), "message 0")


@_SETTINGS
@given(st.binary(max_size=300))
def test_ml_messages_and_records_of_arbitrary_bytes(tmp_path, data):
    from synsimplex.experiments.campaign_store import RecordStore
    from synsimplex.replay.pointcloud2 import ml_of

    _one_line_error(ml_of, data, "message 0")
    p = tmp_path / "records.jsonl"
    p.write_bytes(data + b"\n" + b'{"key": "a"}\n')
    _one_line_error(RecordStore(p).read)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(min_size=1, max_size=400))
def test_mcap_and_bag_of_arbitrary_bytes(tmp_path, data):
    from synsimplex.lidar.sensors import get_sensor
    from synsimplex.replay.log import ReplayHeader
    from synsimplex.replay.mcap_log import McapLog
    from synsimplex.replay.rosbag_log import RosbagLog

    header = ReplayHeader(spec=get_sensor("hdl32"))
    for name, reader in (("x.mcap", McapLog), ("x.bag", RosbagLog)):
        p = tmp_path / name
        p.write_bytes(data)
        _one_line_error(lambda: list(reader(p, header)))


@_SETTINGS
@given(st.binary(max_size=400))
def test_pcd_headers_of_arbitrary_bytes(tmp_path, data):
    from synsimplex.lidar.io import read_pcd

    p = tmp_path / "x.pcd"
    p.write_bytes(b"# .PCD v0.7\nVERSION 0.7\n" + data)
    _one_line_error(read_pcd, p)
