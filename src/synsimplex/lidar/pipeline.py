"""The verifiable LiDAR obstacle detector: projection → ground removal → depth clustering →
obstacles (docs/design.md §"LiDAR safety perception"; paper §Related Work / Perception Simplex).

``LidarDetector(spec, config).detect(cloud)`` runs the four numba/numpy stages and reports the
wall time of each (ms). The configuration is frozen and validated: the detectability envelope
(``detectability.py``) is derived for a given configuration, so a detector must not change its
thresholds behind the analysis' back.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from synsimplex.errors import Error
from synsimplex.lidar.clustering import label_clusters, label_kernel_args, label_seeded_kernel
from synsimplex.lidar.ground_methods import DEFAULT_METHOD, METHODS, GroundMethod, ground_method
from synsimplex.lidar.ground import ground_mask, verified_ground_columns, verified_kernel_args
from synsimplex.lidar.io import PointCloud, PointCloudError
from synsimplex.lidar.obstacles import Obstacle, extract_obstacles, group_at_kernel, obstacles_from_groups
from synsimplex.lidar.range_image import RangeImage, project
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_finite_real, is_integer, is_real

STAGES = ("projection", "ground", "clustering", "obstacles", "total")


class ConfigError(Error, ValueError):
    """Invalid detector configuration; the message names the field and the value."""


def _angle(name: str, value: object) -> None:
    if not is_real(value):
        raise ConfigError(f"DetectorConfig.{name} must be a number of degrees, got {value!r}")
    if not (math.isfinite(float(value)) and 0.0 < float(value) < 90.0):
        raise ConfigError(f"DetectorConfig.{name} must be in (0, 90) degrees, got {value!r}")


def _posint(name: str, value: object) -> None:
    if not is_integer(value) or value < 1:
        raise ConfigError(f"DetectorConfig.{name} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class DetectorConfig:
    """Detector parameters (frozen, validated on construction).

    Attributes:
        ground_angle_deg: ground-removal threshold on α, degrees in (0, 90) (PS: 10°).
        ground_method: ``"noise_aware"`` (default: the column scan with the sensor's stated range
            and angle noise bounds and restarts at the local ground height; the detectability
            analysis models it for those bounds), ``"verified"`` (the noise-free rule VOD models)
            or ``"smoothed"`` (PRBonn: Savitzky–Golay + BFS).
        beta_deg: depth-clustering threshold θ on β, degrees in (0, 90) (PS: 10°).
        smooth_window: Savitzky–Golay window of the ``smoothed`` method, odd ≥ 3.
        min_cluster_size, max_cluster_size: kept cluster sizes in pixels, 1 ≤ min ≤ max.
        lowest_ground_tol_m: ``verified`` / ``noise_aware``: the lowest valid pixel of a column is
            ground when within this height of the plane ``z = −mount_height_m`` (m, ≥ 0), and the
            ``noise_aware`` restart tolerance; its analysis assumes 0.2 m (``ground.py``).
    """

    ground_angle_deg: float = 10.0
    ground_method: GroundMethod = DEFAULT_METHOD
    beta_deg: float = 10.0
    smooth_window: int = 5
    min_cluster_size: int = 10
    max_cluster_size: int = 20000
    lowest_ground_tol_m: float = 0.2

    def __post_init__(self) -> None:
        _angle("ground_angle_deg", self.ground_angle_deg)
        _angle("beta_deg", self.beta_deg)
        if self.ground_method not in METHODS:
            raise ConfigError(f"DetectorConfig.ground_method must be one of {METHODS}, got {self.ground_method!r}")
        _posint("smooth_window", self.smooth_window)
        if self.smooth_window < 3 or self.smooth_window % 2 == 0:
            raise ConfigError(f"DetectorConfig.smooth_window must be odd and >= 3, got {self.smooth_window!r}")
        _posint("min_cluster_size", self.min_cluster_size)
        _posint("max_cluster_size", self.max_cluster_size)
        if self.min_cluster_size > self.max_cluster_size:
            raise ConfigError(
                f"DetectorConfig.min_cluster_size ({self.min_cluster_size}) must be <= "
                f"max_cluster_size ({self.max_cluster_size})"
            )
        tol = self.lowest_ground_tol_m
        if not is_finite_real(tol) or tol < 0:
            raise ConfigError(f"DetectorConfig.lowest_ground_tol_m must be finite and >= 0, got {tol!r}")


@dataclass(frozen=True, eq=False)
class Detection:
    """Result of one sweep.

    Attributes:
        obstacles: the clusters as :class:`Obstacle`, by label.
        range_image: the projected sweep (with its drop counts).
        ground: (R, C) bool ground mask.
        labels: (R, C) int32 cluster labels (0 = none).
        timing_ms: wall time per stage, ms (keys :data:`STAGES`).
    """

    obstacles: list[Obstacle]
    range_image: RangeImage
    ground: np.ndarray
    labels: np.ndarray
    timing_ms: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The ``synsimplex detect --json`` document (docs/design.md "Contracts")."""
        return {
            "obstacles": [o.to_dict() for o in self.obstacles],
            "timing_ms": {k: round(v, 3) for k, v in self.timing_ms.items()},
        }


class LidarDetector:
    """Range image → ground removal → depth clustering → obstacles for one sensor.

    Args:
        spec: the sensor geometry (beam table, columns, mount height, range limits).
        config: thresholds (default: Perception Simplex's 10°/10°, clusters 10…20000 pixels).
        warmup: compile / load the numba kernels now (on a tiny synthetic sweep), so that the
            first :meth:`detect` is not slowed by JIT compilation.
    """

    def __init__(self, spec: LidarSpec, config: DetectorConfig | None = None, *, warmup: bool = False) -> None:
        if not isinstance(spec, LidarSpec):
            raise ConfigError(f"LidarDetector needs a LidarSpec, got {type(spec).__name__}")
        config = DetectorConfig() if config is None else config
        if not isinstance(config, DetectorConfig):
            raise ConfigError(f"LidarDetector config must be a DetectorConfig, got {type(config).__name__}")
        self.spec = spec
        self.config = config
        # the kernels' arguments for frames with a FrameDelta (config validated above)
        self._verified_args = verified_kernel_args(
            spec, config.ground_angle_deg, config.lowest_ground_tol_m, config.ground_method
        )
        self._label_args = label_kernel_args(spec, config.beta_deg, config.min_cluster_size, config.max_cluster_size)
        self._base_grounds: dict[int, tuple[RangeImage, np.ndarray | None]] = {}
        if warmup:
            self.warmup()

    def _clean_base_ground(self, ri: RangeImage) -> np.ndarray | None:
        """The ground mask of ``ri``'s delta base when ``ri`` may be detected incrementally: a
        delta that still holds, the ``verified`` method, and a base whose every return is ground
        (nothing to cluster outside the changed columns). None = detect the whole frame."""
        delta = ri.delta
        if delta is None or not ground_method(self.config.ground_method).column_scan or not delta.holds_for(ri):
            return None
        entry = self._base_grounds.get(id(delta.base))
        if entry is None or entry[0] is not delta.base:
            cfg = self.config
            g = ground_mask(delta.base, cfg.ground_angle_deg, cfg.ground_method, lowest_tol_m=cfg.lowest_ground_tol_m)
            clean = not (delta.base.valid & ~g).any()
            if len(self._base_grounds) >= 8:  # bases are per sensor; a few at most
                self._base_grounds.clear()
            entry = self._base_grounds[id(delta.base)] = (delta.base, g if clean else None)  # holds the base
        return entry[1]

    def warmup(self) -> None:
        """Run this detector's kernels once on a small synthetic sweep (its own ground method
        only: a first run compiles, or loads from numba's cache, just what it will use)."""
        warm_kernels((self.config.ground_method,))

    def detect(self, cloud: PointCloud | RangeImage) -> Detection:
        """Detect obstacles in one sweep (sensor frame). Raises ``PointCloudError`` on bad input.

        ``cloud`` is a point cloud (projected here) or an organized frame already laid out as
        this detector's range image (e.g. :func:`synsimplex.lidar.raycast.simulate_range_image`);
        the latter must carry this detector's spec, since the rows are its beams.
        """
        cfg = self.config
        t0 = time.perf_counter()
        if isinstance(cloud, RangeImage):
            if cloud.spec != self.spec:
                raise PointCloudError(
                    f"range image of sensor {cloud.spec.name!r} handed to a detector for {self.spec.name!r}: "
                    "an organized frame must use the detector's own beam table and columns"
                )
            ri = cloud
        else:
            ri = project(cloud, self.spec)
        t1 = time.perf_counter()
        base_ground = self._clean_base_ground(ri)
        obstacles = None
        if base_ground is not None:
            # a frame derived from a clean base (FrameDelta): the verified scan reads one column
            # at a time, so only the changed columns can differ from the base's mask, and every
            # pixel left to cluster lies in them; seeding there gives the very same labels
            columns = ri.delta.columns
            ground = base_ground.copy()
            tan_thr, ground_z, tol, sigma, restart, sigma_angle = self._verified_args
            verified_ground_columns(
                ri.range_m, ri.xyz, tan_thr, ground_z, tol, columns, ground, sigma, restart, sigma_angle
            )
            t2 = time.perf_counter()
            # the ground mask itself, read as "cluster where not ground" (no negated copy)
            labels, _, labelled, complete = label_seeded_kernel(ri.range_m, ground, *self._label_args, columns, False)
            t3 = time.perf_counter()
            if complete:  # (else the premise failed: a cluster left the columns; redo it all)
                obstacles = obstacles_from_groups(group_at_kernel(labels, ri.xyz, labelled))
        if obstacles is None:
            ground = ground_mask(
                ri, cfg.ground_angle_deg, cfg.ground_method, cfg.smooth_window, lowest_tol_m=cfg.lowest_ground_tol_m
            )
            t2 = time.perf_counter()
            # ~ground suffices: the labelling never starts from or joins an empty pixel (range 0),
            # so "valid & ~ground" would give the same labels for one more pass over the image
            labels = label_clusters(ri, ~ground, cfg.beta_deg, cfg.min_cluster_size, cfg.max_cluster_size)
            t3 = time.perf_counter()
            obstacles = extract_obstacles(ri, labels)
        t4 = time.perf_counter()
        timing = {
            "projection": (t1 - t0) * 1e3,
            "ground": (t2 - t1) * 1e3,
            "clustering": (t3 - t2) * 1e3,
            "obstacles": (t4 - t3) * 1e3,
            "total": (t4 - t0) * 1e3,
        }
        return Detection(obstacles=obstacles, range_image=ri, ground=ground, labels=labels, timing_ms=timing)


def warm_kernels(methods: Sequence[str] = METHODS) -> None:
    """Compile (or load from numba's cache) the pipeline kernels of the given ground ``methods``
    (default: all) once, for point clouds with and without a ring index."""
    spec = LidarSpec(
        name="warmup", beam_inclinations_rad=(0.05, 0.0, -0.1, -0.2), n_cols=16, mount_height_m=1.0, max_range_m=50.0
    )
    ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    pts = []
    for inc in spec.beam_inclinations_rad:
        d = 1.0 / max(math.tan(-inc), 0.05) if inc < 0 else 5.0
        pts.append(np.c_[d * np.cos(inc) * np.cos(ang), d * np.cos(inc) * np.sin(ang), d * np.sin(inc) * np.ones(16)])
    xyz = np.vstack(pts).astype(np.float32)
    for ring in (None, np.repeat(np.arange(4), 16)):
        cloud = PointCloud(xyz=xyz, ring=ring, ring_order="top_down", source="warmup")
        for method in methods:
            LidarDetector(spec, DetectorConfig(ground_method=method, min_cluster_size=1)).detect(cloud)


def time_detector(
    detector: LidarDetector, cloud: PointCloud, repeats: int = 50, warmup_runs: int = 3, stat: str = "median"
) -> dict[str, float]:
    """Wall time per stage over ``repeats`` runs after ``warmup_runs`` (ms): the per-stage
    ``"median"`` (default) or ``"min"`` (the least disturbed run, for a loaded machine)."""
    if stat not in ("median", "min"):
        raise ConfigError(f"time_detector stat must be 'median' or 'min', got {stat!r}")
    for _ in range(max(warmup_runs, 1)):
        detector.detect(cloud)
    runs = [detector.detect(cloud).timing_ms for _ in range(max(int(repeats), 1))]
    reduce = np.median if stat == "median" else np.min
    return {k: float(reduce([r[k] for r in runs])) for k in STAGES}


__all__ = ["ConfigError", "Detection", "DetectorConfig", "LidarDetector", "STAGES", "time_detector", "warm_kernels"]
