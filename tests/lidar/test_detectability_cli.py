"""The ``synsimplex detectability`` command (cli.py, commands/detectability.py): the JSON contract
(shared/DESIGN.md), options, errors (exit 2 naming the field), and the detector
config built in one place for ``detect`` and ``detectability``. The analysis itself: test_detectability.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from synsimplex.lidar import detectability as D
from synsimplex.lidar.ground_methods import METHODS
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.sensors import get_sensor
from tests.lidar.flat_road import flat_road  # noqa: F401  (autouse: the flat-plane analysis, as --flat)


def test_cli_json_contract(capsys):
    from synsimplex.cli import main

    assert main(["detectability", "--sensor", "hdl32", "--flat", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    # the contract's keys plus the extensions: model (issue 12), beam_table (issue 18: what the figures rest on)
    assert set(doc) == {"k", "b", "x_min", "x_max", "curve", "v_max_safe", "terms", "model", "beam_table"}
    assert "flat ground" in doc["model"] and "0.02 m" in doc["model"]  # the guarantee's noise and road model
    spec = get_sensor("hdl32")
    line = D.safe_line(spec)
    assert doc["k"] == pytest.approx(line.k) and doc["b"] == pytest.approx(line.b)
    assert doc["x_min"] == pytest.approx(D.coverage_start(spec))
    assert doc["x_max"] == pytest.approx(D.line_range(spec)[1])
    xs = np.array([p[0] for p in doc["curve"]])
    hs = np.array([p[1] for p in doc["curve"]], dtype=float)
    assert xs[0] == pytest.approx(doc["x_min"], abs=1e-3) and xs[-1] == pytest.approx(doc["x_max"], abs=1e-3)
    assert np.all(doc["k"] * xs + doc["b"] >= hs - 1e-4)
    # one v_max_safe: the safety layer's (its latency chain and brake ramp, issue 18); Perception
    # Simplex's τ = period + 0.01 s figure is kept only under its labelled key
    from synsimplex.safety.config import SafetyConfig
    from synsimplex.safety.envelope import speed_cap

    cfg = SafetyConfig()
    layer = speed_cap(spec, 1.0, 7.0, cfg.latency_s(spec), front_overhang_m=2.4, ramp_s=cfg.brake_ramp_s,
                      latency_terms=cfg.latency_terms(spec), road=D.RoadModel.flat())
    assert doc["v_max_safe"] == pytest.approx(layer.v_max_mps) == doc["terms"]["safety_layer"]["v_max_safe_mps"]
    v = D.v_max_safe(spec, 1.0, 7.0, 0.01)
    t = doc["terms"]
    assert t["perception_simplex_latency_model"]["speed_mps"] == pytest.approx(v.v_max_mps)
    assert t["perception_simplex_latency_model"]["tau_s"] == pytest.approx(spec.period_s + 0.01)
    assert t["tau_s"] == pytest.approx(cfg.latency_s(spec))
    assert t["d_det_m"] == pytest.approx(v.terms["d_det_m"]) and t["h_min_m"] == 1.0
    assert t["road_model"]["flat"]["d_det_m"] == t["road_model"]["graded"]["d_det_m"] == t["d_det_m"]


def test_cli_options_and_human_output(capsys, tmp_path):
    from synsimplex.cli import main

    args = ["detectability", "--sensor", "hdl64", "--ground-angle", "5", "--width", "1.0", "--min-points", "5",
            "--gap", "0.2", "--x-min", "6", "--x-max", "40", "--h-min", "0.8", "--a-brake", "6",
            "--latency", "0.05", "--mount-height", "1.9", "--flat", "--json"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    spec = get_sensor("hdl64", mount_height_m=1.9)
    kw = dict(config=DetectorConfig(ground_angle_deg=5.0, min_cluster_size=5), width_m=1.0, gap_m=0.2)
    line = D.safe_line(spec, 6.0, 40.0, **kw)
    assert (doc["x_min"], doc["x_max"]) == (6.0, 40.0) and doc["k"] == pytest.approx(line.k)
    assert doc["terms"]["perception_simplex_latency_model"]["speed_mps"] == pytest.approx(
        D.v_max_safe(spec, 0.8, 6.0, 0.05, **kw).v_max_mps)
    assert doc["v_max_safe"] < doc["terms"]["perception_simplex_latency_model"]["speed_mps"]  # the longer chain
    assert doc["terms"]["mount_height_m"] == 1.9
    out_png = tmp_path / "out.png"
    assert main(["detectability", "--sensor", "hdl32", "--plot", str(out_png), "--pieces", "3", "--flat"]) == 0
    text = capsys.readouterr().out
    assert out_png.stat().st_size > 10_000
    assert "safe line" in text and "v_max_safe" in text and "piece" in text
    assert "0 missed" in text  # the plot's ray-cast sweep found no miss above the curve


@pytest.mark.parametrize(
    "args, message",
    [
        (["--sensor", "nope"], "unknown sensor"),
        (["--sensor", "hdl32", "--h-min", "0.01"], "v_max_safe is not positive"),
        (["--sensor", "hdl32", "--a-brake", "0"], "a_brake_mps2"),
        (["--sensor", "hdl32", "--x-min", "1.0"], "first ground return"),
        (["--sensor", "hdl32", "--x-max", "99.9"], "infinite"),
        (["--sensor", "hdl32", "--gap", "-1"], "gap_m"),
        (["--sensor", "hdl32", "--min-points", "-2"], "min-points"),
        (["--sensor", "hdl32", "--vod-reference"], "reference_detectability"),
    ],
)
def test_cli_errors(capsys, args, message):
    from synsimplex.cli import main

    assert main(["detectability", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and message in err


def test_cli_detect_and_detectability_build_the_detector_config_in_one_place():
    from synsimplex.cli import build_parser
    from synsimplex.commands._detector_args import detector_config_from_args

    parser = build_parser()
    detect = parser.parse_args(["detect", "scan.bin", "--sensor", "hdl32", "--ground-angle", "7", "--beta", "12",
                                "--min-cluster", "4", "--max-cluster", "900", "--smooth-window", "7"])
    assert detector_config_from_args(detect) == DetectorConfig(
        ground_angle_deg=7.0, beta_deg=12.0, min_cluster_size=4, max_cluster_size=900, smooth_window=7)
    analysis = parser.parse_args(["detectability", "--sensor", "hdl32", "--ground-angle", "7", "--beta", "12",
                                  "--min-points", "4"])
    assert detector_config_from_args(analysis) == DetectorConfig(ground_angle_deg=7.0, beta_deg=12.0, min_cluster_size=4)
    # both default to the detector's own default method and offer every registered one
    for argv in (["detectability", "--sensor", "hdl32"], ["detect", "scan.bin", "--sensor", "hdl32"]):
        assert parser.parse_args(argv).ground_method == DetectorConfig().ground_method
        for method in METHODS:
            assert parser.parse_args([*argv, "--ground-method", method]).ground_method == method


def test_cli_min_points_zero_is_the_any_cluster_analysis(capsys):
    from synsimplex.cli import main

    base = ["detectability", "--sensor", "hdl64", "--width", "none", "--ground-method", "verified", "--flat", "--json"]
    assert main([*base, "--min-points", "0"]) == 0
    zero = json.loads(capsys.readouterr().out)
    assert main([*base, "--min-points", "1"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert zero == one and zero["terms"]["min_points"] == 1  # 0 and 1 are one analysis; the config says 1
