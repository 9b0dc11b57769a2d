"""The safe line y ≥ kx + b: exact cell bounds of h_req on a grid, the line of least mean gap above
them (an LP), piecewise lines, and the detection range / distance d_det(h).

docs/design.md "Detectability"; ``docs/detectability.md`` ("Exactness", "The safe line").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from synsimplex.lidar.detectability.args import (
    GRID_STEP_M,
    LINE_RANGE_MARGIN_M,
    DetectabilityError,
    _check_common,
    _number,
    _params,
    accepts_detector_config,
)
from synsimplex.lidar.detectability.curve import (
    _graded_window_sup,
    _incidence_ok,
    coverage_start,
    required_height,
    resolve_road,
)
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.road_model import RoadModel
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.memo import shared_memo
from synsimplex.validation import is_integer


# --------------------------------------------------------------------------------------------
# exact cell bounds, lines, distances
def _grid(x_min: float, x_max: float, step: float) -> np.ndarray:
    n = max(1, int(math.ceil((x_max - x_min) / step - 1e-9)))
    return np.linspace(x_min, x_max, n + 1)


def _cell_bounds(
    spec: LidarSpec,
    nodes: np.ndarray,
    config: DetectorConfig,
    gap_m: float,
    width_m: float | None,
    road: RoadModel | None = None,
) -> np.ndarray:
    """U_i ≥ sup of h_req over [x_i, x_{i+1}] for consecutive grid nodes (exact up to the window
    union): the face ranges of every x in the cell lie in [x_i, far(x_{i+1})] and the rows needed
    grow with x (fewer columns), so the one-column supremum over that window with the rows of
    x_{i+1} bounds the whole cell. On a graded ``road``: the worst of its slopes
    (:func:`~synsimplex.lidar.detectability.curve.road_slopes`)."""
    lo, hi = nodes[:-1], nodes[1:]
    u = _graded_window_sup(spec, config, gap_m, road, lo, hi, width_m)
    # incidence is largest at the near end of the cell
    return np.where(_incidence_ok(lo, width_m, config.beta_deg), u, np.inf)


@dataclass(frozen=True)
class SafeLine:
    """A guaranteed upper bound y = k·x + b on h_req(x) over [x_min_m, x_max_m].

    Attributes:
        k: slope, m per m.
        b: intercept, m.
        x_min_m, x_max_m: the range where the bound holds, m.
        max_gap_m: largest (line − h_req) on the evaluation grid, m.
        mean_gap_m: mean (line − h_req) on the grid, m (what the fit minimises).
        params: the analysis parameters (sensor, the detector's thresholds, method and
            ``min_points`` = its minimum cluster size, the obstacle's gap and width).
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


@accepts_detector_config
def safe_line(
    spec: LidarSpec,
    x_min_m: float | None = None,
    x_max_m: float | None = None,
    *,
    config: DetectorConfig | None = None,
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    step_m: float = GRID_STEP_M,
    road: RoadModel | None = None,
) -> SafeLine:
    """The line y = kx + b on or above h_req(x) over [x_min_m, x_max_m] with the least mean gap,
    for the detector ``config`` (:class:`~synsimplex.lidar.pipeline.DetectorConfig`) and an
    obstacle of ground clearance ``gap_m`` and face width ``width_m`` (:func:`required_height`).

    Guaranteed between grid points too: every cell's exact bound (``_cell_bounds``) is below the
    line at both cell ends, hence on the whole cell. Defaults: x_min = :func:`coverage_start`,
    x_max = :func:`line_range`'s far end. Raises :class:`DetectabilityError` when h_req is
    infinite somewhere in the range (no line can bound it). ``road``: the road model
    (:func:`~synsimplex.lidar.detectability.curve.required_height`; None = the graded default).
    """
    _check_common(spec, gap_m, width_m)
    road = resolve_road(road)
    kw = dict(config=config, gap_m=gap_m, width_m=width_m, road=road)
    if x_min_m is None or x_max_m is None:
        lo_d, hi_d = line_range(spec, **kw)
        x_min_m = lo_d if x_min_m is None else x_min_m
        x_max_m = hi_d if x_max_m is None else x_max_m
    x0, x1 = _number("x_min_m", x_min_m), _number("x_max_m", x_max_m)
    step = _number("step_m", step_m)
    if step <= 0:
        raise DetectabilityError(f"step_m must be > 0 m, got {step_m!r}")
    start = coverage_start(spec, config=config, road=road)
    if x0 < start - 1e-9:
        raise DetectabilityError(
            f"x_min_m={x0!r} is nearer than the first ground return ({start:.3f} m): not covered"
        )
    if not x1 > x0:
        raise DetectabilityError(f"x_max_m ({x1!r}) must be > x_min_m ({x0!r})")
    nodes = _grid(x0, x1, step)
    bounds = _cell_bounds(spec, nodes, config, gap_m, width_m, road)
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
        params=_params(spec, config, gap_m, width_m, road),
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
    """A piecewise-linear guaranteed bound: one :func:`safe_line` per sub-range, with its keywords
    (the detector ``config``, the obstacle's ``gap_m`` / ``width_m``, ``step_m``).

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
        if not is_integer(pieces) or pieces < 1:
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
    config: DetectorConfig | None = None,
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    road: RoadModel | None = None,
) -> tuple[float, float]:
    """Default range (m) where a single safe line is meaningful: from :func:`coverage_start` to
    the distance where h_req first exceeds ``h_cap_m`` (default 1 m: beyond it only tall
    obstacles are guaranteed, and a line summarising that is of little use), and at most
    :data:`LINE_RANGE_MARGIN_M` inside the sensor range (in the last centimetres before the range
    limit the low beams' face returns leave the range one by one and h_req shoots up; a line
    pinned by them would be needlessly steep everywhere else). Detector ``config`` and obstacle
    (``gap_m``, ``width_m``) as :func:`safe_line`."""
    x0, d = detection_range(spec, h_cap_m, config=config, gap_m=gap_m, width_m=width_m, road=road)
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
    config: DetectorConfig | None = None,
    gap_m: float = 0.0,
    width_m: float | None = 1.8,
    step_m: float = GRID_STEP_M,
    road: RoadModel | None = None,
) -> tuple[float, float]:
    """(x_min, d_det), m: every obstacle of top height ≥ ``h_min_m`` (and the stated width)
    whose face is at a distance in [x_min, d_det] is guaranteed detected by the detector
    ``config`` (:class:`~synsimplex.lidar.pipeline.DetectorConfig`).

    x_min is :func:`coverage_start`; d_det is the first grid node whose cell bound exceeds
    ``h_min_m`` (a lower bound on the exact value, within ``step_m``), so it is also limited by
    the sensor range. (x_min, x_min) when not even the first cell qualifies. ``road``: the road
    model (None = the graded default; ``RoadModel.flat()`` = the flat plane).
    """
    _check_common(spec, gap_m, width_m)
    h = _number("h_min_m", h_min_m)
    if h < 0:
        raise DetectabilityError(f"h_min_m must be >= 0 m, got {h_min_m!r}")
    road = resolve_road(road)
    return _detection_range_cached(_geometry_only(spec), h, config, float(gap_m),
                                   None if width_m is None else float(width_m), float(_number("step_m", step_m)), road)


@shared_memo(maxsize=64)
def _geometry_only(spec: LidarSpec) -> LidarSpec:
    """``spec`` with the fields the analysis does not read (spin rate, description, table source)
    set to one value, so that one memo entry serves them all: a campaign that draws the frame rate
    (the spin rate) asks for the same d_det at every rate. The beam table, columns, mount height,
    range limits and the name (which states the sensor's noise bound) are kept."""
    canonical = dict(rotation_hz=10.0, description="", beam_table_source="datasheet")
    if all(getattr(spec, k) == v for k, v in canonical.items()):
        return spec
    return spec.with_(**canonical)


def _read_only(u: np.ndarray) -> np.ndarray:
    u.setflags(write=False)
    return u


#: cells evaluated per block while scanning for d_det (the scan stops at the first cell above h)
_SCAN_BLOCK = 400


@shared_memo(maxsize=512)  # a campaign's workers adopt the driver's entries (synsimplex.memo)
def _detection_range_cached(spec: LidarSpec, h: float, config: DetectorConfig, gap_m: float,
                            width_m: float | None, step: float, road: RoadModel) -> tuple[float, float]:
    """:func:`detection_range` on checked arguments, memoised (a pure function of frozen inputs;
    the safety layer and the campaigns ask for the same few d_det many times). The cells are
    scanned near to far in blocks and the scan stops at the first cell whose bound exceeds h."""
    x0 = coverage_start(spec, config=config, road=road)
    if not math.isfinite(x0):
        return (x0, x0)
    nodes = _grid(x0, float(spec.max_range_m), step)
    first_ok = 0 if config.ground_method != "noise_aware" else None
    for a in range(0, nodes.shape[0] - 1, _SCAN_BLOCK):
        u = _scan_block(spec, config, gap_m, width_m, step, road, a)
        if first_ok is None:
            # noise_aware: its guarantee may begin beyond the first ground return (a face pair
            # closer than the noise slack): x_min is the first node from which the cells are bounded
            ok = np.flatnonzero(np.isfinite(u))
            if ok.size == 0:
                continue
            first_ok = a + int(ok[0])
            u = u[ok[0]:]
            a = first_ok
        bad = np.flatnonzero(~(u <= h))
        if bad.size:
            return (float(nodes[first_ok]), float(nodes[a + int(bad[0])]))
    if first_ok is None:
        return (x0, x0)
    return (float(nodes[first_ok]), float(nodes[-1]))


@shared_memo(maxsize=256, adopt=_read_only)
def _scan_block(spec: LidarSpec, config: DetectorConfig, gap_m: float, width_m: float | None, step: float,
                road: RoadModel, a: int) -> np.ndarray:
    """The cell bounds of scan block ``a`` (nodes a … a + :data:`_SCAN_BLOCK` of the d_det grid),
    memoised: they do not depend on the height asked for, so every d_det(h) of one sensor,
    detector, obstacle and road shares them (a boundary campaign asks for hundreds of heights;
    each graded block costs ≈ 1 s). Read-only: the caller must not write into it."""
    x0 = coverage_start(spec, config=config, road=road)
    nodes = _grid(x0, float(spec.max_range_m), step)
    u = _cell_bounds(spec, nodes[a:a + _SCAN_BLOCK + 1], config, gap_m, width_m, road)
    u.setflags(write=False)
    return u


@accepts_detector_config
def detection_distance(spec: LidarSpec, h_min_m: float, **kw: Any) -> float:
    """d_det(h_min), m: the distance within which every obstacle of height ≥ ``h_min_m`` (and the
    stated width) is guaranteed detected: :func:`detection_range`'s far end, with its keywords
    (``config``, ``gap_m``, ``width_m``, ``step_m``, ``road``); the near limit is :func:`coverage_start`."""
    return detection_range(spec, h_min_m, **kw)[1]
