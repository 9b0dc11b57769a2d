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

**Cluster rule.** Depth clustering keeps clusters of ≥ ``min_points`` pixels (the config's
``min_cluster_size``). A face of width w whose nearest point is at distance x, perpendicular to
the line of sight through its centre, spans the angle 2·atan(w / 2x); an open angular interval of that length contains at least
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

**Parameters.** Every analysis function takes the detector it is about as one
:class:`~synsimplex.lidar.pipeline.DetectorConfig` (``config=``: ground angle and method, β,
``min_cluster_size``; default ``DetectorConfig()``), plus the sensor spec and the obstacle model
(``gap_m``, ``width_m``) and its own arguments. The old keywords (``ground_angle_deg``,
``ground_method``, ``beta_deg``, ``min_points``) still work with a ``DeprecationWarning``; they
become a DetectorConfig in one place, :func:`~synsimplex.lidar.detectability.args.resolve_config`
(:func:`analysis_config` builds one from those names with their checks).

**Where it lives.** This package's entry module re-exports every name: ``args`` (constants,
:class:`DetectabilityError`, argument checks, the ``config=`` resolution), ``curve`` (column
counts, h_req of a face / box, the near limit), ``line`` (cell bounds, safe lines, d_det),
``speed`` (v_max_safe), ``sweep`` (the ray-cast check of the guarantee) and ``robust`` (how
fragile a chosen h_min is). The old module paths
``synsimplex.lidar.detectability_args`` / ``_curve`` / ``_line`` / ``_speed`` / ``_sweep`` are thin
aliases of these modules (issue 18 moved the family into this folder).
"""

from __future__ import annotations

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
from synsimplex.lidar.detectability.args import (  # noqa: F401 - re-exported: one import path
    DEFAULT_FRONT_OVERHANG_M, DETECTOR_KEYWORDS, GRID_STEP_M, LINE_RANGE_MARGIN_M, METHODS,
    PS_MARGIN, SMOOTHED_CENTRE_TOL, DetectabilityError, GroundMethod, _check_common, _distances, _number,
    _params, accepts_detector_config, analysis_config, resolve_config,
)
from synsimplex.lidar.detectability.curve import (  # noqa: F401
    ROAD_CHANGE_SLOPE_SAMPLES, ROAD_KNOT_STEP_M, ROAD_SLOPE_SAMPLES, _face_window, _graded_sup, _incidence_ok,
    _rows_at, box_required_height, column_count, coverage_start, face_required_height, min_width, noise_road_model,
    required_height, resolve_road, road_changes, road_knots, road_slopes, rows_needed,
)
from synsimplex.lidar.road_model import RoadModel  # noqa: F401 - the analysis' road parameter
from synsimplex.lidar.detectability.line import (  # noqa: F401
    SafeLine, _cell_bounds, _fit_line, _grid, _upper_hull, detection_distance, detection_range,
    line_range, safe_line, safe_lines,
)
from synsimplex.lidar.detectability.speed import SafeSpeed, _speed_inputs, v_max_safe  # noqa: F401
from synsimplex.lidar.detectability.sweep import sweep_detection
from synsimplex.lidar.detectability.robust import h_min_sensitivity, robust_h_min

__all__ = [
    "DetectabilityError",
    "METHODS",
    "PS_MARGIN",
    "RoadModel",
    "SafeLine",
    "SafeSpeed",
    "analysis_config",
    "box_required_height",
    "column_count",
    "coverage_start",
    "detection_distance",
    "detection_range",
    "face_required_height",
    "h_min_sensitivity",
    "line_range",
    "min_width",
    "required_height",
    "road_changes",
    "road_knots",
    "road_slopes",
    "robust_h_min",
    "rows_needed",
    "safe_line",
    "safe_lines",
    "sweep_detection",
    "v_max_safe",
]
