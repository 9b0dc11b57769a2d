"""Shared parts of the detectability analysis: its constants, its error type, the argument checks
and the ``config=`` adapter that lets every analysis function take the detector's
:class:`~synsimplex.lidar.pipeline.DetectorConfig`.

docs/design.md §"LiDAR safety perception" ("Detectability"); the model is described in
:mod:`synsimplex.lidar.detectability` and ``docs/detectability.md``.
"""

from __future__ import annotations

import contextvars
import functools
import inspect
import math
import warnings
from typing import Any, Literal

import numpy as np

from synsimplex.errors import Error
from synsimplex.lidar.column_model import NOISE_AWARE_TOL_M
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
