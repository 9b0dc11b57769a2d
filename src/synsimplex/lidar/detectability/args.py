"""Shared parts of the detectability analysis: its constants, its error type, the argument checks
and the one parameter object of the detector it analyses: every analysis function takes the
detector's :class:`~synsimplex.lidar.pipeline.DetectorConfig` as ``config=``
(:func:`accepts_detector_config`; the old keyword bundle is a deprecated path resolved in
:func:`resolve_config`).

docs/design.md §"LiDAR safety perception" ("Detectability"); the model is described in
:mod:`synsimplex.lidar.detectability` and ``docs/detectability.md``.
"""

from __future__ import annotations

import functools
import inspect
import math
import warnings
from typing import Any

import numpy as np

from synsimplex.errors import Error
from synsimplex.lidar.column_model import NOISE_AWARE_TOL_M
from synsimplex.lidar.ground_methods import METHODS, GroundMethod  # noqa: F401  (re-exported)
from synsimplex.lidar.pipeline import DetectorConfig
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_integer, is_real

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
# the detector's parameters: one DetectorConfig
#: the old analysis keyword ← the DetectorConfig field it stood for (the detector's own names)
DETECTOR_KEYWORDS = {"ground_angle_deg": "ground_angle_deg", "ground_method": "ground_method",
                     "beta_deg": "beta_deg", "min_points": "min_cluster_size"}


def analysis_config(
    ground_angle_deg: object = 10.0,
    ground_method: object = "noise_aware",
    beta_deg: object = 10.0,
    min_points: object = 10,
) -> DetectorConfig:
    """The :class:`~synsimplex.lidar.pipeline.DetectorConfig` of the analysis' old keyword names,
    checked with their messages (:class:`DetectabilityError` naming the keyword and the value).

    ``min_points`` may be 0 (VOD's "any cluster"): a cluster has one pixel or more, so the analysis
    of 0 is that of 1 and the config holds ``min_cluster_size=1``.
    """
    thr = _number("ground_angle_deg", ground_angle_deg)
    if not 0.0 < thr < 90.0:
        raise DetectabilityError(f"ground_angle_deg must be in (0, 90) degrees, got {ground_angle_deg!r}")
    if ground_method not in METHODS:
        raise DetectabilityError(f"ground_method must be one of {METHODS}, got {ground_method!r}")
    if not is_integer(min_points) or min_points < 0:
        raise DetectabilityError(f"min_points must be an integer >= 0, got {min_points!r}")
    b = _number("beta_deg", beta_deg)
    if not 0.0 < b < 90.0:
        raise DetectabilityError(f"beta_deg must be in (0, 90) degrees, got {beta_deg!r}")
    return DetectorConfig(ground_angle_deg=thr, ground_method=ground_method, beta_deg=b,
                          min_cluster_size=max(1, int(min_points)))


def resolve_config(fname: str, config: object, legacy: dict[str, Any]) -> DetectorConfig:
    """The one place an analysis function's detector parameters are decided: ``config`` (a
    :class:`~synsimplex.lidar.pipeline.DetectorConfig`; None = its defaults) or, deprecated, the
    old keywords in ``legacy`` (:data:`DETECTOR_KEYWORDS`) turned into one by
    :func:`analysis_config`. Both at once is an error naming the keywords; so is a
    ``noise_aware`` config with another ground tolerance than the analysis models."""
    if isinstance(config, str):  # the old positional ground method: coverage_start(spec, "verified")
        config, legacy = None, {**legacy, "ground_method": config}
    if legacy and config is not None:
        raise DetectabilityError(f"{fname}: pass config= or {', '.join(k for k in DETECTOR_KEYWORDS if k in legacy)}, not both")
    if legacy:
        config = analysis_config(**legacy)
    elif config is None:
        config = DetectorConfig()
    if not isinstance(config, DetectorConfig):
        raise DetectabilityError(f"{fname} config must be a DetectorConfig, got {type(config).__name__}")
    if config.ground_method == "noise_aware" and config.lowest_ground_tol_m != NOISE_AWARE_TOL_M:
        raise DetectabilityError(
            f"{fname}: the noise_aware analysis is for lowest_ground_tol_m = {NOISE_AWARE_TOL_M} m, "
            f"the config has {config.lowest_ground_tol_m!r}"
        )
    return config


def accepts_detector_config(fn):
    """Give an analysis function its detector parameters as one resolved ``config``
    (:func:`resolve_config`), so the analysis cannot drift from the detector it is about. The old
    keywords (``ground_angle_deg``, ``ground_method``, ``beta_deg``, ``min_points``) still work:
    they raise a ``DeprecationWarning`` and become a DetectorConfig in that one place."""

    params = inspect.signature(fn).parameters
    # a config that may come positionally (coverage_start(spec, config)): its index, else None
    slot = list(params).index("config") if "config" in params and \
        params["config"].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD else None

    @functools.wraps(fn)
    def wrapper(*args: Any, **kw: Any) -> Any:
        legacy = {k: kw.pop(k) for k in DETECTOR_KEYWORDS if k in kw}
        if slot is not None and len(args) > slot:
            kw["config"], args = args[slot], args[:slot] + args[slot + 1:]
        config = kw.get("config")
        # resolved into the function's own config parameter, or its **kw (forwarded as config=)
        kw["config"] = resolve_config(fn.__name__, config, legacy)
        if legacy or isinstance(config, str):
            given = ", ".join(k for k in DETECTOR_KEYWORDS if k in legacy) or "ground_method"
            warnings.warn(f"{fn.__name__}({given}=…) is deprecated: pass the detector's DetectorConfig as config=",
                          DeprecationWarning, stacklevel=2)
        return fn(*args, **kw)

    return wrapper


def _number(name: str, value: object) -> float:
    if not is_real(value):
        raise DetectabilityError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise DetectabilityError(f"{name} must be finite, got {value!r}")
    return v


def _check_common(spec: LidarSpec, gap_m: float, width_m: float | None) -> None:
    """The sensor and the obstacle model (its ground clearance and face width, m) of an analysis
    call; the detector's parameters are checked by :func:`resolve_config`."""
    if not isinstance(spec, LidarSpec):
        raise DetectabilityError(f"spec must be a LidarSpec, got {type(spec).__name__}")
    g = _number("gap_m", gap_m)
    if g < 0:
        raise DetectabilityError(f"gap_m must be >= 0 m, got {gap_m!r}")
    if width_m is not None:
        w = _number("width_m", width_m)
        if w <= 0:
            raise DetectabilityError(f"width_m must be > 0 m (or None for the one-column model), got {width_m!r}")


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


def _params(spec: LidarSpec, config: DetectorConfig, gap_m: float, width_m: float | None,
            road: Any = None) -> dict:
    """The analysis parameters as reported in :class:`SafeLine` / :class:`SafeSpeed` (the old
    keyword names: ``min_points`` is the config's ``min_cluster_size``); ``road`` (a RoadModel)
    adds its terms under ``"road"``."""
    extra = {} if road is None else {"road": road.to_dict()}
    return {
        "sensor": spec.name,
        "mount_height_m": spec.mount_height_m,
        "ground_angle_deg": float(config.ground_angle_deg),
        "ground_method": config.ground_method,
        "gap_m": float(gap_m),
        "width_m": None if width_m is None else float(width_m),
        "min_points": int(config.min_cluster_size),
        "beta_deg": float(config.beta_deg),
        **extra,
    }
