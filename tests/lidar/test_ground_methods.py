"""The ground-method registry (lidar/ground_methods.py, issue 14) checked against behaviour: each
:class:`GroundRemover` property is tested against what the detector or the analysis does, so a
wrong property fails here.

The properties are also the dispatch (ground.ground_mask reads ``column_scan`` / ``noise_bounds``,
the analysis reads the rest), so a flipped property changes behaviour *consistently*; the tests
therefore pin each name to its documented rule (ground.py's module docstring), and check the
analysis' properties against the ray-cast detector (``sweep_detection``) rather than against the
analysis itself. Data: the nuScenes HDL-32E sweep (CC BY-NC-SA, non-commercial).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar import detectability as D
from synsimplex.lidar import ground as G
from synsimplex.lidar import ground_methods as GM
from synsimplex.lidar.column_model import _geometry
from synsimplex.lidar.io import read_points
from synsimplex.lidar.pipeline import ConfigError, DetectorConfig
from synsimplex.lidar.range_image import RangeImage, project
from synsimplex.lidar.raycast import facing_box, simulate, with_bounded_range_noise
from synsimplex.lidar.sensors import get_sensor
from tests.lidar.flat_road import flat_road  # noqa: F401  (autouse: the analysis properties are stated on the flat plane)

HDL32 = get_sensor("hdl32")
SWEEP = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "nuscenes-demo" / "LIDAR_TOP.pcd.bin"
#: a wall this far (m, horizontal) replaces one column's returns in the column-dependence test
WALL_M = 4.0


@pytest.fixture(scope="module")
def sweep() -> RangeImage:
    if not SWEEP.exists():
        pytest.skip(f"shared nuScenes sweep not present ({SWEEP})")
    return project(read_points(SWEEP), HDL32)


@pytest.fixture
def mutated(monkeypatch):
    """Replace registry entries for one test (the analysis caches its geometry per method name)."""

    def replace(name: str, **fields) -> None:
        monkeypatch.setitem(GM.GROUND_METHODS, name, dataclasses.replace(GM.GROUND_METHODS[name], **fields))
        _geometry.cache_clear()

    yield replace
    _geometry.cache_clear()


def test_the_registry_is_the_detectors_method_list():
    assert GM.METHODS == tuple(GM.GROUND_METHODS) == tuple(m.name for m in GM.GROUND_METHODS.values())
    assert set(typing.get_args(GM.GroundMethod)) == set(GM.METHODS)
    assert GM.DEFAULT_METHOD == GM.METHODS[0] == DetectorConfig().ground_method


# --- each name is its documented rule -----------------------------------------------------------
def _column_scan(ri: RangeImage, noisy: bool) -> np.ndarray:
    spec = ri.spec
    sigma, sigma_a = (G.range_noise_bound_m(spec), G.ANGLE_NOISE_BOUND_RAD) if noisy else (0.0, 0.0)
    return G.verified_ground_kernel(ri.range_m, ri.xyz, math.tan(math.radians(10.0)), -spec.mount_height_m, 0.2,
                                    sigma, noisy, sigma_a)


def _savgol_bfs(ri: RangeImage) -> np.ndarray:
    """PRBonn's rule at window 5: the Savitzky-Golay-smoothed α image, then the BFS from the start
    angle, then the ground dilated vertically by (max(5 - 2, 3) - 1) // 2 = 1 row."""
    alpha = G.savgol_columns_kernel(ri.range_m, G.angle_image_kernel(ri.range_m, ri.xyz), G.savgol_coefficients(5))
    return G.smoothed_ground_kernel(ri.range_m, alpha, math.radians(10.0), math.radians(G.SMOOTHED_START_DEG), 1)


#: ground.py's module docstring, per name, at the default parameters (10°, window 5, 0.2 m)
RULES = {
    "verified": lambda ri: _column_scan(ri, noisy=False),  # the noise-free column scan
    "noise_aware": lambda ri: _column_scan(ri, noisy=True),  # the scan with the stated noise bounds
    "smoothed": _savgol_bfs,  # PRBonn: Savitzky-Golay + BFS
}


def test_every_method_has_a_rule_here():
    assert set(RULES) == set(GM.METHODS)


@pytest.mark.parametrize("method", GM.METHODS)
def test_each_method_is_its_documented_rule(sweep, method):
    mask = G.ground_mask(sweep, method=method)
    np.testing.assert_array_equal(mask, RULES[method](sweep))
    # the rules differ on this sweep, so the check above tells the methods apart
    assert all(not np.array_equal(mask, RULES[m](sweep)) for m in GM.METHODS if m != method)


# --- column_scan ----------------------------------------------------------------------------------
def _wall_in_column(ri: RangeImage, c: int) -> RangeImage:
    """``ri`` with column ``c`` replaced by a vertical wall WALL_M away, along the column's azimuth."""
    inc = np.asarray(ri.spec.inclinations)
    az = math.atan2(*ri.xyz[ri.valid[:, c], c][0][[1, 0]])
    slant = WALL_M / np.cos(inc)
    r, xyz = ri.range_m.copy(), ri.xyz.copy()
    r[:, c] = slant
    xyz[:, c] = np.stack([np.full_like(inc, WALL_M * math.cos(az)), np.full_like(inc, WALL_M * math.sin(az)),
                          slant * np.sin(inc)], axis=-1)
    return dataclasses.replace(ri, range_m=r, xyz=xyz, delta=None)


@pytest.mark.parametrize("method", GM.METHODS)
def test_column_scan_means_a_column_ignores_its_neighbours(sweep, method):
    # a wall in column c+1 of the real sweep: a column-scan method relabels column c+1 only
    base = G.ground_mask(sweep, method=method)
    cols = [c for c in range(0, sweep.range_m.shape[1] - 1, 37) if sweep.valid[:, c + 1].any()]
    others_changed = []
    for c in cols:
        g = G.ground_mask(_wall_in_column(sweep, c + 1), method=method)
        keep = np.arange(g.shape[1]) != c + 1
        others_changed.append(not np.array_equal(g[:, keep], base[:, keep]))
    assert len(cols) > 20
    if GM.GROUND_METHODS[method].column_scan:
        assert not any(others_changed)
    else:  # the BFS floods across columns: some neighbour's labels follow the wall
        assert any(others_changed)


def test_smoothed_is_not_a_column_scan(sweep):
    c = next(c for c in range(0, sweep.range_m.shape[1] - 1, 37)
             if not np.array_equal(G.ground_mask(_wall_in_column(sweep, c + 1), method="smoothed")[:, c],
                                   G.ground_mask(sweep, method="smoothed")[:, c]))
    assert not GM.GROUND_METHODS["smoothed"].column_scan, f"column {c} depends on column {c + 1}"


# --- noise_bounds / noise_model -----------------------------------------------------------------
@pytest.mark.parametrize("method", GM.METHODS)
def test_noise_bounds_are_the_kernel_arguments_and_the_printed_model(method):
    remover = GM.GROUND_METHODS[method]
    sigma = G.range_noise_bound_m(HDL32)
    *_, sig, restart, sig_a = G.verified_kernel_args(HDL32, 10.0, 0.2, method)
    bounds_line = f"range error |e| <= {sigma:g} m and inclination error <= {math.degrees(G.ANGLE_NOISE_BOUND_RAD):g} deg"
    model = D.noise_road_model(HDL32, method)
    if remover.noise_bounds:
        assert (sig, restart, sig_a) == (sigma, True, G.ANGLE_NOISE_BOUND_RAD) and sig > 0 and sig_a > 0
        assert bounds_line in model and remover.noise_model is None
    else:
        assert (sig, restart, sig_a) == (0.0, False, 0.0)
        assert bounds_line not in model and "noise-free returns" in model


@pytest.mark.parametrize("method", [m for m in GM.METHODS if GM.GROUND_METHODS[m].column_scan])
def test_noise_bounds_keep_a_noisy_flat_road_ground(method):
    # the extreme bounded noise (every return off by ±σ, ±σ_a) on the HDL-64E's dense beams: the
    # flat road stays ground exactly for the column scan that allows for it (the noise-free scan
    # stops on it; the HDL-32E's wider beam spacing hides that noise)
    spec = get_sensor("hdl64")
    cloud = with_bounded_range_noise(simulate(spec, []), G.range_noise_bound_m(spec), np.random.default_rng(0),
                                     extreme=True, angle_bound_rad=G.ANGLE_NOISE_BOUND_RAD)
    ri = project(cloud, spec)
    all_ground = np.array_equal(G.ground_mask(ri, method=method), ri.valid)
    assert all_ground == GM.GROUND_METHODS[method].noise_bounds


# --- coverage_ground_return -----------------------------------------------------------------------
def _ground_returns_m(spec) -> np.ndarray:
    """Horizontal distances of the flat-road returns of the beams that reach the road within the
    range limits, nearest first (m)."""
    inc = np.asarray(spec.inclinations)
    down = inc[inc < 0]
    rho, slant = spec.mount_height_m / np.tan(-down), spec.mount_height_m / np.sin(-down)
    return np.sort(rho[(slant >= spec.min_range_m) & (slant <= spec.max_range_m)])


@pytest.mark.parametrize("method", GM.METHODS)
def test_coverage_ground_return_is_where_the_detector_starts_to_see_faces(method):
    need = GM.GROUND_METHODS[method].coverage_ground_return
    rho = _ground_returns_m(HDL32)
    cfg = DetectorConfig(ground_method=method)
    assert D.coverage_start(HDL32, config=cfg) == pytest.approx(rho[need - 1], abs=3e-3)
    # tall wide walls centred between the 1st and the 2nd ground return: all detected exactly when
    # the guarantee may start at the 1st (a single return below a face seeds the smoothed flood)
    xs = np.linspace(rho[0] + 0.005, rho[1], 10, endpoint=False)
    found = D.sweep_detection(HDL32, [(x, 0.0, 2.0, 1.8, 2.5, 0.0) for x in xs], config=cfg)
    assert found.all() == (need == 1)


# --- face_rows_lost -------------------------------------------------------------------------------
def _beams_between(spec, x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Beam rows whose height above the road at distance x lies in (lo, hi] (1 µm slack), per x."""
    z = spec.mount_height_m + x[:, None] * np.tan(np.asarray(spec.inclinations))[None, :]
    return ((z > lo[:, None] + 1e-6) & (z <= hi[:, None] + 1e-6)).sum(axis=1)


@pytest.mark.parametrize("method", GM.METHODS)
def test_face_rows_lost_is_what_the_detector_eats(method, mutated):
    lost = GM.GROUND_METHODS[method].face_rows_lost
    cfg = DetectorConfig(ground_method=method)
    x0, x1 = D.coverage_start(HDL32, config=cfg), D.line_range(HDL32, 1.5, config=cfg)[1]
    xs = np.linspace(x0, x1, 40)
    h_real = D.required_height(HDL32, xs, config=cfg, width_m=None)
    mutated(method, face_rows_lost=0)
    h0 = D.required_height(HDL32, xs, config=cfg, width_m=None)
    # the analysis raises h_req by `lost` beams: somewhere exactly that many beam rows lie between
    assert _beams_between(HDL32, xs, h0, h_real).max() == lost
    # a wall 1 mm above the curve that loses no face row: the detector finds all exactly when the
    # method loses none (smoothed: 12 of 40 missed)
    hw = D.required_height(HDL32, xs, config=cfg, width_m=1.8)
    found = D.sweep_detection(HDL32, [(x, 0.0, 2.0, 1.8, h + 1e-3, 0.0) for x, h in zip(xs, hw)], config=cfg)
    assert found.all() == (lost == 0)


def test_smoothed_needs_one_beam_more_than_verified():
    xs = np.linspace(D.coverage_start(HDL32, config=DetectorConfig(ground_method="smoothed")), 25.0, 60)
    hv = D.required_height(HDL32, xs, config=DetectorConfig(ground_method="verified"), width_m=None)
    hs = D.required_height(HDL32, xs, config=DetectorConfig(ground_method="smoothed"), width_m=None)
    assert np.all(hs >= hv) and _beams_between(HDL32, xs, hv, hs).max() == 1


# --- centred_faces_only ---------------------------------------------------------------------------
#: a 1 m wide, 1.5 m high box seen off-centre near an HDL-64E (test_guarantee's witness)
OFF_CENTRE = (3.8569, 1.9603, 0.5, 1.0, 1.5, 0.0)


@pytest.mark.parametrize("method", GM.METHODS)
def test_centred_faces_only_is_the_off_centre_face_the_detector_misses(method):
    spec = get_sensor("hdl64")
    cfg = DetectorConfig(ground_method=method)
    x, y, length, w, h, _ = OFF_CENTRE
    centred_only = GM.GROUND_METHODS[method].centred_faces_only
    found = D.sweep_detection(spec, [OFF_CENTRE], config=cfg)[0]
    assert found == (not centred_only)
    if centred_only:  # no claim off-centre; the same box centred on its line of sight is claimed
        assert math.isinf(D.box_required_height(spec, facing_box(spec.mount_height_m, 0.0, x, y, length, w, h),
                                                config=cfg))
        centred = facing_box(spec.mount_height_m, 0.0, math.hypot(x, y), 0.0, length, w, h)
        assert D.box_required_height(spec, centred, config=cfg) <= h


# --- remover_mask() -------------------------------------------------------------------------------
CONFIGS = [DetectorConfig(), DetectorConfig(ground_angle_deg=7.0), DetectorConfig(smooth_window=9),
           DetectorConfig(lowest_ground_tol_m=0.05)]


@pytest.mark.parametrize("method", GM.METHODS)
def test_mask_is_ground_mask_with_the_configs_parameters(sweep, method):
    masks = []
    for base in CONFIGS:
        cfg = dataclasses.replace(base, ground_method=method)
        mask = G.remover_mask(GM.GROUND_METHODS[method], sweep, cfg)
        np.testing.assert_array_equal(mask, G.ground_mask(sweep, cfg.ground_angle_deg, method, cfg.smooth_window,
                                                          lowest_tol_m=cfg.lowest_ground_tol_m))
        masks.append(mask)
    # each parameter the method uses changes the mask (so one dropped by remover_mask() would show above)
    uses = [True, not GM.GROUND_METHODS[method].column_scan, GM.GROUND_METHODS[method].column_scan]
    assert [not np.array_equal(m, masks[0]) for m in masks[1:]] == uses


# --- the command line ------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["detect", "detectability"])
def test_cli_ground_method_choices_are_the_registry(command):
    from synsimplex.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    opt = next(a for a in sub._actions if "--ground-method" in a.option_strings)
    assert tuple(opt.choices) == GM.METHODS
    assert opt.default == DetectorConfig().ground_method


@pytest.mark.parametrize("command", ["detect", "detectability"])
def test_cli_unknown_ground_method_exits_2_naming_the_methods(command, capsys):
    from synsimplex.cli import main

    with pytest.raises(SystemExit) as exc:
        main([command, *(["scan.bin"] if command == "detect" else []), "--ground-method", "flat"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--ground-method" in err and "'flat'" in err and all(m in err for m in GM.METHODS)


# --- unknown names --------------------------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(name=st.one_of(st.text(max_size=12).filter(lambda s: s not in GM.METHODS), st.none(), st.integers(),
                     st.sampled_from(["Verified", "noise-aware", " smoothed"])))
def test_an_unknown_name_is_an_error_naming_the_methods(name):
    with pytest.raises(GM.UnknownGroundMethod) as exc:
        GM.ground_method(name)
    assert repr(name) in str(exc.value) and all(m in str(exc.value) for m in GM.METHODS)
    with pytest.raises(ConfigError) as exc:
        DetectorConfig(ground_method=name)
    assert "DetectorConfig.ground_method" in str(exc.value) and all(m in str(exc.value) for m in GM.METHODS)


def test_ground_mask_rejects_an_unknown_name(sweep):
    with pytest.raises(G.GroundError, match="ground method must be one of .*noise_aware.*'flat'"):
        G.ground_mask(sweep, method="flat")
