"""The detectability curve h_req(x): column counts, rows per column, the required top height of a
face or a box, the near limit of the guarantee and the noise / road model it holds under.

Paper eq. "vod_obstacle_detection_requirement"; docs/design.md "Detectability" / "Making the
guarantee true"; the derivation is in :mod:`synsimplex.lidar.detectability` and
``docs/detectability.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from synsimplex import libm
from synsimplex.lidar.column_model import ROUNDING_M, _geometry, _knot_geometry, _window_sup
from synsimplex.lidar.detectability.args import (
    METHODS,
    SMOOTHED_CENTRE_TOL,
    DetectabilityError,
    GroundMethod,
    _check_common,
    _distances,
    _number,
    accepts_detector_config,
)
from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
from synsimplex.lidar.ground_methods import ground_method as registered_ground_method
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.road_model import RoadModel, RoadModelError
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_integer


#: relative road slopes sampled in [−tan γ, tan γ] (odd: 0 is one of them; docs/detectability.md
#: "Road model": the worst case is taken over these constant slopes, the ray-cast sweeps also
#: try slopes between them and grade changes)
ROAD_SLOPE_SAMPLES = 17
#: grade changes ahead (crests and sags, docs/detectability.md "Grade changes ahead"): the slopes
#: before and after the knot from a grid of this many values in [−tan γ, tan γ] (odd: 0 is one),
#: every pair that changes by at most the walk's rise bound, knots every ROAD_KNOT_STEP_M
ROAD_CHANGE_SLOPE_SAMPLES = 5
ROAD_KNOT_STEP_M = 2.0


# --------------------------------------------------------------------------------------------
# the road
#: the road an analysis call without ``road=`` is about: the graded default (a test of the flat
#: analysis may set it to ``RoadModel.flat()``)
DEFAULT_ROAD = RoadModel()


def resolve_road(road: object) -> RoadModel:
    """The analysis' road model: ``None`` = :data:`DEFAULT_ROAD`, the graded default
    :class:`RoadModel` (6 % grade, 2 % relative grade, 0.5° pitch); :meth:`RoadModel.flat` = the
    flat plane (the pre-issue-18 numbers exactly)."""
    if road is None:
        return DEFAULT_ROAD
    if not isinstance(road, RoadModel):
        raise DetectabilityError(f"road must be a RoadModel, got {type(road).__name__}")
    return road


def road_slopes(road: object) -> tuple[float, ...]:
    """The constant relative slopes s (Δz/Δρ, sensor frame) the worst case is taken over:
    (0,) for a flat model, else :data:`ROAD_SLOPE_SAMPLES` evenly spaced in [−tan γ, tan γ]
    (γ = :attr:`RoadModel.slope_bound_rad`)."""
    g = resolve_road(road).slope_bound_rad
    if g == 0.0:
        return (0.0,)
    if g >= math.radians(40.0):
        raise RoadModelError(f"RoadModel slope bound {math.degrees(g):.1f} deg is beyond any ground rule")
    top = math.tan(g)
    return tuple(float(v) for v in np.linspace(-top, top, ROAD_SLOPE_SAMPLES))


def road_changes(road: object) -> tuple[tuple[float, float], ...]:
    """The grade changes ahead the worst case is also taken over: (slope before, slope after) the
    knot, relative slopes Δz/Δρ in [−tan γ, tan γ] from a grid of :data:`ROAD_CHANGE_SLOPE_SAMPLES`,
    changing by at most :attr:`RoadModel.grade_change_bound` (default min(2·tan γ, the
    ``noise_aware`` walk's rise bound)) — a crest when the slope falls, a sag when it rises; () for
    a flat model or ``grade_change_max=0``. Each pair stands at knots every :data:`ROAD_KNOT_STEP_M` (:func:`road_knots`)."""
    r = resolve_road(road)
    g = r.slope_bound_rad
    if g == 0.0 or r.grade_change_bound == 0.0:
        return ()
    road_slopes(road)  # the same refusal of a slope bound beyond any ground rule
    top = math.tan(g)
    change = r.grade_change_bound * (1.0 + 1e-12)
    grid = [float(v) for v in np.linspace(-top, top, ROAD_CHANGE_SLOPE_SAMPLES)]
    return tuple((a, b) for a in grid for b in grid if a != b and abs(a - b) <= change)


def road_knots(x_far_m: float) -> np.ndarray:
    """Knot distances (m) of the grade changes ahead of faces nearer than ``x_far_m``: every
    :data:`ROAD_KNOT_STEP_M` from one step on (a change at the ego is a constant slope)."""
    return np.arange(ROAD_KNOT_STEP_M, float(x_far_m), ROAD_KNOT_STEP_M)


def _graded_window_sup(spec: LidarSpec, config: DetectorConfig, gap_m: float, road: object, x_eval: np.ndarray,
                       x_face: np.ndarray, width_m: float | None) -> np.ndarray:
    """The one-column required height from ``x_eval`` (m) over the face window and with the rows of
    ``x_face`` (m), worst over the road's slopes (:func:`_graded_sup`); incidence not applied. h_req
    takes x_face = x_eval; a cell bound takes the cell's near node and its far node's window and rows."""
    m = _rows_at(spec, x_face, width_m, config.min_cluster_size)
    connect = np.full(x_eval.shape, width_m is not None)
    return _road_window_sup(spec, config, gap_m, road, x_eval, _face_window(x_face, width_m), m, connect)


def _road_window_sup(spec: LidarSpec, config: DetectorConfig, gap_m: float, road: object, lo: np.ndarray,
                     hi: np.ndarray, m: np.ndarray, connect: np.ndarray) -> np.ndarray:
    """:func:`_graded_sup` of the one-column sup over the windows [lo, hi] (m) with ``m`` rows and
    ``connect``: the road's constant slopes, and its grade changes where :func:`_derives_changes`."""
    angle, gap, method = float(config.ground_angle_deg), float(gap_m), config.ground_method

    def one_slope(s: float) -> np.ndarray:
        return _window_sup(_geometry(spec, angle, gap, method, s), lo, hi, m, connect)

    def one_change(s0: float, s1: float, knot: float, i: np.ndarray) -> np.ndarray:
        return _window_sup(_knot_geometry(spec, angle, gap, method, s0, s1, knot), lo[i], hi[i], m[i], connect[i])

    return _graded_sup(road, hi, lo, one_slope, one_change if _derives_changes(method) else None)


def _derives_changes(ground_method: str) -> bool:
    """Grade changes ahead are derived for the ``noise_aware`` walk (its rise bound is the change
    bound); ``verified`` / ``smoothed`` state constant slopes only (docs/detectability.md)."""
    return bool(registered_ground_method(ground_method).noise_bounds)


def _graded_sup(road: object, window_m: np.ndarray, x_m: np.ndarray, one_slope, one_change=None) -> np.ndarray:
    """max over :func:`road_slopes` of ``one_slope(s)`` (heights, m), plus |s|·(window − x): a
    box standing on the road under its near face sits that much lower or higher at its far
    columns. With ``one_change(s0, s1, knot, i)`` (the heights of windows ``i``, a face past a
    grade change) also the max over :func:`road_changes` at :func:`road_knots`, each on the
    windows that start at or past its knot, plus max(|s0|, |s1|)·(window − x)."""
    out = None
    for s in road_slopes(road):
        h = one_slope(s) + abs(s) * np.maximum(window_m - x_m, 0.0)
        out = h if out is None else np.maximum(out, h)
    changes = road_changes(road) if one_change is not None and x_m.size else ()
    if changes:
        stand = np.maximum(window_m - x_m, 0.0)
        for knot in road_knots(float(np.max(x_m))):
            i = np.flatnonzero(x_m >= knot)
            for s0, s1 in changes:
                h = one_change(s0, s1, float(knot), i) + max(abs(s0), abs(s1)) * stand[i]
                out[i] = np.maximum(out[i], h)
    return out


# --------------------------------------------------------------------------------------------
# columns and widths
def column_count(spec: LidarSpec, x_m: object, width_m: float) -> np.ndarray:
    """Columns guaranteed to hit a face of width ``width_m`` (m) at distance ``x_m`` (m).

    The face (perpendicular to the line of sight through its centre) spans 2·atan(w / 2x) rad; an
    open interval of that length contains at least ceil(span / Δφ) − 1 column centres, whatever
    the face's azimuth. docs/design.md item 3's 2·floor(atan(w/2x)/Δφ) + 1 assumes a centred column.
    """
    x = _distances("x_m", x_m)
    w = _number("width_m", width_m)
    if w <= 0:
        raise DetectabilityError(f"width_m must be > 0 m, got {width_m!r}")
    span = 2.0 * libm.atan(w / (2.0 * x))
    # the tiny shrink keeps a span of exactly n·Δφ (computed as n·Δφ + ε) at n − 1
    n = np.ceil(span / spec.azimuth_resolution_rad * (1.0 - 1e-12)) - 1
    return np.maximum(n, 0).astype(np.int64)


def rows_needed(n_cols: object, min_points: int) -> np.ndarray:
    """Non-ground face rows needed per column so that ``n_cols`` columns give ``min_points`` pixels
    (at least one row; a cluster has one pixel or more)."""
    n = np.asarray(n_cols, dtype=np.int64)
    with np.errstate(divide="ignore"):
        m = np.where(n > 0, -(-int(min_points) // np.maximum(n, 1)), np.iinfo(np.int64).max // 4)
    return np.maximum(m, 1)


def min_width(spec: LidarSpec, x_m: object, rows: int, min_points: int = 10) -> np.ndarray:
    """Smallest face width (m) at distance ``x_m`` (m) for which ``rows`` non-ground rows per
    column reach ``min_points`` pixels: w = 2x·tan(n·Δφ / 2) with n = ceil(min_points / rows)
    guaranteed columns (see :func:`column_count`; docs/design.md item 3). inf when impossible."""
    x = _distances("x_m", x_m)
    if not is_integer(rows) or rows < 1:
        raise DetectabilityError(f"rows must be an integer >= 1, got {rows!r}")
    if not is_integer(min_points) or min_points < 0:
        raise DetectabilityError(f"min_points must be an integer >= 0, got {min_points!r}")
    n_req = max(1, -(-int(min_points) // int(rows)))
    # ceil(span/Δφ) − 1 ≥ n_req  ⇔  span > n_req·Δφ
    half = 0.5 * n_req * spec.azimuth_resolution_rad
    if half >= math.pi / 2:
        return np.full_like(x, np.inf)
    # strictly more than the boundary value; nudge by a relative 1e-9
    return 2.0 * x * math.tan(half) * (1.0 + 1e-9)


# --------------------------------------------------------------------------------------------
# the curve
def _face_window(x: np.ndarray, width_m: float | None) -> np.ndarray:
    if width_m is None:
        return x.copy()
    return np.sqrt(x * x + 0.25 * width_m * width_m)


def _incidence_ok(x: np.ndarray, width_m: float | None, beta_deg: float) -> np.ndarray:
    if width_m is None:
        return np.ones_like(x, dtype=bool)
    incidence = libm.atan(0.5 * width_m / x)
    return (0.5 * math.pi - incidence) > math.radians(beta_deg)


def _rows_at(spec: LidarSpec, x: np.ndarray, width_m: float | None, min_points: int) -> np.ndarray:
    if width_m is None:
        return np.full(x.shape, max(1, int(min_points)), dtype=np.int64)
    return rows_needed(column_count(spec, x, width_m), min_points)


@accepts_detector_config
def required_height(
    spec: LidarSpec,
    x_m: object,
    *,
    config: DetectorConfig | None = None,
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    road: RoadModel | None = None,
) -> np.ndarray:
    """Required obstacle height h_req(x): top above the ground (m) that guarantees detection.

    Paper eq. "vod_obstacle_detection_requirement"; docs/design.md "Detectability" / "Making the
    guarantee true". An obstacle whose vertical face (width ``width_m``, perpendicular to the line
    of sight through its centre, bottom ``gap_m`` above flat ground) has its nearest point at
    horizontal distance x (m) from the sensor and its top at h ≥ h_req(x) is one cluster of
    ≥ ``config.min_cluster_size`` pixels for the detector ``config``. ``width_m=None`` is VOD's
    one-column model (``min_cluster_size`` rows in one column; with ``min_cluster_size=1`` it is
    exactly VOD's "second / third beam" rule). inf where nothing is guaranteed.

    Args:
        spec: sensor (its mount height is H).
        x_m: distances, m (> 0), any shape.
        config: the detector (:class:`~synsimplex.lidar.pipeline.DetectorConfig`, default its
            defaults): ground-removal threshold θ and method (``smoothed``: one beam higher,
            covered from the second ground return, an empirical envelope, docs/detectability.md),
            minimum cluster size, and the depth-clustering β (only the incidence check uses it).
        gap_m: ground clearance of the obstacle's bottom, m.
        width_m: face width, m, or None (one column).
        road: the road model (:class:`~synsimplex.lidar.road_model.RoadModel`; None = the graded
            default): the worst case over constant relative slopes within ±γ (:func:`road_slopes`);
            ``RoadModel.flat()`` is the flat plane z = −H.
    """
    _check_common(spec, gap_m, width_m)
    x = _distances("x_m", x_m)
    shape = x.shape
    xf = x.ravel()
    if xf.size == 0:
        return x.copy()
    w = None if width_m is None else float(width_m)
    h = _graded_window_sup(spec, config, gap_m, road, xf, xf, w)
    h = np.where(_incidence_ok(xf, w, config.beta_deg), h, np.inf)
    return h.reshape(shape)


@accepts_detector_config
def face_required_height(
    spec: LidarSpec,
    rho_near_m: float,
    rho_far_m: float,
    n_cols: int,
    *,
    config: DetectorConfig | None = None,
    gap_m: float = 0.0,
    road: RoadModel | None = None,
) -> float:
    """Top height (m above ground) that guarantees detection of a general vertical face.

    The face is met by at least ``n_cols`` columns, all at horizontal ranges in
    [``rho_near_m``, ``rho_far_m``] (m); the caller checks the incidence (β criterion). Used for
    boxes at a lateral offset or yawed (:func:`box_required_height`). ``config``: the detector
    (:class:`~synsimplex.lidar.pipeline.DetectorConfig`); ``road`` as :func:`required_height`.
    """
    _check_common(spec, gap_m, None)
    lo = _number("rho_near_m", rho_near_m)
    hi = _number("rho_far_m", rho_far_m)
    if lo <= 0 or hi < lo:
        raise DetectabilityError(f"need 0 < rho_near_m <= rho_far_m, got {rho_near_m!r}, {rho_far_m!r}")
    if int(n_cols) <= 0:
        return math.inf
    m = rows_needed(np.array([int(n_cols)]), config.min_cluster_size)
    return float(_road_window_sup(spec, config, gap_m, road, np.array([lo]), np.array([hi]), m,
                                  np.array([int(n_cols) > 1]))[0])


@accepts_detector_config
def box_required_height(
    spec: LidarSpec,
    box: Any,
    *,
    config: DetectorConfig | None = None,
    road: RoadModel | None = None,
) -> float:
    """Guaranteed-detection top height (m above ground) for a :class:`~synsimplex.lidar.raycast.Box`
    of this footprint and bottom (sensor frame; any position and yaw).

    Each vertical face the sensor sees is analysed on its own (:func:`face_required_height` with
    its range window, its guaranteed column count and its ground clearance); a face is usable
    only while its largest incidence angle stays below 90° − ``config.beta_deg`` (β criterion).
    The box is guaranteed when its top (``box.z_max + H``) is at least the returned value (the
    minimum over the visible faces) for the detector ``config``
    (:class:`~synsimplex.lidar.pipeline.DetectorConfig`) on the ``road`` (:func:`required_height`).
    inf when no face qualifies.
    """
    _check_common(spec, 0.0, None)
    corners = box.corners_xy()
    gap = box.z_min + spec.mount_height_m
    if gap < 0:
        raise DetectabilityError(f"box bottom is below the ground (gap {gap!r} m)")
    best = math.inf
    for i in range(4):
        p, q = corners[i], corners[(i + 1) % 4]
        edge = q - p
        length = float(np.hypot(*edge))
        normal = np.array([edge[1], -edge[0]]) / length  # outward for counter-clockwise corners
        mid = 0.5 * (p + q)
        # (2-vector dot products as plain arithmetic: numpy's ``@`` calls BLAS, whose kernel differs by CPU)
        if float(normal[0] * -mid[0] + normal[1] * -mid[1]) <= 0:  # the sensor is behind this face
            continue
        t_foot = -(p[0] * edge[0] + p[1] * edge[1]) / (length * length)
        if registered_ground_method(config.ground_method).centred_faces_only and abs(t_foot - 0.5) > SMOOTHED_CENTRE_TOL:
            # the smoothed remover's BFS can flood a face seen off-centre (the ground-to-face angle
            # sweeps across its columns): its envelope is only claimed for faces centred on the
            # line of sight (docs/detectability.md, "smoothed")
            continue
        t = float(np.clip(t_foot, 0.0, 1.0))
        rho_near = float(np.hypot(*(p + t * edge)))
        rho_far = float(max(np.hypot(*p), np.hypot(*q)))
        span = abs(math.remainder(math.atan2(q[1], q[0]) - math.atan2(p[1], p[0]), 2 * math.pi))
        n = max(int(math.ceil(span / spec.azimuth_resolution_rad * (1.0 - 1e-12))) - 1, 0)
        incid = max(math.acos(min(1.0, abs(float(normal[0] * v[0] + normal[1] * v[1])) / float(np.hypot(*v))))
                    for v in (p, q))
        if n == 0 or 0.5 * math.pi - incid <= math.radians(config.beta_deg):
            continue
        best = min(best, face_required_height(spec, rho_near, rho_far, n, config=config, gap_m=gap, road=road))
    return best


def noise_road_model(spec: LidarSpec, ground_method: GroundMethod = "noise_aware", road: RoadModel | None = None) -> str:
    """The noise and road-geometry model a guarantee of ``ground_method`` on ``road`` (None = the
    graded default) holds under, one line (printed next to every guarantee; docs/detectability.md,
    "Noise and road model", "Road model")."""
    if ground_method not in METHODS:
        raise DetectabilityError(f"ground_method must be one of {METHODS}, got {ground_method!r}")
    r = resolve_road(road)
    if r.slope_bound_rad == 0.0:
        road_text = "flat ground z = -H (no grade, no pitch; no curbs)"
    else:
        road_text = (f"road within +/-{math.degrees(r.slope_bound_rad):.2f} deg of the sensor's horizontal plane "
                     f"(relative grade <= {r.relative_grade:g} + pitch <= {math.degrees(r.pitch_tolerance_rad):g} deg; "
                     f"worst case over {ROAD_SLOPE_SAMPLES} sampled constant slopes"
                     + (f" and, {ground_method}, crests / sags ahead changing the slope by <= {r.grade_change_bound:g} "
                        f"(sampled one-knot profiles, docs/detectability.md)"
                        if r.grade_change_bound > 0 and _derives_changes(ground_method)
                        else "; no grade change ahead") + "; no curbs)")
    road_text += f", braking on grades <= {r.grade_max:g} (a_brake less {r.downhill_decel_loss_mps2():.3f} m/s^2)"
    noise = registered_ground_method(ground_method).noise_model
    if noise is None:  # the sensor's stated bounds
        noise = (f"range error |e| <= {range_noise_bound_m(spec):g} m and inclination error <= "
                 f"{math.degrees(ANGLE_NOISE_BOUND_RAD):g} deg per return (no azimuth error)")
    return f"model: {road_text}; {noise}; static obstacles with vertical faces"


@accepts_detector_config
def coverage_start(spec: LidarSpec, config: DetectorConfig | None = None, road: RoadModel | None = None) -> float:
    """Near limit x_min of the guarantee (m) for the detector ``config``
    (:class:`~synsimplex.lidar.pipeline.DetectorConfig`; only its ground method matters): the
    first ground return (of the lowest beam whose ground return is within the range limits).
    Nearer obstacles have no ground return below them in their columns and are not covered by
    the analysis. For ``smoothed`` it is the second ground return (the lowest pixel of a column
    takes the α of the segment above it, so a single ground return below a face can seed the BFS
    flood). Includes 2 mm for float32 rounding (:data:`ROUNDING_M`). (A ground-method name in
    place of ``config`` is the old, deprecated call.) On a graded ``road`` the farthest of that
    return over the road's slopes (:func:`road_slopes`; a road falling away pushes it out)."""
    need = registered_ground_method(config.ground_method).coverage_ground_return
    start = 0.0
    for s in road_slopes(road):
        geo = _geometry(spec, 10.0, 0.0, "verified", s)
        rho = np.sort(geo.rho_ground[geo.ground_valid])
        if rho.shape[0] < need:
            return math.inf
        start = max(start, float(rho[need - 1]))
    return start + 2.0 * ROUNDING_M
