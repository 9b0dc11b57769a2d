"""Reference planner: IDM speed keeping + MOBIL-like lane changes, aware of S2M guardrails.

docs/design.md "Mission layer"; paper §Method (Algorithm 1: the planner is the ML layer's ``recompute``).
Everything is in the **ego frame** (x forward, y left, origin on the ground under the LiDAR, m).

* **Lanes** come from a :class:`LaneEstimate`: each boundary polyline is fitted with a straight
  line ``y = a + b x`` (the road is straight); lane ``i`` lies between boundaries ``i`` and
  ``i + 1`` and its centre line is their mean.
* **Speed** (IDM, Treiber et al. 2000): ``a = a_max [1 - (v / v0)^delta - (s* / s)^2]`` with
  ``s* = s0 + v T + v dv / (2 sqrt(a_max b))``, leader = the nearest object (detection or S2M
  keep-out polygon) ahead whose footprint enters the ego-width corridor of the lane; parked
  obstacles have speed 0. ``v0 = min(cruise, speed cap)``.
* **Lane change** (MOBIL-like, Kesting et al. 2007, static traffic): move to an adjacent lane when
  its IDM acceleration beats the current lane's by ``lane_change_gain_mps2``, the target lane's
  IDM acceleration stays above ``-lane_change_safe_decel_mps2`` (safety criterion), no object sits
  in the target corridor beside or just behind the ego, and the ego's swept footprint along the
  lane-change path is clear of every object (+ ``clearance_m``).
* **Path**: cubic Hermite blend from the ego's pose (offset and heading relative to the target
  lane) to the target lane's centre line over ``max(min_lane_change_length_m, v T_lc sqrt(offset / w))``, then
  along the centre line; sampled every ``path_step_m`` up to ``max(min_path_length_m, v * horizon_s)``.
* **Guardrails** (:class:`Guardrails`): the keep-out polygons are treated as obstacles and the
  speed cap bounds ``v0`` and the plan's target speed. :meth:`Planner.replan` returns ``None`` when
  neither a clear lane (trying evasive lane-change durations too) nor a stop short of the keep-out
  within ``max_stop_decel_mps2`` exists — the safety layer then applies the emergency brake.

The planner is stateful only through its target lane (a committed lane change continues until
the ego is in the target lane; a plan chosen under guardrails is committed the same way).
"""

from __future__ import annotations

import functools

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from synsimplex.jit import kernel
from synsimplex.mission.lane_geometry import (  # noqa: F401 - re-exported: the planner's geometry
    LaneLines,
    _first_overlap_kernel,
    _lane_lines_cached,
    along,
    convex_hull,
    first_overlap,
    lateral_offsets,
    obstacle_polygon,
)
from synsimplex.mission.types import EgoState, Guardrails, LaneEstimate, Plan
from synsimplex.validation import check_positive_fields


@dataclass(frozen=True)
class PlannerConfig:
    """Planner parameters (units in the names). See the module docstring for the laws."""

    cruise_speed_mps: float = 15.0
    idm_max_accel_mps2: float = 1.5
    idm_comfort_decel_mps2: float = 2.0
    idm_time_headway_s: float = 1.5
    idm_min_gap_m: float = 3.0
    idm_delta: float = 4.0
    max_decel_mps2: float = 6.0
    speed_horizon_s: float = 1.0
    lane_change_gain_mps2: float = 0.2
    lane_change_safe_decel_mps2: float = 3.0
    lane_change_time_s: float = 4.0
    evasive_lane_change_times_s: tuple[float, ...] = (3.0, 2.5, 2.0, 1.6)
    min_lane_change_length_m: float = 12.0
    max_lateral_accel_mps2: float = 4.0
    clearance_m: float = 0.3
    rear_gap_m: float = 2.0
    horizon_s: float = 4.0
    min_path_length_m: float = 40.0
    path_step_m: float = 2.0
    stop_gap_m: float = 2.0
    max_stop_decel_mps2: float = 5.0
    lane_keep_tolerance_m: float = 0.3

    def __post_init__(self) -> None:
        times = self.evasive_lane_change_times_s
        object.__setattr__(self, "evasive_lane_change_times_s", tuple(float(v) for v in tuple(times)))
        if any((not math.isfinite(v)) or v <= 0 for v in self.evasive_lane_change_times_s):
            raise ValueError(f"planner.evasive_lane_change_times_s must hold positive durations, got {times!r}")
        check_positive_fields(self, "planner", zero_ok=("clearance_m", "rear_gap_m", "stop_gap_m", "lane_change_gain_mps2"),
                              skip=("evasive_lane_change_times_s",))


# --------------------------------------------------------------------------------------------
# IDM
# --------------------------------------------------------------------------------------------
def idm_acceleration(cfg: PlannerConfig, v_mps: float, v0_mps: float, gap_m: float, leader_speed_mps: float = 0.0) -> float:
    """IDM acceleration (m/s²), clipped to ``[-max_decel_mps2, idm_max_accel_mps2]``; the free-road
    term is bounded below by ``-idm_comfort_decel_mps2``."""
    a_max, b = cfg.idm_max_accel_mps2, cfg.idm_comfort_decel_mps2
    v0 = max(v0_mps, 0.1)
    # above the desired speed (e.g. a lowered speed cap) slow down at most comfortably, not at the
    # IDM's (v / v0)^delta rate, which brakes at several g for v0 well below v
    free = max(1.0 - (max(v_mps, 0.0) / v0) ** cfg.idm_delta, -b / a_max)
    interaction = 0.0
    if math.isfinite(gap_m):
        if gap_m <= 0.0:
            return -cfg.max_decel_mps2
        dv = v_mps - leader_speed_mps
        s_star = cfg.idm_min_gap_m + max(0.0, v_mps * cfg.idm_time_headway_s + v_mps * dv / (2.0 * math.sqrt(a_max * b)))
        interaction = (s_star / gap_m) ** 2
    return float(min(max(a_max * (free - interaction), -cfg.max_decel_mps2), a_max))


# --------------------------------------------------------------------------------------------
# planner
# --------------------------------------------------------------------------------------------
class _PathSamples:
    """A sampled path (ego frame): (N, 2) points ``xy`` and ``headings`` (rad), both read-only, the
    straight-line distance ``length_m`` from the first to the last point (m) and, built on first
    use (only the chosen candidate becomes a plan), the points as a Plan ``polyline``."""

    __slots__ = ("xy", "headings", "length_m", "_polyline")

    def __init__(self, xy: np.ndarray, headings: np.ndarray, length_m: float) -> None:
        self.xy, self.headings, self.length_m = xy, headings, length_m
        self._polyline: tuple | None = None

    @property
    def polyline(self) -> tuple:
        if self._polyline is None:
            self._polyline = tuple(zip(self.xy[:, 0].tolist(), self.xy[:, 1].tolist()))
        return self._polyline


@functools.lru_cache(maxsize=1024)
def _hermite_path(length_m: float, step_m: float, c: float, m: float, l_lc: float, c_sign: float,
                  m_sign: float) -> _PathSamples:
    """Cubic Hermite blend from the ego pose onto the centre line ``y = c + m x`` over ``l_lc`` m,
    then along it, sampled every ``step_m`` m up to ``length_m`` (the signs are cache-key only).

    numpy keeps the sample positions; the blend — its plain arithmetic, the cube ``u**3`` and the
    heading's arctan, those two libm's (numpy's power and arctan loops differ in the last bits on
    AVX-512 CPUs: docs/simulator.md "Determinism across CPUs") — is one pass of
    :func:`_hermite_blend_kernel` (issue 19: it was ~25 small numpy operations)."""
    x = np.arange(0.0, length_m + 1e-9, step_m)
    # = clip(x / l_lc, 0, 1): x >= +0 and l_lc > 0, so only the upper bound can apply
    u = np.minimum(x / l_lc, 1.0)
    xy, headings = _hermite_blend_kernel(x, u, float(c), float(m), float(l_lc))
    xy.setflags(write=False)
    headings.setflags(write=False)
    length = float(np.hypot(*(xy[-1] - xy[0]))) if len(xy) > 1 else 0.0
    return _PathSamples(xy, headings, length)


@kernel
def _hermite_blend_kernel(x: np.ndarray, u: np.ndarray, c: float, m: float,
                          l_lc: float) -> tuple[np.ndarray, np.ndarray]:
    """The blend of :func:`_hermite_path` at the samples ``x`` (m; ``u`` = min(x / l_lc, 1)): the
    points (N, 2) and the headings arctan(m + de/dx) (rad; libm's ``atan``, and u³ libm's
    ``pow(u, 3.0)``). Every value is the very float the numpy expressions give, operation for
    operation in their order:
    h00 = 2u³ − 3u² + 1, h10 = u³ − 2u² + u, e = h00·(−c) + h10·l_lc·(−m) (the offset from the
    centre line), y = (c + m x) + e; de = ((6u² − 6u)·(−c)/l_lc + (3u² − 4u + 1)·(−m)) times
    1.0 inside the blend (x < l_lc), else times 0.0 (a signed zero, as numpy's bool product)."""
    n = x.shape[0]
    xy = np.empty((n, 2))
    headings = np.empty(n)
    nc = -c
    nm = -m
    for i in range(n):
        xi = x[i]
        ui = u[i]
        u2 = ui * ui  # numpy's u**2 is its square: one product
        v3 = math.pow(ui, 3.0)  # (libm's, as numpy's u**3 without AVX-512; not u·u·u: another rounding)
        h00 = 2.0 * v3 - 3.0 * u2 + 1.0
        h10 = v3 - 2.0 * u2 + ui
        e = h00 * nc + h10 * l_lc * nm
        inside = 1.0 if xi < l_lc else 0.0
        de = ((6.0 * u2 - 6.0 * ui) * nc / l_lc + (3.0 * u2 - 4.0 * ui + 1.0) * nm) * inside
        headings[i] = math.atan(m + de)
        xy[i, 0] = xi
        xy[i, 1] = (c + m * xi) + e
    return xy, headings


@dataclass
class _Candidate:
    lane: int
    accel: float
    path: np.ndarray
    headings: np.ndarray
    blocked_at: int  # first colliding pose index, -1 = clear
    lane_change_time_s: float
    samples: _PathSamples | None = None  # the cached path ``path`` comes from (None: cut, e.g. a stop)


@dataclass
class PlanResult:
    """A plan plus the acceleration the planner wants now (m/s²), for the controller."""

    plan: Plan
    accel_mps2: float
    reason: str = ""
    candidates: dict = field(default_factory=dict)


class Planner:
    """IDM + MOBIL-like planner in the ego frame (see the module docstring)."""

    def __init__(self, config: PlannerConfig = PlannerConfig()) -> None:
        self.config = config
        self.target_lane: int | None = None
        # (inputs, plan, accel, reason, target lane after) of the last plan without objects
        self._last_free_plan: tuple | None = None

    def reset(self) -> None:
        self.target_lane = None
        self._last_free_plan = None

    # --- public -------------------------------------------------------------------------
    def plan(self, ego: EgoState, objects: Sequence[np.ndarray], lanes: LaneEstimate,
             speed_cap_mps: float = math.inf) -> PlanResult:
        """Nominal plan from the ML layer's own detections (footprints, ego frame)."""
        lines = LaneLines.from_estimate(lanes)
        if len(objects):
            return self._plan(ego, objects, lines, speed_cap_mps)
        # Without objects the plan is a function of the config, the lane fit, the target lane and
        # the ego's speed and size (and the cap): a cruising ego on a clear road asks the same
        # question tick after tick. Exact-value key; the zero signs keep -0.0 and 0.0 apart.
        v, cap = ego.speed_mps, speed_cap_mps
        values = (self.target_lane, v, math.copysign(1.0, v), cap, math.copysign(1.0, cap), ego.length_m,
                  ego.width_m, ego.front_overhang_m)
        last = self._last_free_plan
        if last is not None and last[0] is self.config and last[1] is lines and last[2] == values:
            self.target_lane = last[6]
            return PlanResult(plan=last[3], accel_mps2=last[4], reason=last[5])
        result = self._plan(ego, objects, lines, speed_cap_mps)
        self._last_free_plan = (self.config, lines, values, result.plan, result.accel_mps2, result.reason,
                                self.target_lane)
        return result

    def _plan(self, ego: EgoState, objects: Sequence[np.ndarray], lines: LaneLines,
              speed_cap_mps: float) -> PlanResult:
        polys = [obstacle_polygon(p) for p in objects]
        target = self._current_target(lines)
        v0 = min(self.config.cruise_speed_mps, speed_cap_mps)
        keep = self._candidate(ego, lines, polys, target, v0, self.config.lane_change_time_s)
        chosen, reason = keep, "keep lane"
        in_lane = target == lines.ego_lane and abs(self._offset(lines, target)) < self.config.lane_keep_tolerance_m
        if in_lane:
            best = None
            for lane in (target - 1, target + 1):
                if not 0 <= lane < lines.n_lanes:
                    continue
                if not self._accel_gain_ok(self._lane_accel(ego, lines, polys, lane, v0), keep):
                    continue  # _lane_change_ok would fail on the acceleration alone: no path needed
                cand = self._candidate(ego, lines, polys, lane, v0, self.config.lane_change_time_s)
                if self._lane_change_ok(ego, lines, polys, cand, keep) and (best is None or cand.accel > best.accel):
                    best = cand
            if best is not None:
                chosen, reason = best, f"lane change to {best.lane}"
                self.target_lane = best.lane
        return self._result(ego, chosen, v0, reason)

    def replan(self, ego: EgoState, objects: Sequence[np.ndarray], lanes: LaneEstimate,
               guardrails: Guardrails) -> PlanResult | None:
        """Plan under S2M guardrails: keep-out polygons as obstacles, speed capped; None if no safe plan."""
        cfg = self.config
        lines = LaneLines.from_estimate(lanes)
        # (the arrays of the polylines: the safety layer's come as arrays, without the tuples, issue 19)
        keep_out = [obstacle_polygon(p) for p in guardrails.keep_out_arrays if len(p)]
        polys = [obstacle_polygon(p) for p in objects] + keep_out
        target = self._current_target(lines)
        cap = guardrails.speed_cap_mps if math.isfinite(guardrails.speed_cap_mps) else math.inf
        v0 = min(cfg.cruise_speed_mps, cap)
        options: list[_Candidate] = []
        v = max(ego.speed_mps, 0.0)
        for lane in (target, target - 1, target + 1):
            if not 0 <= lane < lines.n_lanes:
                continue
            if self._lane_accel(ego, lines, polys, lane, v0) < -cfg.lane_change_safe_decel_mps2:
                continue  # every duration's candidate has this acceleration: none is an option
            lengths_tried: set[float] = set()
            for t_lc in (cfg.lane_change_time_s, *cfg.evasive_lane_change_times_s):
                length = round(self._blend_length(v, abs(self._offset(lines, lane)), lines.width(lane), t_lc), 6)
                if length in lengths_tried:
                    continue  # the same path as a duration already tried (e.g. already on the centre line)
                lengths_tried.add(length)
                cand = self._candidate(ego, lines, polys, lane, v0, t_lc)
                if cand.blocked_at >= 0 or cand.accel < -cfg.lane_change_safe_decel_mps2:
                    continue
                if lane != target and not self._target_corridor_free(ego, lines, polys, lane):
                    continue
                if not self._lateral_ok(ego, lines, lane, t_lc):
                    continue
                options.append(cand)
                break  # the smoothest clear duration for this lane
        if options:
            best = max(options, key=lambda c: (c.accel, c.lane == target))
            self.target_lane = best.lane
            return self._result(ego, best, v0, f"replanned: lane {best.lane} under guardrails")
        return self._stop_plan(ego, lines, polys, target, v0)

    # --- pieces -------------------------------------------------------------------------
    def _current_target(self, lines: LaneLines) -> int:
        if self.target_lane is None or not 0 <= self.target_lane < lines.n_lanes:
            self.target_lane = lines.ego_lane
        return self.target_lane

    def _offset(self, lines: LaneLines, lane: int) -> float:
        """Lateral offset of the ego (origin) from ``lane`` 's centre line, m (+ = ego left of centre)."""
        c, m = lines.center(lane)
        return -c / math.sqrt(1.0 + m * m)

    def _path(self, ego: EgoState, lines: LaneLines, lane: int, t_lc: float) -> _PathSamples:
        """The sampled Hermite-blend path to ``lane`` (module docstring "Path"), shared read-only
        arrays: a cruising ego asks for the same path tick after tick."""
        cfg = self.config
        v = max(ego.speed_mps, 0.0)
        c, m = lines.center(lane)
        length = max(cfg.min_path_length_m, v * cfg.horizon_s)
        l_lc = self._blend_length(v, abs(self._offset(lines, lane)), lines.width(lane), t_lc)
        c, m = float(c), float(m)
        # the signs keep -0.0 and 0.0 apart (equal keys, but they can give zeros of another sign)
        return _hermite_path(float(length), cfg.path_step_m, c, m, float(l_lc), math.copysign(1.0, c),
                             math.copysign(1.0, m))

    def _leader_gap(self, ego: EgoState, lines: LaneLines, polys: Sequence[np.ndarray], lane: int) -> float:
        """Gap (m) from the front bumper to the nearest object ahead in ``lane`` 's ego-width corridor."""
        c, m = lines.center(lane)
        half = 0.5 * ego.width_m + self.config.clearance_m
        gap = math.inf
        rear = ego.length_m - ego.front_overhang_m
        for p in polys:
            lat = lateral_offsets(p, c, m)
            if lat.max() < -half or lat.min() > half:
                continue
            s = along(p, m)
            if s.max() < -rear:
                continue  # behind the ego
            gap = min(gap, float(s.min()) - ego.front_overhang_m)
        return gap

    def _target_corridor_free(self, ego: EgoState, lines: LaneLines, polys: Sequence[np.ndarray], lane: int) -> bool:
        """No object in the target corridor beside the ego or within ``rear_gap_m`` behind it."""
        c, m = lines.center(lane)
        half = 0.5 * ego.width_m + self.config.clearance_m
        lo = -(ego.length_m - ego.front_overhang_m) - self.config.rear_gap_m
        hi = ego.front_overhang_m
        for p in polys:
            lat = lateral_offsets(p, c, m)
            if lat.max() < -half or lat.min() > half:
                continue
            s = along(p, m)
            if s.max() >= lo and s.min() <= hi:
                return False
        return True

    def _lateral_ok(self, ego: EgoState, lines: LaneLines, lane: int, t_lc: float) -> bool:
        """Peak lateral acceleration of the Hermite blend within ``max_lateral_accel_mps2``."""
        v = max(ego.speed_mps, 0.0)
        offset = abs(self._offset(lines, lane))
        l_lc = self._blend_length(v, offset, lines.width(lane), t_lc)
        return v * v * 6.0 * offset / (l_lc * l_lc) <= self.config.max_lateral_accel_mps2 + 1e-9

    def _blend_length(self, v: float, offset_m: float, lane_width_m: float, t_lc: float) -> float:
        """Length of the Hermite blend, m: ``v T_lc sqrt(offset / lane width)`` (>= the minimum).

        Scaling with the square root of the remaining offset keeps the peak lateral acceleration
        ``6 offset v^2 / L^2 = 6 w / T_lc^2`` constant while the plan is regenerated every tick, so a
        lane change finishes in about ``T_lc`` instead of converging exponentially.
        """
        frac = min(max(offset_m / max(lane_width_m, 1e-6), 0.0), 1.0)
        return max(self.config.min_lane_change_length_m, v * t_lc * math.sqrt(frac))

    def _candidate(self, ego: EgoState, lines: LaneLines, polys: Sequence[np.ndarray], lane: int, v0: float,
                   t_lc: float) -> _Candidate:
        samples = self._path(ego, lines, lane, t_lc)
        path, headings = samples.xy, samples.headings
        blocked = -1
        rear = ego.length_m - ego.front_overhang_m
        cl = self.config.clearance_m
        for p in polys:
            k = first_overlap(path, headings, p, front_m=ego.front_overhang_m + cl, rear_m=rear + cl,
                              half_width_m=0.5 * ego.width_m + cl)
            if k >= 0 and (blocked < 0 or k < blocked):
                blocked = k
        accel = self._lane_accel(ego, lines, polys, lane, v0)
        return _Candidate(lane, accel, path, headings, blocked, t_lc, samples)

    def _lane_accel(self, ego: EgoState, lines: LaneLines, polys: Sequence[np.ndarray], lane: int, v0: float) -> float:
        """IDM acceleration (m/s²) behind ``lane`` 's leader: a candidate's ``accel``, which needs no path."""
        return idm_acceleration(self.config, ego.speed_mps, v0, self._leader_gap(ego, lines, polys, lane))

    def _accel_gain_ok(self, accel: float, keep: _Candidate) -> bool:
        """The acceleration tests of :meth:`_lane_change_ok` (incentive and safety criterion)."""
        cfg = self.config
        return accel - keep.accel > cfg.lane_change_gain_mps2 and accel >= -cfg.lane_change_safe_decel_mps2

    def _lane_change_ok(self, ego: EgoState, lines: LaneLines, polys, cand: _Candidate, keep: _Candidate) -> bool:
        cfg = self.config
        return (
            cand.accel - keep.accel > cfg.lane_change_gain_mps2
            and cand.accel >= -cfg.lane_change_safe_decel_mps2
            and cand.blocked_at < 0
            and self._target_corridor_free(ego, lines, polys, cand.lane)
            and self._lateral_ok(ego, lines, cand.lane, cand.lane_change_time_s)
        )

    def _stop_plan(self, ego: EgoState, lines: LaneLines, polys, lane: int, v0: float) -> PlanResult | None:
        """Stay in lane and stop ``stop_gap_m`` short of the first blocking object, if gently enough."""
        cfg = self.config
        cand = self._candidate(ego, lines, polys, lane, v0, cfg.lane_change_time_s)
        if cand.blocked_at < 0:
            return None  # not blocked yet infeasible (e.g. the IDM would brake too hard): no safe plan
        # the first colliding pose's reference point is where the ego would touch the object
        stop_k = cand.blocked_at
        s_touch = float(np.hypot(*cand.path[stop_k])) if stop_k > 0 else 0.0
        s_stop = s_touch - cfg.path_step_m - cfg.stop_gap_m
        v = max(ego.speed_mps, 0.0)
        if s_stop <= 0.0:
            return None
        a_req = v * v / (2.0 * s_stop)
        if a_req > cfg.max_stop_decel_mps2:
            return None
        keep_n = max(1, int(math.floor(s_stop / cfg.path_step_m)) + 1)
        path, headings = cand.path[:keep_n], cand.headings[:keep_n]
        stop = _Candidate(lane, -a_req, path, headings, -1, cand.lane_change_time_s)
        self.target_lane = lane
        return self._result(ego, stop, v, f"replanned: stop {s_stop:.1f} m ahead in lane {lane}")

    def _result(self, ego: EgoState, cand: _Candidate, v0: float, reason: str) -> PlanResult:
        cfg = self.config
        v = max(ego.speed_mps, 0.0)
        target_speed = float(min(max(v + cand.accel * cfg.speed_horizon_s, 0.0), max(v0, 0.0)))
        if cand.samples is not None:
            polyline, length = cand.samples.polyline, cand.samples.length_m
        else:
            polyline = tuple(map(tuple, np.asarray(cand.path, dtype=np.float64).tolist()))
            length = float(np.hypot(*(cand.path[-1] - cand.path[0]))) if len(cand.path) > 1 else 0.0
        horizon = length / max(v, 1.0)
        plan = Plan(target_speed_mps=target_speed, target_lane=int(cand.lane), path=polyline, horizon_s=float(horizon))
        return PlanResult(plan=plan, accel_mps2=float(cand.accel), reason=reason)
