"""Detectability analysis (detectability.py): h_req by hand, VOD cross-check, safe lines as bounds,
widths, detection distance, v_max_safe and its validation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.lidar import detectability as D
from synsimplex.lidar.detectability import DetectabilityError
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.raycast import facing_box
from synsimplex.lidar.sensors import LidarSpec, get_sensor
# (autouse) this file tests the flat-plane analysis: analysis calls without ``road=`` are about the
# plane z = −H here; the graded analysis is tested in test_graded.py
from tests.lidar.flat_road import flat_road  # noqa: F401

# the analysis is about a detector: its parameters are one DetectorConfig
VERIFIED = DetectorConfig(ground_method="verified")
SMOOTHED = DetectorConfig(ground_method="smoothed")
#: VOD's one-column rule: any cluster (one pixel) counts
ANY_CLUSTER = DetectorConfig(min_cluster_size=1)


def _cfg(**fields) -> DetectorConfig:
    return DetectorConfig(**fields)


# stated tolerance of the Waymo cross-check: our LP bound vs the public VOD fit on 10–75 m
WAYMO_LINE_TOL_M = 0.08


@pytest.fixture(scope="module")
def toy() -> LidarSpec:
    # H = 2 m, beams 0, -0.1, -0.2, -0.3 rad: ground returns at 19.93, 9.87, 6.47 m
    return LidarSpec(
        name="toy",
        beam_inclinations_rad=(0.0, -0.1, -0.2, -0.3),
        n_cols=3600,
        mount_height_m=2.0,
        max_range_m=200.0,
    )


@pytest.fixture(scope="module")
def waymo() -> LidarSpec:
    return get_sensor("waymo-top")


@pytest.fixture(scope="module")
def waymo_reference(shared_data) -> dict:
    return json.loads((shared_data / "sensors" / "waymo-top.json").read_text())["reference_detectability"]


def _vod_rule(spec: LidarSpec, x: float, thr_rad: float, gap: float = 0.0) -> float:
    """VOD's one-column rule written out independently (downward beams, bottom first)."""
    H = spec.mount_height_m
    beams = sorted(b for b in spec.beam_inclinations_rad if b < 0)
    t = [math.tan(-b) for b in beams]
    first_face = next(i for i in range(len(beams)) if H - x * t[i] >= gap)
    g = first_face - 1
    z2 = H - x * t[first_face]
    z3 = H - x * t[first_face + 1]
    alpha = math.atan2(z2, abs(x - H / t[g]))
    return z2 if alpha >= thr_rad else z3


def test_required_height_by_hand(toy):
    H = 2.0
    rg = [H / math.tan(b) for b in (0.3, 0.2, 0.1)]  # 6.47, 9.87, 19.93 m
    thr = math.radians(10.0)
    for x in (6.6, 7.0, 8.0, 9.0, 9.8, 10.5, 14.0):
        g = max(i for i in range(3) if rg[i] < x)
        z_first = H - x * math.tan((0.2, 0.1, 0.0)[g])
        z_second = H - x * math.tan((0.1, 0.0, -1)[g]) if g < 2 else math.inf
        alpha = math.atan2(z_first, x - rg[g])
        expect = z_first if alpha >= thr else z_second
        got = float(D.required_height(toy, x, width_m=None, config=ANY_CLUSTER))
        # the analysed window is widened by 1 mm (float32 safety); away from a switch point the
        # value is the hit height at x + 1 mm at most
        assert got == pytest.approx(expect, abs=2e-3), x
        assert got >= expect - 1e-12
    # nearer than the first ground return: not covered
    assert np.isinf(D.required_height(toy, 6.0, width_m=None, config=ANY_CLUSTER))
    # 3 rows in one column at 8 m: the face rows -0.2, -0.1, 0 rad (α = 13.9° ≥ 10°), so the top
    # must reach the 0-rad beam at the sensor height; a 4th row does not exist
    assert float(D.required_height(toy, 8.0, width_m=None, config=_cfg(min_cluster_size=3))) == pytest.approx(2.0, abs=1e-9)
    assert np.isinf(D.required_height(toy, 8.0, width_m=None, config=_cfg(min_cluster_size=4)))


def test_matches_the_vod_rule_on_waymo(waymo):
    # VOD models the noise-free column scan: the verified rule
    x = np.arange(D.coverage_start(waymo, config=VERIFIED) + 0.005, 74.0, 0.0137)
    for thr in (0.01, 5.0, 10.0):
        cfg = _cfg(ground_angle_deg=thr, min_cluster_size=1, ground_method="verified")
        ours = D.required_height(waymo, x, config=cfg, width_m=None)
        vod = np.array([_vod_rule(waymo, xi, math.radians(thr)) for xi in x])
        assert np.all(ours >= vod - 1e-12)
        same = np.isclose(ours, vod, atol=2e-3)
        # differences only within ~1 mm of a sawtooth switch (the widened window takes the next tooth)
        assert same.mean() > 0.995, (thr, same.mean())


def test_gap_differs_from_vod_only_where_the_ground_return_is_out_of_range(waymo):
    gap, thr = 0.271, math.radians(5.0)
    x = np.arange(D.coverage_start(waymo, config=VERIFIED) + 0.005, 74.0, 0.0213)
    cfg = _cfg(ground_angle_deg=5.0, min_cluster_size=1, ground_method="verified")
    ours = D.required_height(waymo, x, config=cfg, gap_m=gap, width_m=None)
    vod = np.array([_vod_rule(waymo, xi, thr, gap) for xi in x])
    lower = ours < vod - 1e-9
    assert lower.any()
    H = waymo.mount_height_m
    beams = sorted(b for b in waymo.beam_inclinations_rad if b < 0)
    for xi in x[lower]:
        g = next(i for i in range(len(beams)) if H - xi * math.tan(-beams[i]) >= gap) - 1
        slant = H / math.sin(-beams[g])
        # VOD compares with a ground return the sensor cannot see (beyond its 75 m range)
        assert slant > waymo.max_range_m


@pytest.mark.parametrize("case, gap", [("simple", 0.0), ("gap_0p271m", 0.271)])
@pytest.mark.parametrize("thr, key", [(0.01, "alpha_0.01deg"), (5.0, "alpha_5deg"), (10.0, "alpha_10deg")])
@pytest.mark.parametrize("width, min_points", [(None, 1), (1.8, 10)])
def test_waymo_reference_lines(waymo, waymo_reference, case, gap, thr, key, width, min_points):
    k_ref, b_ref = waymo_reference[case][key]
    cfg = _cfg(ground_angle_deg=thr, min_cluster_size=min_points, ground_method="verified")
    kw = dict(config=cfg, gap_m=gap, width_m=width)
    line = D.safe_line(waymo, D.coverage_start(waymo, config=VERIFIED), 74.9, **kw)
    x = np.arange(D.coverage_start(waymo, config=VERIFIED), 74.9, 0.003)
    h = D.required_height(waymo, x, **kw)
    assert np.all(line.height(x) >= h)
    # VOD reports body height (top − gap); ours is top above ground
    x10 = x[x >= 10.0]
    diff = (line.height(x10) - gap) - (k_ref * x10 + b_ref)
    assert np.max(np.abs(diff)) <= WAYMO_LINE_TOL_M


def test_the_public_waymo_line_is_not_a_bound(waymo, waymo_reference):
    k_ref, b_ref = waymo_reference["simple"]["alpha_10deg"]
    x = np.arange(10.0, 74.9, 0.002)
    h = D.required_height(waymo, x, width_m=None, config=_cfg(min_cluster_size=1, ground_method="verified"))
    excess = h - (k_ref * x + b_ref)
    assert excess.max() > 0.003  # docs/design.md: "rises above it by up to ~6 mm near 24 m"


@pytest.mark.parametrize("name", ["hdl64", "hdl32", "waymo-top", "vlp16"])
@pytest.mark.parametrize("method", ["verified", "smoothed"])
def test_safe_line_bounds_h_req_between_grid_points(name, method):
    spec = get_sensor(name)
    line = D.safe_line(spec, config=_cfg(ground_method=method))
    x = np.random.default_rng(3).uniform(line.x_min_m, line.x_max_m, 5000)
    x = np.concatenate((x, np.arange(line.x_min_m, line.x_max_m, 0.0037)))
    h = D.required_height(spec, x, config=_cfg(ground_method=method))
    assert np.all(np.isfinite(h))
    assert np.all(line.height(x) >= h)
    assert 0 <= line.mean_gap_m <= line.max_gap_m


@settings(max_examples=60, deadline=None)
@given(x=st.floats(min_value=0.0, max_value=1.0), w=st.sampled_from([0.5, 1.0, 1.8, 2.5]))
def test_safe_line_property_hdl64(x, w):
    spec = get_sensor("hdl64")
    line = _hdl64_line(w)
    xi = line.x_min_m + x * (line.x_max_m - line.x_min_m)
    assert line.height(xi) >= D.required_height(spec, xi, width_m=w)


_LINES: dict = {}


def _hdl64_line(w: float):
    if w not in _LINES:
        _LINES[w] = D.safe_line(get_sensor("hdl64"), 5.0, 45.0, width_m=w)
    return _LINES[w]


@pytest.mark.parametrize("name", ["hdl32", "hdl64"])
@pytest.mark.parametrize("method", ["verified", "noise_aware"])
def test_cell_bounds_bound_dense_samples(name, method):
    spec = get_sensor(name)
    nodes = np.arange(3.2, 29.0, 0.05)
    u = D._cell_bounds(spec, nodes, _cfg(ground_method=method), 0.0, 1.8)
    fine = np.linspace(0, 1, 41)[None, :] * 0.05 + nodes[:-1, None]
    h = D.required_height(spec, fine, config=_cfg(ground_method=method))
    assert np.all(h.max(axis=1) <= u + 1e-12)


def test_hdl32_needs_pieces():
    spec = get_sensor("hdl32")
    x0, x1 = D.line_range(spec)
    assert 27.0 < x1 < 31.0  # docs/design.md: h_req exceeds 1 m beyond ~29 m
    assert D.required_height(spec, 40.0) > 1.0
    one = D.safe_line(spec, x0, 60.0)
    pieces = D.safe_lines(spec, x0, 60.0, breakpoints_m=[10.0, 20.0, 30.0, 45.0])
    assert [p.x_min_m for p in pieces] == [x0, 10.0, 20.0, 30.0, 45.0]
    x = np.arange(x0, 60.0, 0.01)
    h = D.required_height(spec, x)
    pw = np.select([x < p.x_max_m for p in pieces], [p.height(x) for p in pieces], pieces[-1].height(x))
    assert np.all(pw >= h)
    assert np.mean(pw - h) < 0.5 * np.mean(one.height(x) - h)
    assert len(D.safe_lines(spec, x0, 60.0, pieces=3)) == 3
    with pytest.raises(DetectabilityError, match="breakpoints_m"):
        D.safe_lines(spec, x0, 60.0, breakpoints_m=[30.0, 20.0])


def test_line_range_stops_where_guarantee_ends():
    spec = get_sensor("hdl32")
    with pytest.raises(DetectabilityError, match="infinite"):
        D.safe_line(spec, 5.0, 99.9)


def test_column_count_is_alignment_free():
    spec = get_sensor("hdl32")
    rng = np.random.default_rng(4)
    dphi = spec.azimuth_resolution_rad
    for _ in range(300):
        x, w = rng.uniform(3, 80), rng.uniform(0.2, 3.0)
        n = int(D.column_count(spec, x, w))
        span = 2 * math.atan(w / (2 * x))
        start = rng.uniform(0, 2 * math.pi)
        centres = (np.arange(spec.n_cols) + 0.5) * dphi
        inside = np.count_nonzero((np.mod(centres - start, 2 * math.pi) > 0) & (np.mod(centres - start, 2 * math.pi) < span))
        assert inside >= n
    # docs/design.md's 2·floor(a/Δφ)+1 over-counts for some alignments: 1.4 Δφ half-angle
    half = 1.4 * dphi
    w = 2 * 20.0 * math.tan(half)
    assert int(D.column_count(spec, 20.0, w)) == 2 < 2 * math.floor(half / dphi) + 1


def test_min_width_and_rows():
    spec = get_sensor("hdl64")
    for x in (5.0, 20.0, 60.0):
        for rows in (1, 2, 5):
            w = float(D.min_width(spec, x, rows, 10))
            n = int(D.column_count(spec, x, w))
            assert n * rows >= 10
            assert int(D.column_count(spec, x, 0.99 * w)) * rows < 10
    assert int(D.rows_needed(3, 10)) == 4 and int(D.rows_needed(20, 10)) == 1 and int(D.rows_needed(5, 0)) == 1
    # a narrow obstacle far away needs more rows: h_req grows, and the one-column curve is below
    h_narrow = D.required_height(spec, 60.0, width_m=0.5)
    h_wide = D.required_height(spec, 60.0, width_m=2.5)
    assert h_narrow > h_wide >= D.required_height(spec, 60.0, width_m=None, config=ANY_CLUSTER)


def test_smoothed_is_one_beam_higher_and_gap_adds_clearance():
    spec = get_sensor("hdl32")
    x = np.arange(4.0, 28.0, 0.01)
    hv = D.required_height(spec, x, config=VERIFIED)
    hs = D.required_height(spec, x, config=SMOOTHED)
    fin = np.isfinite(hs)
    assert np.all(hs[fin] > hv[fin])
    hg = D.required_height(spec, x, gap_m=0.3)
    assert np.all(hg[np.isfinite(hg)] >= 0.3)
    # stricter ground threshold → more faces swallowed → never lower
    assert np.all(D.required_height(spec, x, config=_cfg(ground_angle_deg=20.0)) >= hv - 1e-12)


def test_box_required_height_matches_canonical_curve():
    spec = get_sensor("hdl64")
    H = spec.mount_height_m
    for x in (5.0, 12.3, 30.0, 55.5):
        for w in (1.0, 1.8):
            b = facing_box(H, 0.7, x, 0.0, 4.0, w, 1.0)
            assert D.box_required_height(spec, b) == pytest.approx(float(D.required_height(spec, x, width_m=w)), abs=1e-9)
    # a laterally offset face (y from 1.1 to 2.9 m at 10 m) is analysed over its own range window
    # [hypot(10, 1.1), hypot(10, 2.9)] with the columns its angular span guarantees
    b = facing_box(H, 0.0, 10.0, 2.0, 4.0, 1.8, 1.0)
    got = D.box_required_height(spec, b)
    span = math.atan(2.9 / 10) - math.atan(1.1 / 10)
    n = math.ceil(span / spec.azimuth_resolution_rad) - 1
    m = int(D.rows_needed(n, 10))
    rho = np.linspace(math.hypot(10, 1.1), math.hypot(10, 2.9), 4001)
    per_column = D.required_height(spec, rho, width_m=None, config=_cfg(min_cluster_size=m))
    assert per_column.max() <= got <= per_column.max() + 0.1  # + the shared-row (connectivity) rule


def test_detection_distance(toy):
    spec = get_sensor("hdl32")
    for h_min in (0.3, 0.5, 1.0):
        x0, d = D.detection_range(spec, h_min)
        assert x0 == pytest.approx(D.coverage_start(spec))
        x = np.arange(x0, d, 0.002)
        assert np.all(D.required_height(spec, x) <= h_min)
        beyond = np.arange(d, d + 0.05, 0.002)
        assert np.any(D.required_height(spec, beyond) > h_min - 0.01)
    # limited by the sensor range
    assert D.detection_distance(get_sensor("waymo-top"), 2.0) <= 75.0
    # nothing guaranteed for a 1 mm obstacle
    x0, d = D.detection_range(spec, 0.001)
    assert d == x0


def test_v_max_safe_terms_and_formula():
    spec = get_sensor("hdl32")
    res = D.v_max_safe(spec, 1.0, 7.0, 0.01)
    t = res.terms
    assert t["tau_s"] == pytest.approx(spec.period_s + 0.01)
    assert t["adjust_d_det_m"] == pytest.approx(0.95 * t["d_det_m"] - 0.1)
    v, tau, a = res.v_max_mps, t["tau_s"], 7.0
    assert v * tau + v * v / (2 * a) == pytest.approx(t["adjust_d_det_m"] - t["front_overhang_m"])
    for key in ("d_det_m", "x_min_m", "front_overhang_m", "lidar_period_s", "latency_s", "a_brake_mps2",
                "h_min_m", "width_m", "margin", "available_m", "braking_distance_m"):
        assert key in t
    # monotone in the obstacle height and the deceleration
    assert D.v_max_safe(spec, 0.5, 7.0, 0.01).v_max_mps < v < D.v_max_safe(spec, 1.0, 9.0, 0.01).v_max_mps
    assert D.v_max_safe(spec, 1.0, 7.0, 0.01, include_period=False).v_max_mps > v


@pytest.mark.parametrize(
    "args, kwargs, field",
    [
        ((-0.5, 7.0, 0.01), {}, "h_min_m"),
        ((float("nan"), 7.0, 0.01), {}, "h_min_m"),
        ((1.0, 0.0, 0.01), {}, "a_brake_mps2"),
        ((1.0, -3.0, 0.01), {}, "a_brake_mps2"),
        ((1.0, 7.0, -0.1), {}, "latency_s"),
        ((1.0, 7.0, 0.01), {"margin": (1.5, 0.1)}, "margin"),
        ((1.0, 7.0, 0.01), {"front_overhang_m": -1.0}, "front_overhang_m"),
        ((0.01, 7.0, 0.01), {}, "v_max_safe is not positive"),
        ((1.0, 7.0, 0.01), {"front_overhang_m": 40.0}, "v_max_safe is not positive"),
    ],
)
def test_v_max_safe_errors(args, kwargs, field):
    with pytest.raises(DetectabilityError, match=field):
        D.v_max_safe(get_sensor("hdl32"), *args, **kwargs)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(x_m=-1.0), "x_m"),
        (dict(x_m=float("nan")), "x_m"),
        (dict(x_m=10.0, gap_m=-0.1), "gap_m"),
        (dict(x_m=10.0, width_m=0.0), "width_m"),
        (dict(x_m=10.0, config={"ground_method": "verified"}), "config must be a DetectorConfig"),
    ],
)
def test_required_height_errors(kwargs, field):
    spec = get_sensor("hdl32")
    x = kwargs.pop("x_m")
    with pytest.raises(DetectabilityError, match=field):
        D.required_height(spec, x, **kwargs)


@pytest.mark.parametrize(
    "legacy, field",
    [
        (dict(ground_angle_deg=0.0), "ground_angle_deg must be in"),
        (dict(ground_angle_deg=95.0), "ground_angle_deg must be in"),
        (dict(ground_angle_deg=True), "ground_angle_deg must be a number"),
        (dict(ground_method="bfs"), "ground_method must be one of"),
        (dict(min_points=-1), "min_points must be an integer >= 0"),
        (dict(min_points=2.5), "min_points must be an integer >= 0"),
        (dict(beta_deg=float("nan")), "beta_deg must be finite"),
    ],
)
def test_old_keywords_keep_their_messages(legacy, field):
    # the deprecated keyword path checks each keyword with the message it always had
    with pytest.raises(DetectabilityError, match=field):
        D.required_height(get_sensor("hdl32"), 10.0, **legacy)
    with pytest.raises(DetectabilityError, match=field):
        D.analysis_config(**legacy)


def test_safe_line_errors():
    spec = get_sensor("hdl32")
    with pytest.raises(DetectabilityError, match="first ground return"):
        D.safe_line(spec, 1.0, 10.0)
    with pytest.raises(DetectabilityError, match="x_max_m"):
        D.safe_line(spec, 10.0, 5.0)
    with pytest.raises(DetectabilityError, match="spec"):
        D.required_height("hdl32", 10.0)


def test_cli_vod_reference(capsys):
    from synsimplex.cli import main

    assert main(["detectability", "--sensor", "waymo-top", "--x-max", "74.9", "--vod-reference", "--flat", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["terms"]["vod_reference"]
    assert len(rows) == 6
    for r in rows:
        assert r["one_column"]["max_abs_diff_m"] <= WAYMO_LINE_TOL_M
        assert r["w1.8_10pts"]["max_abs_diff_m"] <= WAYMO_LINE_TOL_M


# --- the detector's config as the analysis' parameters (issue 14) -----------------------------
def test_config_gives_the_same_analysis_as_the_old_keywords():
    from synsimplex.lidar.pipeline import DetectorConfig

    spec = get_sensor("hdl32")
    cfg = DetectorConfig(ground_angle_deg=8.0, ground_method="verified", beta_deg=9.0, min_cluster_size=6)
    x = np.linspace(4.0, 30.0, 50)
    with pytest.warns(DeprecationWarning, match=r"required_height\(ground_angle_deg, ground_method, beta_deg, min_points"):
        old = D.required_height(spec, x, ground_angle_deg=8.0, ground_method="verified", beta_deg=9.0, min_points=6)
    np.testing.assert_array_equal(D.required_height(spec, x, config=cfg), old)
    with pytest.warns(DeprecationWarning):
        v_old = D.v_max_safe(spec, 1.0, 7.0, 0.01, ground_method="verified", ground_angle_deg=8.0, min_points=6,
                             beta_deg=9.0)
    assert D.v_max_safe(spec, 1.0, 7.0, 0.01, config=cfg).v_max_mps == v_old.v_max_mps
    with pytest.warns(DeprecationWarning, match=r"coverage_start\(ground_method"):  # the old positional method
        old_start = D.coverage_start(spec, "smoothed")
    assert D.coverage_start(spec, config=DetectorConfig(ground_method="smoothed")) == old_start


_OLD = dict(ground_angle_deg=8.0, ground_method="verified", beta_deg=9.0, min_points=6)
_NEW = DetectorConfig(ground_angle_deg=8.0, ground_method="verified", beta_deg=9.0, min_cluster_size=6)
_BOX = facing_box(1.84, 0.0, 12.0, 0.5, 4.0, 1.8, 1.2, gap_m=0.1)
#: every public analysis function that takes the detector, called with (spec, config keywords)
_CALLS = {
    "required_height": lambda s, **c: D.required_height(s, np.linspace(4.0, 30.0, 40), **c).tolist(),
    "face_required_height": lambda s, **c: D.face_required_height(s, 10.0, 10.5, 12, **c),
    "box_required_height": lambda s, **c: D.box_required_height(s, _BOX, **c),
    "coverage_start": lambda s, **c: D.coverage_start(s, **c),
    "safe_line": lambda s, **c: D.safe_line(s, **c).to_dict(),
    "safe_lines": lambda s, **c: [p.to_dict() for p in D.safe_lines(s, pieces=2, **c)],
    "line_range": lambda s, **c: D.line_range(s, **c),
    "detection_range": lambda s, **c: D.detection_range(s, 0.8, **c),
    "detection_distance": lambda s, **c: D.detection_distance(s, 0.8, **c),
    "v_max_safe": lambda s, **c: D.v_max_safe(s, 1.0, 7.0, 0.01, **c).terms,
}


@pytest.mark.parametrize("name", sorted(_CALLS))
def test_old_keywords_become_one_config_with_one_warning(name):
    import warnings

    spec = get_sensor("hdl32")
    with warnings.catch_warnings(record=True) as old_warnings:
        warnings.simplefilter("always")
        old = _CALLS[name](spec, **_OLD)
    # one warning at the caller's call, none from the analysis' own nested calls
    assert [w.category for w in old_warnings] == [DeprecationWarning], [str(w.message) for w in old_warnings]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _CALLS[name](spec, config=_NEW) == old
        # the keywords changed the analysis (not silently dropped): the defaults give another answer
        assert name == "coverage_start" or _CALLS[name](spec, config=DetectorConfig()) != old


@settings(max_examples=40, deadline=None)
@given(n=st.integers(min_value=0, max_value=40), width=st.sampled_from([None, 1.8]))
def test_old_min_points_zero_is_the_any_cluster_config(n, width):
    # a cluster has one pixel or more: min_points 0 and 1 are one analysis, min_cluster_size=max(1, n)
    spec = get_sensor("hdl64")
    cfg = D.analysis_config(min_points=n)
    assert cfg.min_cluster_size == max(1, n)
    x = np.array([5.0, 12.0, 30.0])
    with pytest.warns(DeprecationWarning):
        old = D.required_height(spec, x, width_m=width, min_points=n)
    np.testing.assert_array_equal(old, D.required_height(spec, x, width_m=width, config=cfg))


@settings(max_examples=60, deadline=None)
@given(
    key=st.sampled_from(["ground_angle_deg", "beta_deg", "min_points", "ground_method"]),
    value=st.one_of(st.booleans(), st.text(max_size=4), st.just(float("nan")), st.floats(max_value=0.0),
                    st.floats(min_value=90.0, allow_infinity=True), st.integers(max_value=-1)),
)
def test_analysis_config_names_the_keyword_and_value(key, value):
    if key == "ground_method" and value in D.METHODS:
        return
    if key == "min_points" and isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return
    with pytest.raises(DetectabilityError, match=key) as exc:
        D.analysis_config(**{key: value})
    assert repr(value) in str(exc.value) or "nan" in str(exc.value)


def test_config_and_old_keywords_together_are_refused():
    from synsimplex.lidar.pipeline import DetectorConfig

    spec = get_sensor("hdl32")
    with pytest.raises(D.DetectabilityError, match="min_points, not both"):
        D.required_height(spec, 10.0, config=DetectorConfig(), min_points=5)
    with pytest.raises(D.DetectabilityError, match="config must be a DetectorConfig"):
        D.safe_line(spec, config={"ground_method": "verified"})
    with pytest.raises(D.DetectabilityError, match="lowest_ground_tol_m"):
        D.detection_range(spec, 1.0, config=DetectorConfig(lowest_ground_tol_m=0.3))
