"""The safety layer's sensing stages: a new LiDAR frame through the verifiable detector, its
health (lidar/health.py) and processing deadline, the frame deadline, and the stored frame
(paper Assumption "No Sensor Failure" as a run-time monitor; docs/safety.md "Sensor health",
"Latency chain and brake profile"). :class:`SensingMixin` is part of
:class:`~synsimplex.safety.layer.SafetyLayer`."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from synsimplex.lidar.health import FrameHealth, health_monitor
from synsimplex.lidar.overhead import obstacles_overhead
from synsimplex.lidar.range_image import RangeImage
from synsimplex.safety.interface import EgoState
from synsimplex.safety.step_types import SafetyStep, Tick
from synsimplex.safety.tracking import Frame


class SensingMixin:
    """Stages "sense", "health" and "deadline" of :class:`~synsimplex.safety.layer.SafetyLayer`."""

    config: Any
    detector: Any
    clock: Any
    spec: Any
    deadline_s: float
    _frame: Frame | None
    _health_fault: tuple[str, str] | None
    last_health: FrameHealth | None
    _fail: Any
    _track: Any

    def _sense(self, tick: Tick, cloud: Any | None) -> SafetyStep | None:
        """Stage "sense": a new LiDAR frame runs the detector; a healthy frame replaces the
        stored one. A detector error → emergency brake (the frame is not stored); an unhealthy
        frame (blind, dropout, blackout, noisy: lidar/health.py) is not stored either — it never
        refreshes the frame deadline — and the layer brakes until a healthy frame arrives."""
        if cloud is not None:
            t0 = time.perf_counter()
            try:
                c0 = self.clock() if self.clock is not None else 0.0
                detection = self.detector.detect(cloud)
                took = (self.clock() - c0) if self.clock is not None else 0.0
                health = self._frame_health(detection, cloud)
                if self.clock is not None and not took <= self.config.detection_deadline_s:
                    # (not <=: a NaN from a broken clock is stale too)
                    self._health_fault = ("stale frame", f"stale frame: detection took {took * 1e3:.1f} ms "
                                          f"(> detection_deadline_s {self.config.detection_deadline_s * 1e3:.1f} ms)")
                    self.last_health = health
                elif health is not None and not health.ok:
                    self.last_health, self._health_fault = health, ("lidar health", f"lidar health: {health.reason}")
                else:
                    self.last_health, self._health_fault = health, None
                    self._ingest(tick.t_s, detection, tick.ego)
                    tick.new_frame = True
            except Exception as exc:  # the safety layer's own sensor path failed: fail safe
                tick.timing["detect"] = (time.perf_counter() - t0) * 1e3
                return self._fail(tick.t_s, "lidar error", f"LiDAR frame rejected ({type(exc).__name__}: {exc}): emergency brake",
                                  self._track(tick.ego, ()), tick.timing)
            tick.timing["detect"] = (time.perf_counter() - t0) * 1e3
        tick.t_decide0 = time.perf_counter()
        return None

    def _frame_health(self, detection: Any, cloud: Any) -> FrameHealth | None:
        """The frame's health in the braking corridor (None = no organized frame to judge, e.g.
        a custom detector without ``range_image``, or ``health_check=False``)."""
        cfg = self.config
        if not cfg.health_check:
            return None
        frame = getattr(detection, "range_image", None)
        if not isinstance(frame, RangeImage):
            frame = cloud if isinstance(cloud, RangeImage) else None
        if frame is None:
            return None
        kw = getattr(self, "_health_kw", None)
        if kw is None or kw[0] is not frame.spec:  # the config is frozen: its monitor once per spec
            kw = self._health_kw = (frame.spec, health_monitor(
                frame.spec, corridor_half_width_m=float(cfg.health_corridor_half_width_m),
                min_valid_share=cfg.health_min_valid_share, max_dark_columns=cfg.health_max_dark_columns,
                max_range_noise_m=cfg.health_range_noise_limit_m(frame.spec),
                min_ground_distance_m=float(cfg.health_self_occlusion_m), forward_rad=0.0, road=cfg.road_model,
                beam_check=cfg.health_beam_check, min_beam_share=cfg.health_min_beam_share,
                max_beam_off_share=cfg.health_max_beam_off_share))
        ground = getattr(detection, "ground", None)
        ok_ground = isinstance(ground, np.ndarray) and ground.shape == frame.range_m.shape
        return kw[1](frame, ground if ok_ground else None)

    def _check_health(self, tick: Tick) -> SafetyStep | None:
        """Stage "health": the last frame received was unhealthy (fault "lidar health") or stale
        (fault "stale frame") → the layer cannot see the corridor → emergency brake until a
        healthy, timely frame."""
        if self._health_fault is None:
            return None
        fault, why = self._health_fault
        return self._fail(tick.t_s, fault, f"{why}: cannot see the braking corridor: emergency brake",
                          self._track(tick.ego, ()), tick.timing)

    def _check_deadline(self, tick: Tick) -> SafetyStep | None:
        """Stage "deadline": no frame yet, or the last one older than the deadline → brake."""
        if self._frame is None:
            return self._fail(tick.t_s, "lidar deadline", "lidar deadline: no LiDAR frame received yet", (), tick.timing)
        age = tick.t_s - self._frame.t_s
        if age > self.deadline_s:
            return self._fail(tick.t_s, "lidar deadline", f"lidar deadline: last frame {age:.3f} s ago (> {self.deadline_s:.3f} s)",
                              self._track(tick.ego, ()), tick.timing)
        return None

    def _overhead(self, detection: Any, ground_z: float) -> set[int]:
        """The indices of the detection's obstacles that are provably above the ego's swept volume
        (lidar/overhead.py), judged in one pass over the labels. Only parts whose lowest return is
        already above ego height + clearance are examined (the proof needs it); any doubt — no
        range image or labels, an error — means not overhead."""
        cfg = self.config
        if cfg.overhead_clearance_m is None:
            return set()
        frame, labels = getattr(detection, "range_image", None), getattr(detection, "labels", None)
        if not isinstance(frame, RangeImage) or labels is None:
            return set()
        need = cfg.ego_height_m + cfg.overhead_clearance_m
        wanted: dict[int, int] = {}  # obstacle index -> label
        for k, o in enumerate(detection.obstacles):
            z_min = getattr(o, "z_min_m", None)  # a custom detector need not report it
            try:
                if z_min is not None and float(z_min) - ground_z >= need:
                    wanted[k] = int(o.label)
            except Exception:  # cannot prove it: keep the part (fail safe)
                continue
        if not wanted:
            return set()
        try:
            verdicts = obstacles_overhead(frame, labels, sorted(set(wanted.values())), cfg.ego_height_m,
                                          cfg.overhead_clearance_m)
        except Exception:  # cannot prove it: keep every part (fail safe)
            return set()
        return {k for k, label in wanted.items() if bool(getattr(verdicts.get(label), "overhead", False))}

    def _ingest(self, t_s: float, detection: Any, ego: EgoState) -> None:
        """Store a detection's obstacles as the current frame (with the ego pose and time),
        except the parts proven overhead (outside the ego's swept volume)."""
        ground_z = -float(self.spec.mount_height_m)
        overhead = self._overhead(detection, ground_z)
        fps, hs, ns, ls = [], [], [], []
        for k, o in enumerate(detection.obstacles):
            fp = o.footprint
            if not isinstance(fp, Polygon) or fp.is_empty:
                raise ValueError(f"detector returned an obstacle without a polygon footprint: {fp!r}")
            if k in overhead:
                continue
            fps.append(fp)
            hs.append(float(o.z_max_m) - ground_z)
            ns.append(int(o.n_points))
            ls.append(int(o.label))
        self._frame = Frame(tuple(fps), tuple(hs), tuple(ns), tuple(ls), (ego.x_m, ego.y_m, ego.heading_rad), t_s)


__all__ = ["SensingMixin"]
