"""The frame-health kernels against an independent oracle (issue 19, fifth pass): a plain-Python
recount of the documented rules (lidar/health/frame.py, docs/safety.md "Sensor health") cell by
cell, on random frames — dead beams, max-range returns, NaN / inf, noise, empty frames, a one-beam
sensor (one beam in the corridor) — both as whole frames (``frame_pass``) and as FrameDelta frames derived from a base
(``delta_pass``): the same counts, noise estimate, dark run, beam faults and verdict."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synsimplex.lidar.boxes import ground_box
from synsimplex.lidar.ground import range_noise_bound_m
from synsimplex.lidar.health import FrameMonitor, corridor_table, frame_health, monitored_road
from synsimplex.lidar.health.frame import _beam_faults, _verdict, beam_fault_reason, sensor_noise_limit_m
from synsimplex.lidar.health.kernels import MAD_TO_SIGMA, MIN_NOISE_PAIRS, WEDGE_RELATIVE_SLACK
from synsimplex.lidar.range_image import FrameDelta
from synsimplex.lidar.raycast import simulate_range_image
from synsimplex.lidar.road_model import RoadModel
from synsimplex.lidar.sensors import LidarSpec, get_sensor

SPECS = {
    "small": LidarSpec("small-12", tuple(np.radians(np.linspace(2.0, -24.0, 12))), 180, 1.7, 60.0),
    "one-beam": LidarSpec("one-beam", (math.radians(5.0), math.radians(-12.0)), 90, 1.7, 60.0),  # one corridor beam
    "narrow": LidarSpec("narrow-8", tuple(np.radians(np.linspace(-3.0, -30.0, 8))), 16, 1.7, 40.0),  # corridor wraps
    "carla-64": get_sensor("carla-64"),
}


def _plane(h: float, slope_sin: float, slope_cos: float, sin_t: float, cos_t: float) -> float:
    s = slope_sin * cos_t - slope_cos * sin_t
    return h * slope_cos / s if s > 0.0 else math.inf


def oracle(frame, ground, *, half_width=1.5, occlusion=0.0, forward_rad=0.0, road=None, beam_check=True,
           min_valid_share=0.8, max_dark=2, min_beam_share=0.5, max_off=0.1):
    """(expected, valid, dark run, noise σ or None, per-beam counts + a column of the frame's pair
    count, table, road) by the rules, cell by cell."""
    spec = frame.spec
    road = monitored_road(RoadModel() if road is None else road)
    table = corridor_table(spec, half_width, occlusion, road)
    n_cols = spec.n_cols
    fwd = int(round(forward_rad / (2.0 * math.pi / n_cols))) % n_cols
    band, h = range_noise_bound_m(spec), float(spec.mount_height_m)
    sg, cg = math.sin(road.slope_bound_rad), math.cos(road.slope_bound_rad)
    reach_m = 0.9 * float(spec.max_range_m)
    rho_above = [math.inf] * n_cols
    lit, used = [False] * n_cols, [False] * n_cols
    counts = np.zeros((len(table.seg_row), 5), dtype=np.int64)
    diffs = []
    for s, r in enumerate(table.seg_row.tolist()):
        must = bool(table.seg_must[s]) and beam_check
        prev = None
        for i in range(table.seg_start[s], table.seg_start[s + 1]):
            c = (int(table.cols[i]) + fwd) % n_cols
            used[c] = True
            rng = float(frame.range_m[r, c])
            supported = rho_above[c] <= reach_m * math.cos(spec.beam_inclinations_rad[r])
            counts[s, 3] += supported
            ok = rng > 0.0 and math.isfinite(rng)
            if ok:
                x, y, z = (float(v) for v in frame.xyz[r, c])
                rho = math.sqrt(x * x + y * y)
                lit[c] = True
                counts[s, 0] += 1
                counts[s, 4] += supported
                if rho < rho_above[c]:
                    rho_above[c] = rho
                if must:
                    sin_t, cos_t = z / rng, rho / rng
                    slack = band + WEDGE_RELATIVE_SLACK * rng
                    counts[s, 1] += rng > _plane(h / cg, -sg, cg, sin_t, cos_t) + slack
                    counts[s, 2] += (ground is not None and bool(ground[r, c])
                                     and rng < _plane(h, sg, cg, sin_t, cos_t) - slack)
            if i > table.seg_start[s] and ok and prev is not None:
                diffs.append(abs(rng - prev))
            prev = rng if ok else None
    noise = float(np.median(diffs)) * MAD_TO_SIGMA if len(diffs) >= MIN_NOISE_PAIRS else None
    counts = np.column_stack([counts, np.full(len(counts), len(diffs))])  # (the pair count in a sixth column)
    start, run, dark = (fwd + n_cols // 2) % n_cols, 0, 0
    for k in range(n_cols):
        c = (start + k) % n_cols
        run = run + 1 if used[c] and not lit[c] else 0
        dark = max(dark, run)
    return table.n_cells, int(counts[:, 0].sum()), dark, noise, counts, table, road


def assert_agrees(frame, ground=None, **kw):
    """frame_health's numbers, faults and verdict are the oracle's."""
    spec = frame.spec
    names = dict(corridor_half_width_m="half_width", min_ground_distance_m="occlusion", max_dark_columns="max_dark",
                 max_beam_off_share="max_off")
    got = frame_health(frame, ground=ground, **kw)
    expected, valid, dark, noise, counts, table, road = oracle(frame, ground, **{names.get(k, k): v for k, v in kw.items()})
    monitor = FrameMonitor(spec, **kw)  # its own base state: the kernels' raw numbers, twice
    for _ in range(2):
        use = ground is not None and kw.get("beam_check", True)
        (n_valid, n_pairs, noise_m, dark_k, _), got_counts = monitor.measure(
            frame, ground if use else np.zeros((1, 1), dtype=bool), use)
        assert (n_valid, n_pairs, dark_k) == (valid, counts[0, 5] if len(counts) else 0, dark)
        assert np.array_equal(got_counts, counts[:, :5])
        assert (None if noise_m < 0 else noise_m) == noise
    counts = counts[:, :5]
    assert (got.expected_cells, got.valid_cells, got.dark_run_columns) == (expected, valid, dark)
    assert got.range_noise_m == noise  # bit for bit: the same order statistic
    share, off = kw.get("min_beam_share", 0.5), kw.get("max_beam_off_share", 0.1)
    faults = _beam_faults(table, counts, spec.beam_inclinations_rad, share, off) if kw.get("beam_check", True) else []
    assert list(got.beam_faults) == faults
    verdict, reason = _verdict(expected, valid, valid / expected if expected else 0.0, dark, noise, faults,
                               kw.get("min_valid_share", 0.8), kw.get("max_dark_columns", 2), sensor_noise_limit_m(spec),
                               lambda: beam_fault_reason(faults, share, road, range_noise_bound_m(spec)))
    assert (got.verdict, got.reason) == (verdict, reason)
    return got


def _base(spec_name: str, box_x: float | None, noise_m: float = 0.0):
    spec = SPECS[spec_name]
    boxes = [] if box_x is None else [ground_box(spec.mount_height_m, box_x + 2.25, 0.0, 4.5, 1.8, 1.0)]
    return simulate_range_image(spec, boxes, noise_std_m=noise_m, rng=np.random.default_rng(0))


def _damage(frame, data, columns):
    """Random faults in ``columns``: dead beams, max-range returns, NaN / inf, noise, empties."""
    rng_img, xyz = frame.range_m.copy(), frame.xyz.copy()
    rows = frame.spec.n_beams
    for c in columns:
        kind = data.draw(st.sampled_from(["dead", "max", "nan", "inf", "noise", "empty_col", "keep", "scale", "tilt"]))
        r = data.draw(st.integers(0, rows - 1))
        if kind == "dead":
            rng_img[r, :] = 0.0
            xyz[r, :] = 0.0
        elif kind == "max":
            if 0.0 < rng_img[r, c] < np.inf:
                f = frame.spec.max_range_m / rng_img[r, c]
                rng_img[r, c] *= f
                xyz[r, c] *= f
        elif kind == "nan":
            (rng_img if data.draw(st.booleans()) else xyz[..., 2])[r, c] = np.nan
        elif kind == "inf":
            rng_img[r, c] = np.inf
        elif kind == "noise":
            rng_img[:, c] += np.float32(data.draw(st.floats(-0.3, 0.3)))
        elif kind == "empty_col":
            rng_img[:, c] = 0.0
            xyz[:, c] = 0.0
        elif kind == "scale":
            rng_img[:, c] *= np.float32(data.draw(st.floats(0.8, 1.2)))
        elif kind == "tilt":  # the same ranges along other elevations (a wrong angle, not a wrong range)
            el = math.radians(data.draw(st.floats(-30.0, 5.0)))
            rho = np.hypot(xyz[:, c, 0], xyz[:, c, 1])
            ok = rho > 0
            for k in (0, 1):
                xyz[ok, c, k] *= (rng_img[ok, c] * math.cos(el) / rho[ok]).astype(np.float32)
            xyz[ok, c, 2] = rng_img[ok, c] * np.float32(math.sin(el))
    return rng_img, xyz


def _derived(base, rng_img, xyz, columns):
    for a in (rng_img, xyz):
        a.setflags(write=False)
    for a in (base.range_m, base.xyz):
        a.setflags(write=False)
    cols = np.unique(np.asarray(columns, dtype=np.int64))
    frame = replace(base, range_m=rng_img, xyz=xyz, delta=FrameDelta(base, cols, rng_img, xyz))
    assert frame.delta.holds_for(frame)
    return frame


@settings(max_examples=300, deadline=None)
@given(base=st.lists(st.sampled_from([0.0, 0.5, 1.0, 1.5, 2.0, 3.0]) | st.floats(0.0, 5.0), max_size=40),
       data=st.data())
def test_the_median_from_the_base_is_the_median_or_nothing(base, data):
    """The k-th smallest of base − removed + added read from the sorted base (delta._rank_in_changed):
    the order statistic np.sort gives, or NaN (the kernel then selects over every pair) — for every k."""
    from synsimplex.lidar.health.delta import _rank_in_changed

    b = np.sort(np.asarray(base, dtype=np.float64))
    removed = np.asarray(data.draw(st.lists(st.sampled_from(range(len(b))), unique=True)) if len(b) else [], dtype=np.int64)
    added = np.asarray(data.draw(st.lists(st.sampled_from([0.0, 1.0, 2.0]) | st.floats(0.0, 5.0), max_size=10)))
    rem_vals = b[removed] if len(removed) else np.zeros(0)
    multiset = np.sort(np.concatenate([np.delete(b, removed), added]))
    found = 0
    for k in range(len(multiset)):
        v = _rank_in_changed(b, rem_vals, len(rem_vals), added, len(added), k)
        if v == v:
            assert v == multiset[k], (k, v, multiset)
            found += 1
    assert found or not len(b) or len(multiset) == 0 or len(added) or len(removed)  # (unchanged: always from the base)


def _changed_columns(base, rng_img, xyz) -> set[int]:
    differs = (rng_img != base.range_m) | np.any(xyz != base.xyz, axis=2)  # (NaN differs)
    return set(np.flatnonzero(np.any(differs, axis=0)).tolist())


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_frames_agree_with_the_oracle(data):
    """Whole frames and derived (FrameDelta) frames of random damage: the oracle's numbers."""
    spec_name = data.draw(st.sampled_from(sorted(SPECS)))
    base = _base(spec_name, data.draw(st.sampled_from([None, 8.0, 20.0])), data.draw(st.sampled_from([0.0, 0.01])))
    n_cols = base.spec.n_cols
    columns = data.draw(st.lists(st.integers(0, n_cols - 1), max_size=data.draw(st.sampled_from([2, 24]))))
    rng_img, xyz = _damage(base, data, columns)
    ground = None
    if data.draw(st.booleans()):  # a ground mask: everywhere, or random
        p = data.draw(st.sampled_from([1.0, 0.7]))
        ground = np.random.default_rng(len(columns)).random(base.range_m.shape) < p
    kw = data.draw(st.sampled_from([{}, {"beam_check": False}, {"forward_rad": 1.0}, {"min_ground_distance_m": 4.0},
                                    {"min_beam_share": 0.9, "max_beam_off_share": 0.02}]))
    h_whole = assert_agrees(replace(base, range_m=rng_img.copy(), xyz=xyz.copy(), delta=None), ground, **kw)
    extra = data.draw(st.lists(st.integers(0, n_cols - 1), max_size=8))  # a delta may claim more columns
    derived = _derived(base, rng_img, xyz, sorted(_changed_columns(base, rng_img, xyz) | set(extra)))
    for _ in range(2):  # the second call reuses the base's state and, maybe, the last health
        assert assert_agrees(derived, ground, **kw) == h_whole


@pytest.mark.parametrize("spec_name", sorted(SPECS))
def test_empty_and_intact_frames_agree(spec_name):
    """An empty frame (blind, every cell dark) and the intact ray cast, whole and derived."""
    base = _base(spec_name, None)
    empty = replace(base, range_m=np.zeros_like(base.range_m), xyz=np.zeros_like(base.xyz), delta=None)
    h = assert_agrees(empty)
    assert h.verdict == "blind" and h.valid_cells == 0
    assert assert_agrees(base).ok
    derived = _derived(base, np.zeros_like(base.range_m), np.zeros_like(base.xyz), range(base.spec.n_cols))
    assert assert_agrees(derived) == h


def _must_row(spec) -> int:
    table = corridor_table(spec, 1.5, 0.0, monitored_road(RoadModel()))
    return int(table.seg_row[table.seg_must][3])


def _dead(base):
    a, x = base.range_m.copy(), base.xyz.copy()
    r = _must_row(base.spec)
    a[r], x[r] = 0.0, 0.0
    return a, x


def _at_max_range(base):
    a, x = base.range_m.copy(), base.xyz.copy()
    r = _must_row(base.spec)
    scale = base.spec.max_range_m / np.maximum(a[r], 1e-3)
    a[r], x[r] = base.spec.max_range_m, x[r] * scale[:, None]
    return a, x


def _noisy(base):
    noise = np.random.default_rng(1).normal(0.0, 0.2, base.range_m.shape).astype(np.float32)
    return np.where(base.range_m > 0, base.range_m + noise, 0.0).astype(np.float32), base.xyz.copy()


@pytest.mark.parametrize("damage, verdict", [(_dead, "dead_beam"), (_at_max_range, "off_model"), (_noisy, "noisy")])
def test_the_oracle_sees_each_failing_verdict(damage, verdict):
    """Not vacuous: frames the oracle judges failing, whole and derived (the delta names the
    changed columns only), and the kernels agree; a count one off would not."""
    base = _base("carla-64", 20.0)
    a, x = damage(base)
    h = assert_agrees(replace(base, range_m=a.copy(), xyz=x.copy(), delta=None))
    assert h.verdict == verdict, h.reason
    assert assert_agrees(_derived(base, a, x, sorted(_changed_columns(base, a, x)))) == h
    assert oracle(replace(base, delta=None), None)[1] + 1 != frame_health(replace(base, delta=None)).valid_cells


def test_a_delta_naming_columns_outside_the_frame_takes_the_full_pass():
    """A FrameDelta whose column list is out of range, repeated or unsorted is not followed: the
    whole frame is judged (the same health as without the delta)."""
    base = _base("small", 8.0)
    a, x = base.range_m.copy(), base.xyz.copy()
    a[5, 3] = 0.0
    for cols in ([3, 1000], [3, 3], [4, 3], [-1, 3]):
        frame = _derived(base, a.copy(), x.copy(), [3])
        frame = replace(frame, delta=FrameDelta(base, np.asarray(cols, dtype=np.int64), frame.range_m, frame.xyz))
        assert frame.delta.holds_for(frame)
        assert assert_agrees(frame) == assert_agrees(replace(frame, delta=None))


def test_changed_directions_with_the_same_ranges_are_judged_again(monkeypatch):
    """A derived frame whose returns keep their ranges but not their directions (a wrong angle):
    the delta pass must judge those cells again, not keep the base's bits (a range-only
    comparison would) — beyond the road model along the tilted rays, as the oracle says."""
    import synsimplex.lidar.health.monitor as monitor_module

    base = _base("carla-64", None)
    a, x = base.range_m.copy(), base.xyz.copy()
    cols = [0, 1, 2, 935, 936, 937]  # ahead
    el = math.radians(-30.0)
    for c in cols:
        rho = np.hypot(x[:, c, 0], x[:, c, 1])
        ok = rho > 0
        for k in (0, 1):
            x[ok, c, k] *= (a[ok, c] * math.cos(el) / rho[ok]).astype(np.float32)
        x[ok, c, 2] = a[ok, c] * np.float32(math.sin(el))
    calls = []
    real = monitor_module.delta_pass
    monkeypatch.setattr(monitor_module, "delta_pass", lambda *args: calls.append(real(*args)) or calls[-1])
    h = assert_agrees(_derived(base, a, x, cols))
    assert calls and all(c[0] >= 0 for c in calls)  # (the delta pass itself, not the full one)
    _, _, _, _, counts, _, _ = oracle(replace(base, range_m=a, xyz=x, delta=None), None)
    assert counts[:, 1].sum() > 0, h  # returns beyond the road model along the tilted rays
