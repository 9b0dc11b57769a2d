"""The unit's own calibration as a spec (lidar/calibration.py, `synsimplex sensors calibrate`;
issue 18 item 4). The calibration files are written here in each vendor's layout with beam tables
chosen for the test (not copied from a real unit); the oracle is the table written."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from synsimplex.lidar.calibration import (
    CalibrationError,
    basis_note,
    load_calibration,
    rests_on_datasheet,
)
from synsimplex.lidar.sensors import get_sensor, load_spec

# a first-generation OS1-64-like table: ±16.6° non-uniform (denser at the horizon), top first
OS1_64_GEN1_DEG = [16.6 - 33.2 * (i / 63.0) ** 1.05 for i in range(64)]
# an OS1-128-like table, 20.95 .. -21.82°
OS1_128_DEG = list(np.linspace(20.95, -21.82, 128))


def _ouster_legacy(tmp_path, beams, mode="1024x10", prod="OS-1-64"):
    p = tmp_path / "legacy.json"
    p.write_text(json.dumps({"prod_line": prod, "prod_sn": "991900000123", "lidar_mode": mode,
                             "beam_altitude_angles": beams, "beam_azimuth_angles": [3.1] * len(beams)}))
    return p


def _ouster_nested(tmp_path, beams, mode="2048x10", prod="OS-1-128"):
    p = tmp_path / "nested.json"
    p.write_text(json.dumps({"sensor_info": {"prod_line": prod, "prod_sn": "122201000999"},
                             "config_params": {"lidar_mode": mode},
                             "beam_intrinsics": {"beam_altitude_angles": beams,
                                                 "beam_azimuth_angles": [0.0] * len(beams),
                                                 "lidar_origin_to_beam_origin_mm": 15.8}}))
    return p


def _velodyne_yaml(tmp_path, vert_deg, offsets_m=None):
    p = tmp_path / "VLP32.yaml"
    order = np.random.default_rng(0).permutation(len(vert_deg))  # laser ids are not in inclination order
    lines = ["lasers:"]
    for lid in order:
        off = 0.0 if offsets_m is None else offsets_m[lid]
        lines.append(f"- {{dist_correction: 1.4, laser_id: {int(lid)}, rot_correction: -0.05, "
                     f"vert_correction: {math.radians(vert_deg[lid])!r}, vert_offset_correction: {off!r}}}")
    lines += [f"num_lasers: {len(vert_deg)}", "distance_resolution: 0.002"]
    p.write_text("\n".join(lines) + "\n")
    return p


def _db_xml(tmp_path, vert_deg, enabled=None):
    items = "".join(
        f"<item><px><id_>{i}</id_><rotCorrection_>-5.0</rotCorrection_><vertCorrection_>{float(v)!r}</vertCorrection_>"
        f"<distCorrection_>120.0</distCorrection_><vertOffsetCorrection_>20.0</vertOffsetCorrection_>"
        f"<horizOffsetCorrection_>2.6</horizOffsetCorrection_></px></item>" for i, v in enumerate(vert_deg))
    en = "".join(f"<item>{int(e)}</item>" for e in (enabled if enabled is not None else [1] * len(vert_deg)))
    p = tmp_path / "db.xml"
    p.write_text('<?xml version="1.0" encoding="UTF-8" standalone="yes" ?>\n<!DOCTYPE boost_serialization>\n'
                 f'<boost_serialization signature="serialization::archive" version="4"><DB><distLSB_>0.2</distLSB_>'
                 f'<enabled_><count>{len(vert_deg)}</count>{en}</enabled_>'
                 f'<points_><count>{len(vert_deg)}</count><item_version>1</item_version>{items}</points_></DB>'
                 '</boost_serialization>')
    return p


def test_ouster_legacy_metadata_gives_the_units_table(tmp_path):
    cal = load_calibration(_ouster_legacy(tmp_path, OS1_64_GEN1_DEG), mount_height_m=1.9)
    s = cal.spec
    assert np.allclose(np.degrees(s.inclinations), sorted(OS1_64_GEN1_DEG, reverse=True))
    assert (s.n_cols, s.rotation_hz, s.mount_height_m) == (1024, 10.0, 1.9)
    assert s.name == "os-1-64-991900000123"
    assert s.beam_table_source.startswith("unit calibration")
    assert not rests_on_datasheet(s) and "max_range_m" in cal.assumed


def test_ouster_nested_metadata_and_mode(tmp_path):
    cal = load_calibration(_ouster_nested(tmp_path, OS1_128_DEG), mount_height_m=1.73, max_range_m=90.0)
    assert cal.spec.n_beams == 128 and cal.spec.n_cols == 2048 and cal.spec.max_range_m == 90.0
    assert math.degrees(cal.spec.beam_inclinations_rad[0]) == pytest.approx(20.95)
    assert math.degrees(cal.spec.beam_inclinations_rad[-1]) == pytest.approx(-21.82)
    assert cal.assumed == {}


def test_the_calibrated_table_moves_the_guarantee(tmp_path):
    """The reason for the command: a unit's table gives another h_req than the datasheet preset
    (the preset's ±22.5° uniform table vs a ±16.6° unit: the lowest beam, and so the nearest
    covered distance, differs)."""
    from synsimplex.lidar.detectability import coverage_start

    unit = load_calibration(_ouster_legacy(tmp_path, OS1_64_GEN1_DEG), mount_height_m=1.73).spec
    preset = get_sensor("os1-64")
    assert rests_on_datasheet(preset) and "sensors calibrate" in basis_note(preset)
    assert coverage_start(unit) > 1.2 * coverage_start(preset)


def test_velodyne_yaml_sorted_by_inclination_and_offsets_reported(tmp_path):
    vert = list(np.linspace(15.0, -25.0, 32))
    offsets = [0.01 * (i % 3) for i in range(32)]
    cal = load_calibration(_velodyne_yaml(tmp_path, vert, offsets), mount_height_m=1.8)
    assert np.allclose(np.degrees(cal.spec.inclinations), vert)
    assert cal.max_vertical_offset_m == pytest.approx(0.02)
    assert cal.spec.n_cols == get_sensor("hdl32").n_cols * 2  # hdl32 preset runs at 20 Hz, the unit at 10
    assert "n_cols" in cal.assumed and "max_range_m" in cal.assumed


def test_db_xml_leaves_disabled_lasers_out(tmp_path):
    vert = list(np.linspace(2.0, -24.9, 64))
    enabled = [1] * 64
    enabled[10] = 0
    cal = load_calibration(_db_xml(tmp_path, vert, enabled), mount_height_m=1.73)
    assert cal.spec.n_beams == 63 and cal.disabled_lasers == (10,)
    assert not np.any(np.isclose(np.degrees(cal.spec.inclinations), vert[10]))
    assert cal.max_vertical_offset_m == pytest.approx(0.2)


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.pop("beam_altitude_angles"), "beam_altitude_angles"),
    (lambda d: d.update(lidar_mode="fast"), "lidar_mode"),
    (lambda d: d.update(beam_altitude_angles=[1.0, float("nan")]), "beam_altitude_angles[1]"),
    (lambda d: d.update(beam_altitude_angles=[1.0, 1.0, 0.0]), "same angle"),
    (lambda d: d.update(prod_line="XYZ"), "--max-range"),
])
def test_bad_ouster_metadata_names_the_field(tmp_path, mutate, field):
    p = _ouster_legacy(tmp_path, OS1_64_GEN1_DEG)
    d = json.loads(p.read_text())
    mutate(d)
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_calibration(p, mount_height_m=1.7)


def test_xml_entities_and_foreign_files_refused(tmp_path):
    bomb = tmp_path / "db.xml"
    bomb.write_text('<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaa">]><DB>&a;</DB>')
    with pytest.raises(CalibrationError, match="entity"):
        load_calibration(bomb, mount_height_m=1.7)
    other = tmp_path / "other.json"
    other.write_text('{"hello": 1}')
    with pytest.raises(CalibrationError, match="not a calibration file"):
        load_calibration(other, mount_height_m=1.7)


def test_cli_writes_a_loadable_spec_and_exits_2_on_bad_input(tmp_path):
    meta = _ouster_nested(tmp_path, OS1_128_DEG)
    out = tmp_path / "unit.json"
    run = subprocess.run([sys.executable, "-m", "synsimplex", "sensors", "calibrate", str(meta), "--mount-height",
                          "1.73", "--out", str(out), "--compare", "os1-128"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    spec = load_spec(out)
    assert spec.n_beams == 128 and spec.beam_table_source.startswith("unit calibration")
    assert "largest beam difference to os1-128: 1.5" in run.stderr  # the ends sit 1.55° / 0.68° off
    bad = subprocess.run([sys.executable, "-m", "synsimplex", "sensors", "calibrate", str(tmp_path / "missing.json"),
                          "--mount-height", "1.7"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "missing.json" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_detectability_says_what_the_guarantee_rests_on(tmp_path):
    """A preset's figures rest on the datasheet table (said, with the way out); a calibrated unit's
    on its own file."""
    pre = subprocess.run([sys.executable, "-m", "synsimplex", "detectability", "--sensor", "os1-64", "--json"],
                         capture_output=True, text=True, timeout=300)
    assert pre.returncode == 0, pre.stderr
    doc = json.loads(pre.stdout)["beam_table"]
    assert doc["datasheet"] and "sensors calibrate" in doc["note"]
    out = tmp_path / "unit.json"
    meta = _ouster_legacy(tmp_path, OS1_64_GEN1_DEG)
    assert subprocess.run([sys.executable, "-m", "synsimplex", "sensors", "calibrate", str(meta), "--mount-height",
                           "1.73", "--out", str(out)], capture_output=True, timeout=120).returncode == 0
    unit = subprocess.run([sys.executable, "-m", "synsimplex", "detectability", "--sensor", str(out), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert unit.returncode == 0, unit.stderr
    doc = json.loads(unit.stdout)["beam_table"]
    assert not doc["datasheet"] and doc["source"].startswith("unit calibration")
