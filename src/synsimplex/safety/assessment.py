"""The safety layer's "assess" stage: coverage of every verified obstacle by the ML detections,
the zones of the unseen ones (M2S: the lanes are the only ML output used), one criticality test
(:func:`~synsimplex.safety.braking.critical_bands`) and the plan-path promotion to zone 1
(paper §Application to AVs, "Machine Learning Layer to Safety Layer Communication"; docs/safety.md
"Zones", "Criticality"). :class:`AssessmentMixin` is part of
:class:`~synsimplex.safety.layer.SafetyLayer` (it needs the layer's ``config``, ``latency_s``,
``speed_cap_mps``, ``zone_policy``, stored frame and Ver caches)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from synsimplex.safety.interface import EgoState, LaneEstimate, Proposal
from synsimplex.safety.braking import bands_of, critical_bands, zone_speed_mps
from synsimplex.safety.coverage import COVERAGE_BUDGET, budget_depth_tolerance_m, plain_db
from synsimplex.safety.step_types import Assessment, LayerState, Tick
from synsimplex.safety.tracking import Frame, ObstacleFields, TrackedObstacle, track_fields
from synsimplex.safety.zones import ZONE_RESPONSE, LaneZones, ZoneAssignment, strongest


def _plain_nonnegative(*values: Any) -> bool:
    """Is every value (a number or a list of numbers) a plain float in [0, inf) — what
    braking.check_number accepts unchanged?"""
    for v in values:
        for x in (v if type(v) is list else (v,)):
            if not (type(x) is float and 0.0 <= x < math.inf):
                return False
    return True


def ml_footprints(proposal: Proposal) -> tuple[list[np.ndarray], list[str]]:
    """The ML detections' footprints as (N ≥ 1, 2) float arrays of finite vertices, and a note for
    each one that is not (left out: docs/safety.md "Fail-safes"). Footprints of one vertex count
    (the common case: every box of a perception stack) are converted and checked in one call,
    the rows of one array; anything else one by one."""
    dets = proposal.detections or ()
    if not dets:
        return [], []
    try:
        stack = np.asarray([getattr(det, "footprint", det) for det in dets], dtype=np.float64)
    except (TypeError, ValueError):  # ragged or not numbers: one by one says which
        stack = None
    if stack is not None and stack.ndim == 3 and stack.shape[1] >= 1 and stack.shape[2] == 2 \
            and np.isfinite(stack).all():
        return list(stack), []
    good, bad = [], []
    for k, det in enumerate(dets):
        try:
            pts = np.asarray(getattr(det, "footprint", det), dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 1 or not np.all(np.isfinite(pts)):
                raise ValueError
        except (TypeError, ValueError):
            bad.append(f"detection {k} ignored (malformed footprint)")
            continue
        good.append(pts)
    return good, bad


class AssessmentMixin:
    """Stage "assess" of :class:`~synsimplex.safety.layer.SafetyLayer` and its helpers."""

    config: Any
    latency_s: float
    speed_cap_mps: float
    zone_policy: Any
    _frame: Frame | None

    def _assess(self, tick: Tick, proposal: Proposal) -> Assessment:
        """Stage "assess": coverage of every verified obstacle by the ML detections, zones of the
        unseen ones (all of them: S2M keep-outs include obstacles beside the ego), criticality of
        those ahead of the front bumper, and the plan-path promotion (M2S)."""
        cfg = self.config
        ego = tick.ego
        detections, notes = ml_footprints(proposal)
        coords: list = []  # (the footprints' coordinates where tracking read them: the zones reuse them)
        # (the tick's zone speed, for the coverage tolerance and the criticality, where the first needs it)
        zs = self._zone_speed(float(ego.speed_mps)) if cfg.coverage_depth_tolerance_m == COVERAGE_BUDGET else None
        fields_of = track_fields(self._frame, ego, detections, cfg.coverage_limit, self._coverage_tolerance(ego, zs),
                                 coords)
        fields_of = self._check_covered(fields_of, proposal, ego, notes)
        idx_unseen = [i for i, f in enumerate(fields_of) if not f.seen]
        zones: ZoneAssignment | None = None
        # (each TrackedObstacle built once: the unseen ones below, with their zone and criticality)
        tracked: list[Any] = [f.tracked() if f.seen else None for f in fields_of]
        if idx_unseen:
            # the lanes are the only ML output used for zoning (the admissible M2S input)
            lanes: LaneEstimate | None = proposal.lanes if cfg.use_lanes else None
            unseen_fields = [fields_of[i] for i in idx_unseen]
            zones = self._classify([f[0] for f in unseen_fields], lanes,
                                   coords[0] if coords and len(idx_unseen) == len(fields_of) else None)
            bands = self._criticality(ego, unseen_fields, zs)
            for i, f, z, (crit, band) in zip(idx_unseen, unseen_fields, zones.zones, bands):
                tracked[i] = f.tracked(int(z), crit, band)
            if cfg.use_lanes:
                tracked, zones = self._promote_entered(tracked, zones, idx_unseen, proposal, ego)
        tracked_t = tuple(tracked)
        # (the unseen obstacles are those of idx_unseen, in order; only an unseen one is critical)
        unseen = tuple([tracked_t[i] for i in idx_unseen])
        critical = tuple([o for o in unseen if o.critical])
        required = strongest([ZONE_RESPONSE[o.zone] for o in critical]) if critical else "none"
        state = LayerState(tick.t_s, ego, unseen, critical, required, self.speed_cap_mps)
        return Assessment(tracked_t, unseen, critical, zones, required, state, tuple(notes))

    def _criticality(self, ego: EgoState, obstacles: list[ObstacleFields],
                     zs: float | None = None) -> list[tuple[bool, bool]]:
        """(critical, in band) of each obstacle: ahead of the front bumper and within the braking
        zone D_b(v) (and + the S2M look-ahead band); obstacles not ahead are neither. ``zs``: the
        tick's :meth:`_zone_speed` of the ego's speed when the caller has it."""
        cfg = self.config
        v = float(ego.speed_mps)
        lookahead = cfg.s2m_lookahead_s * v if cfg.use_s2m else 0.0
        ahead = [o.distance_m for o in obstacles if o.ahead]
        if not ahead:
            return [(False, False)] * len(obstacles)
        if zs is None:
            zs = self._zone_speed(v)
        it = iter(self._bands(ahead, zs, float(ego.front_overhang_m), lookahead))
        return [next(it) if o.ahead else (False, False) for o in obstacles]

    def _bands(self, distances_m: list[float], zs: float, oh: float, lookahead_m: float) -> list[tuple[bool, bool]]:
        """``critical_bands(distances_m, zs, …, oh, lookahead_m, …)`` of the config (the one
        criticality test: (within D_b(zs), within D_b(zs) + look-ahead) per distance, m): by
        ``bands_of`` on the tick's memoised D_b where every number is a plain valid float (the same
        booleans), else ``critical_bands`` itself (its errors: the layer's fail-safe brake says
        which number). Also the latch's zone test (layer.py)."""
        cfg = self.config
        g = self._downhill_mps2()
        s, off = cfg.adjust_scale, cfg.adjust_offset_m
        db = self._plain_db(zs, g)
        if db is not None and _plain_nonnegative(distances_m, oh, lookahead_m, off) and type(s) is float \
                and 0.0 < s < math.inf:
            return bands_of(distances_m, db, lookahead_m, s, off, oh)  # (critical_bands' checks all pass)
        return critical_bands(distances_m, zs, cfg.a_brake_mps2, self.latency_s, oh, lookahead_m, s, off,
                              cfg.brake_ramp_s, downhill_mps2=g)

    def _plain_db(self, zs: float, g: float) -> float | None:
        """plain_db(zs, a_brake, τ, ramp, g) of the config (m), the last answer again while the
        zone speed and τ are the same (a capped zone speed repeats tick after tick; the rest is the
        frozen config's, g derived from it)."""
        cfg, tau = self.config, self.latency_s
        memo = getattr(self, "_db_memo", None)
        if memo is not None and memo[0] is cfg and memo[1] == (zs, tau, g):
            return memo[2]
        db = plain_db(zs, cfg.a_brake_mps2, tau, cfg.brake_ramp_s, g)
        self._db_memo = (cfg, (zs, tau, g), db)
        return db

    def _classify(self, footprints: list[Polygon], lanes: LaneEstimate | None,
                  coordinates: tuple[np.ndarray, np.ndarray] | None = None) -> ZoneAssignment:
        """The zone policy's answer; any failure of the policy (or a wrong answer length) falls
        back to Perception Simplex zones (everything zone 1) — the safe default. ``coordinates``
        (the footprints' own, from tracking) go to :class:`LaneZones` only."""
        try:
            if coordinates is not None and type(self.zone_policy) is LaneZones:
                zones = self.zone_policy.classify(footprints, lanes, coordinates)
            else:
                zones = self.zone_policy.classify(footprints, lanes)
            if len(zones.zones) != len(footprints) or any(z not in ZONE_RESPONSE for z in zones.zones):
                raise ValueError(f"returned zones {zones.zones!r} for {len(footprints)} obstacles")
            return zones
        except Exception as exc:  # a zone policy must never disable the layer: PS behaviour
            return ZoneAssignment(
                (1,) * len(footprints), False, f"zone policy failed ({type(exc).__name__}: {exc}): PS fallback (zone 1)"
            )

    def _track(self, ego: EgoState, detections: list[Any]) -> list[TrackedObstacle]:
        """The stored frame's obstacles in the current ego frame, with coverage and 'ahead'."""
        cfg = self.config
        return [f.tracked() for f in track_fields(self._frame, ego, detections, cfg.coverage_limit,
                                                  self._coverage_tolerance(ego))]

    def _coverage_tolerance(self, ego: EgoState, zs: float | None = None) -> float | None:
        """The depth tolerance of coverage this tick, m (docs/safety.md "Coverage"): with the
        ``"budget"`` rule the distance error the braking decision absorbs at the ego's speed
        (coverage.budget_depth_tolerance_m, the braking zone's own τ, brake ramp and adjust), else
        the configured number (None = bearing only). ``zs``: the tick's :meth:`_zone_speed` of the
        ego's speed when the caller has it."""
        cfg = self.config
        tol = cfg.coverage_depth_tolerance_m
        if tol != COVERAGE_BUDGET:
            return tol
        if zs is None:
            zs = self._zone_speed(float(ego.speed_mps))
        oh, tau = float(ego.front_overhang_m), self.latency_s
        # (the last answer again while its inputs are the same: a capped zone speed repeats tick after tick)
        memo = getattr(self, "_tolerance_memo", None)
        if memo is not None and memo[0] is cfg and memo[1] == (zs, oh, tau):
            return memo[2]
        out = budget_depth_tolerance_m(zs, cfg.a_brake_mps2, tau, oh, cfg.adjust_scale, cfg.adjust_offset_m,
                                       cfg.brake_ramp_s, downhill_mps2=self._downhill_mps2())
        self._tolerance_memo = (cfg, (zs, oh, tau), out)
        return out

    def _downhill_mps2(self) -> float:
        """The downhill pull g·sin(atan(grade_max)) of the config's road model (m/s², 0 on a flat
        road model), which the one D_b of every braking decision counts (braking.braking_distance).
        An invalid one (≥ a_brake) raises in the criticality test, which the layer turns into its
        fail-safe brake."""
        return self._brake_chain()[1]

    def _brake_chain(self) -> tuple[Any, float, float | None]:
        """(config, downhill pull g in m/s², speed rise of the zone speed in m/s or None for the
        current speed), derived once per (frozen) config: the rise is full throttle plus g over one
        control period and g over the actuator dead time."""
        cfg = self.config
        cached = getattr(self, "_downhill_cache", None)
        if cached is None or cached[0] is not cfg:
            if cfg.decisions_use_graded_braking:
                g = float(cfg.road_model.downhill_decel_loss_mps2())
                rise = (float(cfg.max_accel_mps2) + g) * float(cfg.control_period_s) + g * float(cfg.actuator_dead_time_s)
                cached = (cfg, g, rise)
            else:  # the flat-zone-braking mutant: nominal a_brake at the current speed
                cached = (cfg, 0.0, None)
            self._downhill_cache = cached
        return cached

    def _zone_speed(self, v_mps: float) -> float:
        """The speed D_b is evaluated at (braking.zone_speed_mps), m/s: ``v_mps`` raised by the
        config's speed rise (:meth:`_brake_chain`), at most to the speed cap in force. (The part of
        τ before this tick — frame age and detection deadline — is past: the obstacle's distance is
        already the current one.)"""
        rise = self._brake_chain()[2]
        if rise is None:
            return float(v_mps)
        return zone_speed_mps(float(v_mps), float(self.speed_cap_mps), rise)

    def _check_covered(self, fields_of: list[ObstacleFields], proposal: Proposal, ego: EgoState,
                       notes: list[str]) -> list[ObstacleFields]:
        """Sound coverage, second half (issue 18.7): with the ``"budget"`` rule a covered obstacle
        ahead is trusted to the ML layer only if the ML plan is verified against the LiDAR
        obstacle itself — its swept path over the stopping horizon keeps clear of the obstacle's
        keep-out (Ver with no look-ahead, :meth:`_plan_clear`). Otherwise the obstacle is unseen:
        it gets a zone, criticality and the response like a missed one (a note says so)."""
        if self.config.coverage_depth_tolerance_m != COVERAGE_BUDGET:
            return fields_of
        covered = [i for i, f in enumerate(fields_of) if f.seen and f.ahead]
        if not covered:
            return fields_of
        out = list(fields_of)
        for i, clear in zip(covered, self._plan_clear_each(proposal, ego, [fields_of[i] for i in covered])):
            if not clear:
                out[i] = fields_of[i]._replace(seen=False)
        n = sum(1 for i in covered if not out[i].seen)
        if n:
            notes.append(f"{n} covered obstacle(s) in the ML plan's path within the stopping horizon: treated as unseen")
        return out

    def _promote_entered(
        self,
        tracked: list[TrackedObstacle],
        zones: ZoneAssignment,
        idx_unseen: list[int],
        proposal: Proposal,
        ego: EgoState,
    ) -> tuple[list[TrackedObstacle], ZoneAssignment]:
        """M2S zones assume the ego stays in its lane. When the action being checked (the ML
        plan) sweeps a critical zone-2/3 obstacle within the stopping horizon, that obstacle is in
        the ego's path: it becomes zone 1 (brake). The plan is the action under verification, not
        an M2S input, so this reads no further ML output (docs/safety.md "Zones")."""
        promoted = []
        candidates = [i for i in idx_unseen if tracked[i].critical and tracked[i].zone in (2, 3)]
        for i, clear in zip(candidates, self._plan_clear_each(proposal, ego, [tracked[i] for i in candidates])):
            if not clear:
                tracked[i] = replace(tracked[i], zone=1)
                promoted.append(i)
        if not promoted:
            return tracked, zones
        new_zones = tuple(tracked[i].zone for i in idx_unseen)
        note = f"{len(promoted)} zone-2/3 obstacle(s) in the ML plan's path -> zone 1"
        return tracked, replace(zones, zones=new_zones, reason=f"{zones.reason}; {note}" if zones.reason else note)
