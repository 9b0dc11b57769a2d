"""Detectability envelope of the verifiable LiDAR detector: h_req(x), the safe line y ≥ kx + b,
the detection distance d_det(h) and the safe speed v_max_safe.

Paper §Related Work / Perception Simplex (eq. "vod_obstacle_detection_requirement", after VOD,
Bansal et al. 2022); docs/design.md §"LiDAR safety perception" ("Detectability", "Making the guarantee
true", "v_max_safe"). The derivation is written out in ``docs/detectability.md``; in short:

**Obstacle model.** Flat ground (the plane at −H, H = mount height), a static obstacle with a
vertical face, its bottom ``gap_m`` above the ground (0 = standing on it) and its top at height
``h`` above the ground. A column (azimuth) that meets the face at horizontal range ρ sees, bottom
up: ground returns of the beams that pass below the face (at ρ_g,i = H / tan(−β_i)), then face
returns of the beams with face height z_i(ρ) = H + ρ·tan β_i in [gap, h] (empty cells skipped).

**Ground rule** (the ``verified`` remover of ``ground.py``): scanning up a column, a pixel stays
ground while α = atan2(|Δz|, |Δρ|) to the valid pixel below is < θ; the first non-ground pixel ends
the scan. Flat ground returns have α = 0, two returns on the same vertical face have Δρ = 0, α = 90°.
So the first face return f1 is non-ground iff α(last ground return → f1) ≥ θ; otherwise it is
swallowed and the next face return f2 (α = 90°) starts the non-ground run. Every face pixel from
the start row s up to the top is non-ground. ``smoothed`` (Savitzky–Golay + BFS) may swallow one
more face row, so its analysis starts one beam higher (docs/design.md item 2) — and, because the ray-cast
sweep found faces it floods entirely, only from the second ground return and (for boxes) only for
faces centred on their line of sight; that envelope is empirical, the ``verified`` one is derived.

**Cluster rule.** Depth clustering keeps clusters of ≥ ``min_points`` pixels. A face of width w
whose nearest point is at distance x, perpendicular to the line of sight through its centre,
spans the angle 2·atan(w / 2x); an open angular interval of that length contains at least
``n = ceil(2·atan(w/2x) / Δφ) − 1`` column centres wherever the face sits (docs/design.md quotes
``2·floor(atan(w/2x)/Δφ) + 1``, which assumes a column centred on the face and over-counts by one
for unlucky alignments). Each such column needs ``m = ceil(min_points / n)`` non-ground face rows.
The column ranges lie in ``[x, sqrt(x² + w²/4)]``, so h_req(x) is the supremum of the one-column
requirement over that window. Adjacent face pixels always satisfy the β criterion (β ≥ 90° −
incidence on a flat vertical face; rows: β ≥ 90° − |inclination|), but 4-connectivity also needs
the row runs of neighbouring columns to overlap: when the start row s changes inside the window
the face's top must also cover the highest start row in every column (else a one-row face splits
in two clusters at a sawtooth jump).

**Exactness.** In ρ the one-column requirement is piecewise linear (the hit height of a fixed beam)
between breakpoints that are known in closed form: beams entering/leaving the face (z_i = gap),
leaving the range limits (ρ = r_lim·cos β_i) and the α = θ switch points of every beam pair. A
supremum over an interval is therefore exact (both one-sided limits at every breakpoint), and a
line is checked exactly by bounding every grid cell [x_i, x_{i+1}] (``_cell_bounds``). Windows are
widened by 1 mm to absorb float32 rounding of the point coordinates.

Heights are **top above the ground** (m), also in the ``gap`` case (VOD reports the body height
top − gap; ``docs/detectability.md`` compares like with like). Where no guarantee holds (nearer
than the first ground return, beyond range, too few beams or columns left) the value is ``inf``.
"""

from __future__ import annotations

import contextvars
import functools
import inspect
import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal, Sequence

import numpy as np

from synsimplex.errors import Error
from synsimplex.lidar.column_model import (  # noqa: F401 - re-exported for the analysis' tests
    NOISE_AWARE_TOL_M,
    ROUNDING_M,
    _Geometry,
    _geometry,
    _noise_breakpoints,
    _pair_slack,
    _structure,
    _window_sup,
    _z,
)
from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
from synsimplex.lidar.sensors import LidarSpec

GroundMethod = Literal["verified", "smoothed", "noise_aware"]
METHODS = ("verified", "smoothed", "noise_aware")
#: ``smoothed`` only: a face counts as centred on the line of sight when the perpendicular from
#: the sensor meets it within this fraction of its width from its middle
SMOOTHED_CENTRE_TOL = 0.05
#: the default line range ends at least this far inside the sensor's max range, m
LINE_RANGE_MARGIN_M = 0.5
#: default grid step of the exact cell bounds, m
GRID_STEP_M = 0.01
#: Perception Simplex's distance margin adjust(d) = 0.95·d − 0.1 (scale, offset m)
PS_MARGIN = (0.95, 0.1)
#: default front overhang (sensor → front bumper), m: the EgoState default
DEFAULT_FRONT_OVERHANG_M = 2.4


class DetectabilityError(Error, ValueError):
    """Invalid detectability input; the message names the field and the value."""


# --------------------------------------------------------------------------------------------
# validation
#: analysis keyword ← DetectorConfig field (the detector's own names)
DETECTOR_KEYWORDS = {"ground_angle_deg": "ground_angle_deg", "ground_method": "ground_method",
                     "beta_deg": "beta_deg", "min_points": "min_cluster_size"}
_IN_ANALYSIS = contextvars.ContextVar("synsimplex_detectability_nested", default=False)


def accepts_detector_config(fn):
    """Let an analysis function take the detector's :class:`~synsimplex.lidar.pipeline.DetectorConfig`
    as ``config=`` (its ground angle, ground method, β threshold and minimum cluster size), so the
    analysis cannot drift from the detector it is about. The old keywords (``ground_angle_deg``,
    ``ground_method``, ``beta_deg``, ``min_points``) still work and raise a ``DeprecationWarning``
    at the outermost call; passing both is an error naming the keywords."""
    params = inspect.signature(fn).parameters
    open_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    names = [k for k in DETECTOR_KEYWORDS if open_kw or k in params]

    @functools.wraps(fn)
    def wrapper(*args: Any, config: Any = None, **kw: Any) -> Any:
        outer = not _IN_ANALYSIS.get()
        if config is not None:
            _config_kwargs(fn.__name__, config, names, kw)
        elif outer and any(k in kw for k in DETECTOR_KEYWORDS):
            given = ", ".join(k for k in DETECTOR_KEYWORDS if k in kw)
            warnings.warn(f"{fn.__name__}({given}=…) is deprecated: pass the detector's DetectorConfig as config=",
                          DeprecationWarning, stacklevel=2)
        token = _IN_ANALYSIS.set(True)
        try:
            return fn(*args, **kw)
        finally:
            _IN_ANALYSIS.reset(token)

    return wrapper


def _config_kwargs(fname: str, config: Any, names: list[str], kw: dict) -> None:
    from synsimplex.lidar.pipeline import DetectorConfig

    if not isinstance(config, DetectorConfig):
        raise DetectabilityError(f"{fname} config must be a DetectorConfig, got {type(config).__name__}")
    clash = [k for k in DETECTOR_KEYWORDS if k in kw]
    if clash:
        raise DetectabilityError(f"{fname}: pass config= or {', '.join(clash)}, not both")
    if config.ground_method == "noise_aware" and config.lowest_ground_tol_m != NOISE_AWARE_TOL_M:
        raise DetectabilityError(
            f"{fname}: the noise_aware analysis is for lowest_ground_tol_m = {NOISE_AWARE_TOL_M} m, "
            f"the config has {config.lowest_ground_tol_m!r}"
        )
    kw.update({k: getattr(config, DETECTOR_KEYWORDS[k]) for k in names})


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise DetectabilityError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise DetectabilityError(f"{name} must be finite, got {value!r}")
    return v


def _check_common(
    spec: LidarSpec,
    ground_angle_deg: float,
    ground_method: str,
    gap_m: float,
    width_m: float | None,
    min_points: int,
    beta_deg: float,
) -> None:
    if not isinstance(spec, LidarSpec):
        raise DetectabilityError(f"spec must be a LidarSpec, got {type(spec).__name__}")
    thr = _number("ground_angle_deg", ground_angle_deg)
    if not 0.0 < thr < 90.0:
        raise DetectabilityError(f"ground_angle_deg must be in (0, 90) degrees, got {ground_angle_deg!r}")
    if ground_method not in METHODS:
        raise DetectabilityError(f"ground_method must be one of {METHODS}, got {ground_method!r}")
    g = _number("gap_m", gap_m)
    if g < 0:
        raise DetectabilityError(f"gap_m must be >= 0 m, got {gap_m!r}")
    if width_m is not None:
        w = _number("width_m", width_m)
        if w <= 0:
            raise DetectabilityError(f"width_m must be > 0 m (or None for the one-column model), got {width_m!r}")
    if isinstance(min_points, bool) or not isinstance(min_points, (int, np.integer)) or min_points < 0:
        raise DetectabilityError(f"min_points must be an integer >= 0, got {min_points!r}")
    b = _number("beta_deg", beta_deg)
    if not 0.0 < b < 90.0:
        raise DetectabilityError(f"beta_deg must be in (0, 90) degrees, got {beta_deg!r}")


def _distances(name: str, x: object) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise DetectabilityError(f"{name} must be numbers (m), got {x!r}") from None
    if arr.size and not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise DetectabilityError(f"{name} must be finite, got {bad!r}")
    if arr.size and np.any(arr <= 0):
        bad = arr[arr <= 0].ravel()[0]
        raise DetectabilityError(f"{name} must be > 0 m, got {bad!r}")
    return arr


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
    span = 2.0 * np.arctan(w / (2.0 * x))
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
    if isinstance(rows, bool) or not isinstance(rows, (int, np.integer)) or rows < 1:
        raise DetectabilityError(f"rows must be an integer >= 1, got {rows!r}")
    if isinstance(min_points, bool) or not isinstance(min_points, (int, np.integer)) or min_points < 0:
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
    incidence = np.arctan(0.5 * width_m / x)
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
    ground_angle_deg: float = 10.0,
    ground_method: GroundMethod = "noise_aware",
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    min_points: int = 10,
    beta_deg: float = 10.0,
) -> np.ndarray:
    """Required obstacle height h_req(x): top above the ground (m) that guarantees detection.

    Paper eq. "vod_obstacle_detection_requirement"; docs/design.md "Detectability" / "Making the
    guarantee true". An obstacle whose vertical face (width ``width_m``, perpendicular to the line
    of sight through its centre, bottom ``gap_m`` above flat ground) has its nearest point at
    horizontal distance x (m) from the sensor and its top at h ≥ h_req(x) is one cluster of
    ≥ ``min_points`` pixels for the detector with these thresholds. ``width_m=None`` is VOD's
    one-column model (``max(1, min_points)`` rows in one column; with ``min_points=0`` it is
    exactly VOD's "second / third beam" rule). inf where nothing is guaranteed.

    Args:
        spec: sensor (its mount height is H).
        x_m: distances, m (> 0), any shape.
        ground_angle_deg: ground-removal threshold θ, degrees.
        ground_method: ``"verified"`` or ``"smoothed"`` (one beam higher, covered from the second
            ground return; an empirical envelope, see docs/detectability.md).
        gap_m: ground clearance of the obstacle's bottom, m.
        width_m: face width, m, or None (one column).
        min_points: the detector's minimum cluster size, pixels.
        beta_deg: the depth-clustering threshold (only the incidence check uses it).
    """
    _check_common(spec, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg)
    x = _distances("x_m", x_m)
    shape = x.shape
    xf = x.ravel()
    if xf.size == 0:
        return x.copy()
    geo = _geometry(spec, float(ground_angle_deg), float(gap_m), ground_method)
    w = None if width_m is None else float(width_m)
    m = _rows_at(spec, xf, w, min_points)
    connect = np.full(xf.shape, w is not None)
    h = _window_sup(geo, xf, _face_window(xf, w), m, connect)
    h = np.where(_incidence_ok(xf, w, beta_deg), h, np.inf)
    return h.reshape(shape)


@accepts_detector_config
def face_required_height(
    spec: LidarSpec,
    rho_near_m: float,
    rho_far_m: float,
    n_cols: int,
    *,
    ground_angle_deg: float = 10.0,
    ground_method: GroundMethod = "noise_aware",
    gap_m: float = 0.0,
    min_points: int = 10,
) -> float:
    """Top height (m above ground) that guarantees detection of a general vertical face.

    The face is met by at least ``n_cols`` columns, all at horizontal ranges in
    [``rho_near_m``, ``rho_far_m``] (m); the caller checks the incidence (β criterion). Used for
    boxes at a lateral offset or yawed (:func:`box_required_height`).
    """
    _check_common(spec, ground_angle_deg, ground_method, gap_m, None, min_points, 10.0)
    lo = _number("rho_near_m", rho_near_m)
    hi = _number("rho_far_m", rho_far_m)
    if lo <= 0 or hi < lo:
        raise DetectabilityError(f"need 0 < rho_near_m <= rho_far_m, got {rho_near_m!r}, {rho_far_m!r}")
    if int(n_cols) <= 0:
        return math.inf
    geo = _geometry(spec, float(ground_angle_deg), float(gap_m), ground_method)
    m = rows_needed(np.array([int(n_cols)]), min_points)
    return float(_window_sup(geo, np.array([lo]), np.array([hi]), m, np.array([int(n_cols) > 1]))[0])


@accepts_detector_config
def box_required_height(
    spec: LidarSpec,
    box: Any,
    *,
    ground_angle_deg: float = 10.0,
    ground_method: GroundMethod = "noise_aware",
    min_points: int = 10,
    beta_deg: float = 10.0,
) -> float:
    """Guaranteed-detection top height (m above ground) for a :class:`~synsimplex.lidar.raycast.Box`
    of this footprint and bottom (sensor frame; any position and yaw).

    Each vertical face the sensor sees is analysed on its own (:func:`face_required_height` with
    its range window, its guaranteed column count and its ground clearance); a face is usable
    only while its largest incidence angle stays below 90° − ``beta_deg`` (β criterion). The box
    is guaranteed when its top (``box.z_max + H``) is at least the returned value (the minimum
    over the visible faces). inf when no face qualifies.
    """
    _check_common(spec, ground_angle_deg, ground_method, 0.0, None, min_points, beta_deg)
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
        if float(normal @ (-mid)) <= 0:  # the sensor is behind this face
            continue
        t_foot = -(p @ edge) / (length * length)
        if ground_method == "smoothed" and abs(t_foot - 0.5) > SMOOTHED_CENTRE_TOL:
            # the smoothed remover's BFS can flood a face seen off-centre (the ground-to-face angle
            # sweeps across its columns): its envelope is only claimed for faces centred on the
            # line of sight (docs/detectability.md, "smoothed")
            continue
        t = float(np.clip(t_foot, 0.0, 1.0))
        rho_near = float(np.hypot(*(p + t * edge)))
        rho_far = float(max(np.hypot(*p), np.hypot(*q)))
        span = abs(math.remainder(math.atan2(q[1], q[0]) - math.atan2(p[1], p[0]), 2 * math.pi))
        n = max(int(math.ceil(span / spec.azimuth_resolution_rad * (1.0 - 1e-12))) - 1, 0)
        incid = max(math.acos(min(1.0, abs(float(normal @ v)) / float(np.hypot(*v)))) for v in (p, q))
        if n == 0 or 0.5 * math.pi - incid <= math.radians(beta_deg):
            continue
        h = face_required_height(
            spec,
            rho_near,
            rho_far,
            n,
            ground_angle_deg=ground_angle_deg,
            ground_method=ground_method,
            gap_m=gap,
            min_points=min_points,
        )
        best = min(best, h)
    return best


def noise_road_model(spec: LidarSpec, ground_method: GroundMethod = "noise_aware") -> str:
    """The noise and road-geometry model a guarantee of ``ground_method`` holds under, one line
    (printed next to every guarantee; docs/detectability.md, "Noise and road model")."""
    if ground_method not in METHODS:
        raise DetectabilityError(f"ground_method must be one of {METHODS}, got {ground_method!r}")
    road = "flat ground z = -H (grade changes up to 5 % only with h_req + 0.4 m, ray-cast checked; no curbs)"
    if ground_method == "noise_aware":
        noise = (f"range error |e| <= {range_noise_bound_m(spec):g} m and inclination error <= "
                 f"{math.degrees(ANGLE_NOISE_BOUND_RAD):g} deg per return (no azimuth error)")
    elif ground_method == "verified":
        noise = "noise-free returns"
    else:
        noise = "noise-free returns; empirical envelope (centred faces, from the 2nd ground return)"
    return f"model: {road}; {noise}; static obstacles with vertical faces"


@accepts_detector_config
def coverage_start(spec: LidarSpec, ground_method: GroundMethod = "noise_aware") -> float:
    """Near limit x_min of the guarantee (m): the first ground return (of the lowest beam whose
    ground return is within the range limits). Nearer obstacles have no ground return below them
    in their columns and are not covered by the analysis. For ``smoothed`` it is the second
    ground return (the lowest pixel of a column takes the α of the segment above it, so a single
    ground return below a face can seed the BFS flood). Includes 2 mm for float32 rounding
    (:data:`ROUNDING_M`)."""
    if ground_method not in METHODS:
        raise DetectabilityError(f"ground_method must be one of {METHODS}, got {ground_method!r}")
    geo = _geometry(spec, 10.0, 0.0, "verified")
    need = 2 if ground_method == "smoothed" else 1
    rho = np.sort(geo.rho_ground[geo.ground_valid])
    if rho.shape[0] < need:
        return math.inf
    return float(rho[need - 1]) + 2.0 * ROUNDING_M


# --------------------------------------------------------------------------------------------
# exact cell bounds, lines, distances
def _grid(x_min: float, x_max: float, step: float) -> np.ndarray:
    n = max(1, int(math.ceil((x_max - x_min) / step - 1e-9)))
    return np.linspace(x_min, x_max, n + 1)


def _cell_bounds(
    spec: LidarSpec,
    nodes: np.ndarray,
    ground_angle_deg: float,
    ground_method: str,
    gap_m: float,
    width_m: float | None,
    min_points: int,
    beta_deg: float,
) -> np.ndarray:
    """U_i ≥ sup of h_req over [x_i, x_{i+1}] for consecutive grid nodes (exact up to the window
    union): the face ranges of every x in the cell lie in [x_i, far(x_{i+1})] and the rows needed
    grow with x (fewer columns), so the one-column supremum over that window with the rows of
    x_{i+1} bounds the whole cell."""
    geo = _geometry(spec, float(ground_angle_deg), float(gap_m), ground_method)
    lo, hi = nodes[:-1], nodes[1:]
    m = _rows_at(spec, hi, width_m, min_points)
    connect = np.full(lo.shape, width_m is not None)
    u = _window_sup(geo, lo, _face_window(hi, width_m), m, connect)
    # incidence is largest at the near end of the cell
    return np.where(_incidence_ok(lo, width_m, beta_deg), u, np.inf)


@dataclass(frozen=True)
class SafeLine:
    """A guaranteed upper bound y = k·x + b on h_req(x) over [x_min_m, x_max_m].

    Attributes:
        k: slope, m per m.
        b: intercept, m.
        x_min_m, x_max_m: the range where the bound holds, m.
        max_gap_m: largest (line − h_req) on the evaluation grid, m.
        mean_gap_m: mean (line − h_req) on the grid, m (what the fit minimises).
        params: the analysis parameters (sensor, thresholds, gap, width, min_points, method).
    """

    k: float
    b: float
    x_min_m: float
    x_max_m: float
    max_gap_m: float
    mean_gap_m: float
    params: dict = field(default_factory=dict)

    def height(self, x_m: object) -> np.ndarray:
        """The line's height at ``x_m`` (m)."""
        return self.k * np.asarray(x_m, dtype=np.float64) + self.b

    def to_dict(self) -> dict[str, Any]:
        return {
            "k": self.k,
            "b": self.b,
            "x_min": self.x_min_m,
            "x_max": self.x_max_m,
            "max_gap_m": self.max_gap_m,
            "mean_gap_m": self.mean_gap_m,
            **self.params,
        }


def _fit_line(nodes: np.ndarray, bounds: np.ndarray) -> tuple[float, float]:
    """min ∫(kx + b) dx  s.t.  k·x_j + b ≥ max(U_{j−1}, U_j) at every node (an LP, not a fit)."""
    from scipy.optimize import linprog

    v = np.full(nodes.shape, -np.inf)
    v[:-1] = np.maximum(v[:-1], bounds)
    v[1:] = np.maximum(v[1:], bounds)
    x0, x1 = nodes[0], nodes[-1]
    # only the upper hull of (x_j, v_j) can be active: prune for speed
    hull = _upper_hull(nodes, v)
    xs, vs = nodes[hull], v[hull]
    c = np.array([0.5 * (x1 * x1 - x0 * x0), x1 - x0])
    a_ub = -np.column_stack((xs, np.ones_like(xs)))
    res = linprog(c, A_ub=a_ub, b_ub=-vs, bounds=[(None, None), (None, None)], method="highs")
    if not res.success:  # pragma: no cover - a bounded LP with finite data always solves
        raise DetectabilityError(f"safe line LP failed: {res.message}")
    k, b = float(res.x[0]), float(res.x[1])
    # close any solver tolerance so that the bound holds exactly on every node
    b += max(0.0, float(np.max(v - (k * nodes + b))))
    return k, b


def _upper_hull(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the upper convex hull of points sorted by x (monotone chain)."""
    hull: list[int] = []
    for i in range(x.shape[0]):
        while len(hull) >= 2:
            i0, i1 = hull[-2], hull[-1]
            cross = (x[i1] - x[i0]) * (y[i] - y[i0]) - (y[i1] - y[i0]) * (x[i] - x[i0])
            if cross >= 0:
                hull.pop()
            else:
                break
        hull.append(i)
    return np.asarray(hull, dtype=np.int64)


def _params(spec, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg) -> dict:
    return {
        "sensor": spec.name,
        "mount_height_m": spec.mount_height_m,
        "ground_angle_deg": float(ground_angle_deg),
        "ground_method": ground_method,
        "gap_m": float(gap_m),
        "width_m": None if width_m is None else float(width_m),
        "min_points": int(min_points),
        "beta_deg": float(beta_deg),
    }


@accepts_detector_config
def safe_line(
    spec: LidarSpec,
    x_min_m: float | None = None,
    x_max_m: float | None = None,
    *,
    ground_angle_deg: float = 10.0,
    ground_method: GroundMethod = "noise_aware",
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    min_points: int = 10,
    beta_deg: float = 10.0,
    step_m: float = GRID_STEP_M,
) -> SafeLine:
    """The line y = kx + b on or above h_req(x) over [x_min_m, x_max_m] with the least mean gap.

    Guaranteed between grid points too: every cell's exact bound (``_cell_bounds``) is below the
    line at both cell ends, hence on the whole cell. Defaults: x_min = :func:`coverage_start`,
    x_max = :func:`line_range`'s far end. Raises :class:`DetectabilityError` when h_req is
    infinite somewhere in the range (no line can bound it).
    """
    _check_common(spec, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg)
    kw = dict(ground_angle_deg=ground_angle_deg, ground_method=ground_method, gap_m=gap_m,
              width_m=width_m, min_points=min_points, beta_deg=beta_deg)
    if x_min_m is None or x_max_m is None:
        lo_d, hi_d = line_range(spec, **kw)
        x_min_m = lo_d if x_min_m is None else x_min_m
        x_max_m = hi_d if x_max_m is None else x_max_m
    x0, x1 = _number("x_min_m", x_min_m), _number("x_max_m", x_max_m)
    step = _number("step_m", step_m)
    if step <= 0:
        raise DetectabilityError(f"step_m must be > 0 m, got {step_m!r}")
    start = coverage_start(spec, ground_method)
    if x0 < start - 1e-9:
        raise DetectabilityError(
            f"x_min_m={x0!r} is nearer than the first ground return ({start:.3f} m): not covered"
        )
    if not x1 > x0:
        raise DetectabilityError(f"x_max_m ({x1!r}) must be > x_min_m ({x0!r})")
    nodes = _grid(x0, x1, step)
    bounds = _cell_bounds(spec, nodes, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg)
    if not np.all(np.isfinite(bounds)):
        bad = float(nodes[:-1][~np.isfinite(bounds)][0])
        raise DetectabilityError(
            f"h_req is infinite from x = {bad:.2f} m (not guaranteed: range, beams or columns run out); "
            f"choose x_max_m below it"
        )
    k, b = _fit_line(nodes, bounds)
    curve = required_height(spec, nodes, **kw)
    gaps = k * nodes + b - curve
    return SafeLine(
        k=k,
        b=b,
        x_min_m=float(x0),
        x_max_m=float(x1),
        max_gap_m=float(np.max(gaps)),
        mean_gap_m=float(np.mean(gaps)),
        params=_params(spec, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg),
    )


@accepts_detector_config
def safe_lines(
    spec: LidarSpec,
    x_min_m: float | None = None,
    x_max_m: float | None = None,
    *,
    pieces: int | None = None,
    breakpoints_m: Sequence[float] | None = None,
    **kw: Any,
) -> list[SafeLine]:
    """A piecewise-linear guaranteed bound: one :func:`safe_line` per sub-range.

    Give either ``pieces`` (equal sub-ranges of [x_min_m, x_max_m]) or ``breakpoints_m`` (the
    interior breakpoints, m). For sensors like the HDL-32E, where one line over the whole range
    is meaningless, this keeps the bound close to h_req.
    """
    if x_min_m is None or x_max_m is None:
        lo_d, hi_d = line_range(spec, **{k: v for k, v in kw.items() if k != "step_m"})
        x_min_m = lo_d if x_min_m is None else x_min_m
        x_max_m = hi_d if x_max_m is None else x_max_m
    x0, x1 = _number("x_min_m", x_min_m), _number("x_max_m", x_max_m)
    if (pieces is None) == (breakpoints_m is None):
        raise DetectabilityError("safe_lines needs exactly one of pieces= or breakpoints_m=")
    if pieces is not None:
        if isinstance(pieces, bool) or not isinstance(pieces, (int, np.integer)) or pieces < 1:
            raise DetectabilityError(f"pieces must be an integer >= 1, got {pieces!r}")
        edges = list(np.linspace(x0, x1, int(pieces) + 1))
    else:
        inner = [_number("breakpoints_m", v) for v in breakpoints_m]
        if any(not x0 < v < x1 for v in inner) or any(b <= a for a, b in zip(inner, inner[1:])):
            raise DetectabilityError(
                f"breakpoints_m must be increasing and inside ({x0}, {x1}), got {list(breakpoints_m)!r}"
            )
        edges = [x0, *inner, x1]
    return [safe_line(spec, a, b, **kw) for a, b in zip(edges[:-1], edges[1:])]


@accepts_detector_config
def line_range(
    spec: LidarSpec,
    h_cap_m: float = 1.0,
    *,
    ground_angle_deg: float = 10.0,
    ground_method: GroundMethod = "noise_aware",
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    min_points: int = 10,
    beta_deg: float = 10.0,
) -> tuple[float, float]:
    """Default range (m) where a single safe line is meaningful: from :func:`coverage_start` to
    the distance where h_req first exceeds ``h_cap_m`` (default 1 m: beyond it only tall
    obstacles are guaranteed, and a line summarising that is of little use), and at most
    :data:`LINE_RANGE_MARGIN_M` inside the sensor range (in the last centimetres before the range
    limit the low beams' face returns leave the range one by one and h_req shoots up; a line
    pinned by them would be needlessly steep everywhere else)."""
    x0, d = detection_range(
        spec, h_cap_m, ground_angle_deg=ground_angle_deg, ground_method=ground_method, gap_m=gap_m,
        width_m=width_m, min_points=min_points, beta_deg=beta_deg,
    )
    d = min(d, float(spec.max_range_m) - LINE_RANGE_MARGIN_M)
    if not d > x0:
        raise DetectabilityError(
            f"h_req exceeds h_cap_m={h_cap_m!r} m already at the first ground return ({x0:.2f} m): no line range"
        )
    return x0, d


@accepts_detector_config
def detection_range(
    spec: LidarSpec,
    h_min_m: float,
    *,
    ground_angle_deg: float = 10.0,
    ground_method: GroundMethod = "noise_aware",
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    min_points: int = 10,
    beta_deg: float = 10.0,
    step_m: float = GRID_STEP_M,
) -> tuple[float, float]:
    """(x_min, d_det), m: every obstacle of top height ≥ ``h_min_m`` (and the stated width)
    whose face is at a distance in [x_min, d_det] is guaranteed detected.

    x_min is :func:`coverage_start`; d_det is the first grid node whose cell bound exceeds
    ``h_min_m`` (a lower bound on the exact value, within ``step_m``), so it is also limited by
    the sensor range. (x_min, x_min) when not even the first cell qualifies.
    """
    _check_common(spec, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg)
    h = _number("h_min_m", h_min_m)
    if h < 0:
        raise DetectabilityError(f"h_min_m must be >= 0 m, got {h_min_m!r}")
    x0 = coverage_start(spec, ground_method)
    if not math.isfinite(x0):
        return (x0, x0)
    nodes = _grid(x0, float(spec.max_range_m), _number("step_m", step_m))
    u = _cell_bounds(spec, nodes, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg)
    if ground_method == "noise_aware":
        # its guarantee may begin beyond the first ground return (a face pair closer than the
        # noise slack): x_min is the first node from which the cells are bounded
        ok = np.flatnonzero(np.isfinite(u))
        if ok.size == 0:
            return (x0, x0)
        x0, nodes, u = float(nodes[ok[0]]), nodes[ok[0]:], u[ok[0]:]
    bad = np.flatnonzero(~(u <= h))
    d = float(nodes[-1]) if bad.size == 0 else float(nodes[bad[0]])
    return (x0, d)


@accepts_detector_config
def detection_distance(spec: LidarSpec, h_min_m: float, **kw: Any) -> float:
    """d_det(h_min), m: the distance within which every obstacle of height ≥ ``h_min_m`` (and the
    stated width) is guaranteed detected (:func:`detection_range`; the near limit is
    :func:`coverage_start`)."""
    return detection_range(spec, h_min_m, **kw)[1]


# --------------------------------------------------------------------------------------------
# the guarantee, checked by simulation
def sweep_detection(
    spec: LidarSpec,
    obstacles: Sequence[Sequence[float]],
    *,
    config: Any = None,
    overlap_buffer_m: float = 0.02,
    range_noise_bound_m: float = 0.0,
    angle_noise_bound_rad: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """Ray-cast test obstacles and run the full detector; which ones are detected? (bool (N,))

    Rows of ``obstacles``: (distance_m, lateral_m, length_m, width_m, height_m, gap_m), see
    :func:`synsimplex.lidar.raycast.facing_box`. The obstacles are packed into as few noise-free
    sweeps as possible (:func:`synsimplex.lidar.raycast.pack_around`). An obstacle counts as
    detected when some detector obstacle's footprint overlaps the box footprint (buffered by
    ``overlap_buffer_m`` for float32 rounding of face points lying on its boundary).
    ``config`` is a :class:`~synsimplex.lidar.pipeline.DetectorConfig` (default thresholds).
    ``range_noise_bound_m`` / ``angle_noise_bound_rad`` > 0 add a range / inclination error of
    ±bound (random signs, ``seed``) to every return (:func:`synsimplex.lidar.raycast.with_bounded_range_noise`).
    """
    from synsimplex.lidar.pipeline import DetectorConfig, LidarDetector
    from synsimplex.lidar.raycast import pack_around, simulate, with_bounded_range_noise

    detector = LidarDetector(spec, config if config is not None else DetectorConfig())
    rows = np.asarray(obstacles, dtype=np.float64).reshape(-1, 6)
    found = np.zeros(rows.shape[0], dtype=bool)
    rng = np.random.default_rng(seed)
    for scene in pack_around(spec.mount_height_m, rows):
        cloud = simulate(spec, [b for _, b in scene])
        if range_noise_bound_m > 0.0 or angle_noise_bound_rad > 0.0:
            cloud = with_bounded_range_noise(cloud, range_noise_bound_m, rng, angle_bound_rad=angle_noise_bound_rad)
        result = detector.detect(cloud)
        polys = [o.footprint for o in result.obstacles]
        for i, box in scene:
            fp = box.footprint().buffer(overlap_buffer_m)
            found[i] = any(p.intersects(fp) for p in polys)
    return found


# --------------------------------------------------------------------------------------------
# safe speed
@dataclass(frozen=True)
class SafeSpeed:
    """The safe speed and every term it comes from (docs/design.md "v_max_safe").

    Attributes:
        v_max_mps: largest v with v·τ + v²/(2a) ≤ adjust(d_det) − front overhang, m/s.
        terms: d_det_m, x_min_m, adjust_d_det_m, front_overhang_m, available_m, tau_s and its
            parts (lidar_period_s, latency_s), a_brake_mps2, h_min_m, width_m, min_points,
            ground_angle_deg, ground_method, gap_m, margin (scale, offset_m), braking_distance_m.
    """

    v_max_mps: float
    terms: dict


@accepts_detector_config
def v_max_safe(
    spec: LidarSpec,
    h_min_m: float,
    a_brake_mps2: float,
    latency_s: float,
    margin: tuple[float, float] = PS_MARGIN,
    *,
    front_overhang_m: float = DEFAULT_FRONT_OVERHANG_M,
    include_period: bool = True,
    ground_angle_deg: float = 10.0,
    ground_method: GroundMethod = "noise_aware",
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    min_points: int = 10,
    beta_deg: float = 10.0,
) -> SafeSpeed:
    """Largest speed at which the ego stops before any guaranteed-detected obstacle (m/s).

    v·τ + v²/(2a) ≤ adjust(d_det) − front_overhang, adjust(d) = scale·d − offset (``margin``,
    Perception Simplex: 0.95·d − 0.1), τ = LiDAR period (when ``include_period``) + ``latency_s``
    (processing + actuation, s), a = ``a_brake_mps2`` (guaranteed deceleration, m/s²), d_det =
    :func:`detection_distance` for obstacles of top height ≥ ``h_min_m``. The guarantee assumes a
    static obstacle that enters the covered band [x_min, d_det] from afar (it cannot appear
    nearer than x_min). Raises :class:`DetectabilityError` naming the field for bad input and
    when the result is not positive.
    """
    h = _number("h_min_m", h_min_m)
    if h < 0:
        raise DetectabilityError(f"h_min_m must be >= 0 m, got {h_min_m!r}")
    a = _number("a_brake_mps2", a_brake_mps2)
    if a <= 0:
        raise DetectabilityError(f"a_brake_mps2 must be > 0 m/s², got {a_brake_mps2!r}")
    lat = _number("latency_s", latency_s)
    if lat < 0:
        raise DetectabilityError(f"latency_s must be >= 0 s, got {latency_s!r}")
    try:
        scale, offset = (float(v) for v in margin)
    except (TypeError, ValueError):
        raise DetectabilityError(f"margin must be (scale, offset_m), got {margin!r}") from None
    if not (math.isfinite(scale) and 0 < scale <= 1 and math.isfinite(offset) and offset >= 0):
        raise DetectabilityError(f"margin must be (scale in (0, 1], offset_m >= 0), got {margin!r}")
    over = _number("front_overhang_m", front_overhang_m)
    if over < 0:
        raise DetectabilityError(f"front_overhang_m must be >= 0 m, got {front_overhang_m!r}")
    x0, d_det = detection_range(
        spec, h, ground_angle_deg=ground_angle_deg, ground_method=ground_method, gap_m=gap_m,
        width_m=width_m, min_points=min_points, beta_deg=beta_deg,
    )
    period = spec.period_s if include_period else 0.0
    tau = period + lat
    adjusted = scale * d_det - offset
    available = adjusted - over
    terms = {
        "d_det_m": d_det,
        "x_min_m": x0,
        "adjust_d_det_m": adjusted,
        "front_overhang_m": over,
        "available_m": available,
        "tau_s": tau,
        "lidar_period_s": period,
        "latency_s": lat,
        "a_brake_mps2": a,
        "margin": {"scale": scale, "offset_m": offset},
        **_params(spec, ground_angle_deg, ground_method, gap_m, width_m, min_points, beta_deg),
        "h_min_m": h,
    }
    if not available > 0 or not d_det > x0:
        raise DetectabilityError(
            f"v_max_safe is not positive for h_min_m={h!r} m on sensor {spec.name!r}: d_det = {d_det:.2f} m "
            f"(covered from {x0:.2f} m), adjust(d_det) − front_overhang_m = {available:.2f} m"
        )
    # v·τ + v²/(2a) = D  →  v = a·(−τ + sqrt(τ² + 2D/a))
    v = a * (-tau + math.sqrt(tau * tau + 2.0 * available / a))
    terms["braking_distance_m"] = v * tau + v * v / (2.0 * a)
    terms["v_max_kmh"] = v * 3.6
    return SafeSpeed(v_max_mps=v, terms=terms)


__all__ = [
    "DetectabilityError",
    "METHODS",
    "PS_MARGIN",
    "SafeLine",
    "SafeSpeed",
    "box_required_height",
    "column_count",
    "coverage_start",
    "detection_distance",
    "detection_range",
    "face_required_height",
    "line_range",
    "min_width",
    "required_height",
    "rows_needed",
    "safe_line",
    "safe_lines",
    "sweep_detection",
    "v_max_safe",
]
