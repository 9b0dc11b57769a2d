"""The ``boundary:`` section of a campaign spec (:class:`Boundary`, :class:`ObstacleClass`;
docs/experiments.md "Boundary falsification"): what a boundary draw places relative to its own
envelope. Moved out of experiments/boundary.py (which re-exports both names); the draws
themselves are resolved there (``boundary_pairs``, ``world_pairs``).
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator


class ObstacleClass(BaseModel):
    """An obstacle class of the boundary world: ``width_m`` / ``height_m`` None = the guarantee's
    (its ``width_m`` term; h_min — at its cell edge with ``h_min_at_cell_edge`` — plus the drawn
    margin); ``length_m`` None = the scenario's. Revealed at d_det of its own height and width.

    ``layer_model``: the deployment states this class as the layer's obstacle model for the draw
    (``safety.obstacle_width_m`` = ``width_m``, ``safety.h_min_m`` = ``height_m``), so the draw's
    envelope — v_max_safe, d_det, the in-envelope label — is this class's own; the obstacle is then
    placed at that model's edge like the guarantee's own obstacle (as wide as it, h_min at its cell
    edge with ``h_min_at_cell_edge``, plus the drawn margin), not at ``height_m``. Without it a
    class narrower than the layer's model is a draw outside the envelope (docs/experiments.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    width_m: float | None = Field(None, gt=0.0, le=5.0)
    height_m: float | None = Field(None, gt=0.0, le=5.0)
    length_m: float | None = Field(None, gt=0.0, le=20.0)
    layer_model: bool = False

    @model_validator(mode="after")
    def _model(self) -> "ObstacleClass":
        if self.layer_model and (self.width_m is None or self.height_m is None):
            raise ValueError(f"obstacle class {self.name!r}: layer_model needs width_m and height_m (the model stated)")
        return self

    def layer_pairs(self) -> list[tuple[str, str]]:
        """The safety-layer overrides that state this class as the obstacle model (empty unless
        ``layer_model``)."""
        if not self.layer_model:
            return []
        return [("safety.obstacle_width_m", repr(self.width_m)), ("safety.h_min_m", repr(self.height_m))]


class Boundary(BaseModel):
    """Draw values relative to the draw's own envelope (omit a field = not drawn).

    Attributes:
        ego_speed_ratio: [min, max] of v / v_max_safe (v_max_safe of this draw, computed by the
            safety layer's analysis for its sensor, rate and h_min); sets the cruise and initial
            speed, rounded *down* so that a ratio <= 1 never exceeds v_max_safe.
        obstacle_height_margin_m: [min, max] of h − h_min, m (h_min = the guarantee's height).
        obstacle_min_width: the obstacle as wide as the guarantee assumes (its ``width_m`` term).
        lidar_phase_ratio: [min, max] of the frame clock's phase as a share of the frame period.
        lateral_overlap_m: [min, max] of the lateral overlap of the obstacle's footprint with the
            ego's (m, > 0 = on the ego's path); the side (left/right) is drawn too.
        h_min_at_cell_edge: the layer's h_min lowered to the smallest height with the same
            guaranteed detection distance d_det (so the same v_max_safe): the height bound at its
            edge (d_det(h) is a step function of h: one step per beam ring).
        reveal_at_detection_distance: worst-case first detection: the obstacle is hidden from
            the LiDAR until the sensor is within d_det of its own height (``reveal_distance_m``).
        reveal_frame_lag_ratio: [min, max] of the time from the reveal to the first frame after
            it, as a share of the frame period (the worst frame phase is near 1); the obstacle's
            start distance is shifted (by less than one period of travel) to place it.
        noise_patterns: bounded worst-case noise, one sign pattern per draw (field comment).
        decoy_gap_m: intervals of the ML decoy's gap behind the missed obstacle, m.
        obstacle_classes: the obstacle classes drawn (:class:`ObstacleClass`).
        frame_delivery_at_budget: frame delivery delay = detection deadline + control period.
        road_grade: [min, max] of the road's grade (``road.grade``, Δz/Δx, − = downhill): gravity
            on the ego (sim/vehicle.py).
        lidar_pitch_deg: [min, max] of the simulated LiDAR's pitch relative to the road ahead
            (``lidar.pitch_deg``, °, + = nose down; sim/lidar_pitch.py).

    The last two are drawn last (after the decoy / delivery draws, so a spec without them draws
    what it drew before), rounded towards 0; a draw beyond the layer's road model
    (``SafetyConfig.road_model``: |grade| ≤ ``grade_max``, |pitch| ≤ atan(``relative_grade_max``) +
    ``pitch_tolerance``) is labelled out of the envelope (``ScenarioConfig.road_envelope_violation``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    ego_speed_ratio: tuple[float, float] | None = None
    obstacle_height_margin_m: tuple[float, float] | None = None
    obstacle_min_width: bool = False
    lidar_phase_ratio: tuple[float, float] | None = None
    lateral_overlap_m: tuple[float, float] | None = None
    h_min_at_cell_edge: bool = False
    reveal_at_detection_distance: bool = False
    reveal_frame_lag_ratio: tuple[float, float] | None = None
    #: bounded worst-case LiDAR noise: one of these sign patterns per draw (lidar/noise_patterns.py
    #: PATTERNS; ["all"] = every pattern) at the sensor's stated bounds, and the layer's
    #: ``adjust_offset_m`` raised by the distance error they can cause (so adjust absorbs it)
    noise_patterns: tuple[str, ...] | None = None
    #: ML decoy gaps (``fault.decoy_gap_m``, m): an interval [lo, hi] drawn uniformly among these,
    #: then the gap uniformly in it (e.g. [[0, 3], [15, 15]]); lo 0 is drawn as 1 mm (> 0)
    decoy_gap_m: tuple[tuple[float, float], ...] | None = None
    #: obstacle classes drawn uniformly (:class:`ObstacleClass`); None = the guarantee's own obstacle
    obstacle_classes: tuple["ObstacleClass", ...] | None = None
    #: frames delivered exactly at the budget: ``sim.frame_delivery_delay_s`` = detection deadline
    #: + control period of the draw's τ (the layer's own terms)
    frame_delivery_at_budget: bool = False
    #: the road's grade, drawn uniformly in [min, max] (Δz/Δx; |grade| < 1)
    road_grade: tuple[float, float] | None = None
    #: the simulated LiDAR's pitch relative to the road ahead, drawn uniformly in [min, max] (°)
    lidar_pitch_deg: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _check(self) -> "Boundary":
        bounds = {"ego_speed_ratio": (0.0, 2.0), "obstacle_height_margin_m": (-1.0, 1.0),
                  "lidar_phase_ratio": (0.0, 1.0), "lateral_overlap_m": (0.0, 3.0),
                  "reveal_frame_lag_ratio": (0.0, 1.0), "road_grade": (-0.5, 0.5), "lidar_pitch_deg": (-10.0, 10.0)}
        for name, (lo_ok, hi_ok) in bounds.items():
            value = getattr(self, name)
            if value is None:
                continue
            lo, hi = value
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ValueError(f"boundary.{name} needs finite min <= max, got [{lo}, {hi}]")
            if name in ("road_grade", "lidar_pitch_deg"):
                if lo < lo_ok or hi > hi_ok:
                    raise ValueError(f"boundary.{name} must lie in [{lo_ok:g}, {hi_ok:g}], got [{lo}, {hi}]")
                continue
            if lo < lo_ok or hi > hi_ok or (name in ("ego_speed_ratio", "lateral_overlap_m") and lo <= 0.0):
                raise ValueError(f"boundary.{name} must lie in {'(' if lo_ok == 0.0 and name != 'lidar_phase_ratio' else '['}"
                                 f"{lo_ok:g}, {hi_ok:g}], got [{lo}, {hi}]")
        for name in ("lidar_phase_ratio", "reveal_frame_lag_ratio"):
            value = getattr(self, name)
            if value is not None and value[1] >= 1.0:
                raise ValueError(f"boundary.{name} must stay below 1 (one period), got {list(value)}")
        if self.reveal_frame_lag_ratio is not None:
            if not self.reveal_at_detection_distance:
                raise ValueError("boundary.reveal_frame_lag_ratio needs boundary.reveal_at_detection_distance: true")
            if self.lidar_phase_ratio is not None:
                raise ValueError("give boundary.lidar_phase_ratio or boundary.reveal_frame_lag_ratio, not both")
            if self.ego_speed_ratio is None:
                raise ValueError("boundary.reveal_frame_lag_ratio needs boundary.ego_speed_ratio (the approach speed)")
        if self.noise_patterns is not None:
            from synsimplex.lidar.noise_patterns import PATTERNS

            bad = [p for p in self.noise_patterns if p not in PATTERNS and p != "all"]
            if bad or not self.noise_patterns:
                raise ValueError(f"boundary.noise_patterns: unknown pattern(s) {bad} (use 'all' or some of "
                                 f"{', '.join(PATTERNS)})")
        for lo, hi in self.decoy_gap_m or ():
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi <= 200.0):
                raise ValueError(f"boundary.decoy_gap_m intervals need 0 <= min <= max <= 200 m, got [{lo}, {hi}]")
        if self.decoy_gap_m is not None and not self.decoy_gap_m:
            raise ValueError("boundary.decoy_gap_m needs at least one interval")
        if self.obstacle_classes is not None and not self.obstacle_classes:
            raise ValueError("boundary.obstacle_classes needs at least one class")
        return self

    def patterns(self) -> tuple[str, ...]:
        """The noise patterns drawn from (``all`` expanded)."""
        from synsimplex.lidar.noise_patterns import PATTERNS

        return PATTERNS if "all" in (self.noise_patterns or ()) else tuple(self.noise_patterns or ())

    @property
    def active(self) -> bool:
        return any(getattr(self, n) not in (None, False) for n in type(self).model_fields)


__all__ = ["Boundary", "ObstacleClass"]
