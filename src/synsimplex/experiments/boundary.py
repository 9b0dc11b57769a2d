"""Boundary falsification: campaign draws relative to each draw's own envelope, and mutants
(issue 10.6; docs/experiments.md "Boundary falsification").

A campaign spec's ``boundary:`` section (:class:`Boundary`) places every draw at the edge of the
guarantee envelope *of that draw*: the ego speed as a ratio of the draw's computed v_max_safe,
the obstacle height as a margin above the guarantee's height h_min, the narrowest obstacle the
guarantee covers, the LiDAR frame clock at a random phase and the obstacle's lateral overlap with
the ego's path at the corridor's border. The values are resolved by :func:`boundary_pairs` after
the spec's plain ranges and choices, from the same generator, so every mutant sees the same draws.
Issue 18 makes the world as hard as the proof allows: bounded worst-case LiDAR noise with a sign
pattern per draw (its distance error taken off in ``adjust``: :func:`noise_adjust_pairs`), ML
decoys 0–3 m behind the missed obstacle, obstacle classes (a car face, a pedestrian-sized target)
and, for the exact-budget run, frames delivered exactly at the budget (:func:`world_pairs`); a
graded world draws the road grade and the LiDAR's pitch (:func:`road_pairs`).

A mutant (:data:`MUTANTS`, ``synsimplex campaign … --mutate NAME``) runs the same draws with one
safeguard of the safety layer removed or one envelope bound exceeded; each must produce
collisions, which shows that the campaign can see the failures the envelope excludes.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Callable

from synsimplex.experiments.boundary_report import tightness  # noqa: F401  (re-exported: its home before the split)
from synsimplex.experiments.boundary_spec import Boundary, ObstacleClass  # noqa: F401  (re-exported, as tightness)


@dataclass(frozen=True)
class DrawContext:
    """What a draw's envelope is: its computed v_max_safe and the guarantee's terms."""

    v_max_safe_mps: float
    h_min_m: float
    width_m: float
    rate_hz: float
    ego_width_m: float
    #: the braking budget of v_max_safe: a (m/s²) and the distance margin adjust (scale, offset m);
    #: τ, ramp and overhang below
    a_brake_mps2: float
    adjust: tuple[float, float]
    #: the guarantee's analysis: the LiDAR spec, the detector's configuration and the obstacle model
    #: (gap before the face, m; width, m) of d_det, as the SafeSpeed terms state them
    spec: Any = None
    detector: Any = None
    detect_gap_m: float = 0.0
    detect_width_m: float | None = 1.8
    d_det_m: float = math.nan
    #: τ (s), brake ramp (s)
    tau_s: float = 0.0
    ramp_s: float = 0.0
    front_overhang_m: float = 0.0
    #: the approach: control tick (s), obstacle start distance (m, bumper to rear face), its lateral offset (m)
    dt_s: float = 0.05
    obstacle_distance_m: float = math.nan
    obstacle_lateral_offset_m: float = 0.0
    #: what τ budgets from capture to the decision: detection deadline + control period, s
    delivery_budget_s: float = 0.0
    #: the road model (lidar/road_model.py) the layer's d_det is stated for: every d_det here uses it
    road: Any = None


@dataclass(frozen=True)
class Mutant:
    """One safeguard removed or one envelope bound exceeded.

    Attributes:
        name, description: registry key and the one line ``--help`` shows.
        safety: ``(context, safety field names) -> {scenario --set key: value}`` for the layer.
        speed_ratio_scale: multiplies the drawn ``ego_speed_ratio``.
        height_margin_m: replaces the drawn ``obstacle_height_margin_m`` (None: keep it).
        speed_from_layer: the drawn ``ego_speed_ratio`` applies to the *mutated* layer's own
            v_max_safe (what a harness that asks the layer under test for its envelope drives at),
            so a mutant that gets v_max_safe wrong is run at the edge of its wrong claim.
    """

    name: str
    description: str
    safety: Callable[[DrawContext, frozenset], dict[str, str]] = field(default=lambda ctx, known: {})
    speed_ratio_scale: float = 1.0
    height_margin_m: float | None = None
    speed_from_layer: bool = False


def _no_frame_latency(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    if "latency_includes_frame_age" in known:
        return {"safety.latency_includes_frame_age": "false"}
    # a layer without the switch: τ without the frame period (a 1 µs "period"), deadline unchanged
    return {"safety.lidar_period_s": "1e-06", "safety.frame_deadline_s": repr(2.0 / ctx.rate_hz + 0.05)}


def _flat_zone_braking(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    # the braking decisions with the nominal a_brake at the current speed (the layer before the one
    # downhill D_b); the cap stays graded, so the ego runs as fast as under the intact layer
    return {"safety.decisions_use_graded_braking": "false"}


def _no_fallback_path(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    # Ver judges a plan as if the brake followed its path; a_safe brakes with the wheel straight
    return {"safety.ver_checks_fallback_path": "false"}


def _no_actuator_delay(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    # the layer assumes an ideal brake; the vehicle keeps its dead time and ramp
    return {"safety.actuator_dead_time_s": "0.0", "safety.brake_ramp_s": "0.0"}


def _no_latency_chain(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    return {**_no_frame_latency(ctx, known), **_no_actuator_delay(ctx, known)}


def _no_depth_coverage(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    return {"safety.coverage_depth_tolerance_m": "null"}


#: the depth tolerance of coverage before issue 18 (the ML detections' range error, m): a decoy
#: whose near face lies within it of the missed obstacle's covers it
OLD_COVERAGE_DEPTH_TOLERANCE_M = 1.0


def _coverage_tolerance_1m(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    return {"safety.coverage_depth_tolerance_m": repr(OLD_COVERAGE_DEPTH_TOLERANCE_M)}


def _min_points_above_guarantee(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    """The running detector keeps clusters of one more pixel than the guarantee's obstacle is
    guaranteed to give at d_det (n columns × m rows, lidar/detectability_curve.py; the count the
    analysis stated with ``min_points`` promises), while d_det and v_max_safe stay those of the
    stated detector."""
    from synsimplex.lidar.detectability_curve import column_count, rows_needed

    n = int(column_count(ctx.spec, ctx.d_det_m, float(ctx.detect_width_m or ctx.width_m)))
    m = int(rows_needed(n, int(ctx.detector.min_cluster_size)))
    return {"mutation.detector_min_cluster_size": str(n * m + 1)}


def _loose_ground_tolerance(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    """The running detector's lowest-pixel / restart ground tolerance doubled (0.4 m for the
    0.2 m the analysis assumes): the face's bottom rows are called ground."""
    return {"mutation.detector_lowest_ground_tol_m": repr(2.0 * float(ctx.detector.lowest_ground_tol_m))}


#: the over-speed mutant's layer caps at least this much above the draw's v_max_safe
OVER_SPEED_CAP_RATIO = 1.1


def _raised_cap(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    """The layer's speed cap raised above the over-speed ego (else the cap brings the ego back to
    v_max_safe before the obstacle): its h_min raised to the first height whose d_det gives a
    v_max_safe >= OVER_SPEED_CAP_RATIO x the draw's (h_min only sets the cap; the braking zone and
    the obstacle are unchanged). There is no other switch: ``speed_cap_mps`` can only lower the cap."""
    h = ctx.h_min_m
    for _ in range(200):
        h = round(h + 0.01, 6)
        if v_max_for_distance(ctx, detection_distance_of(ctx, h)) >= OVER_SPEED_CAP_RATIO * ctx.v_max_safe_mps:
            return {"safety.h_min_m": repr(h)}
    raise ValueError(f"over-speed: no h_min up to {h} m raises the cap of sensor {getattr(ctx.spec, 'name', '?')!r} "
                     f"to {OVER_SPEED_CAP_RATIO} x {ctx.v_max_safe_mps:.2f} m/s")


#: the mutants of ``synsimplex campaign … --mutate NAME`` (docs/experiments.md "Mutants": why each collides)
MUTANTS: dict[str, Mutant] = {m.name: m for m in (
    Mutant("no-frame-latency", "the layer's latency τ leaves out the frame age (LiDAR period); speed from its own "
           "v_max_safe", _no_frame_latency, speed_from_layer=True),
    Mutant("no-actuator-delay", "the layer assumes an ideal brake (0 dead time, 0 ramp), the vehicle keeps both; "
           "speed from its own v_max_safe", _no_actuator_delay, speed_from_layer=True),
    Mutant("no-latency-chain", "no-frame-latency and no-actuator-delay together; speed from its own v_max_safe",
           _no_latency_chain, speed_from_layer=True),
    Mutant("flat-zone-braking", "the braking zone, latch, coverage tolerance and Ver brake with the nominal a_brake "
           "at the current speed (no downhill pull, no zone speed) while v_max_safe stays graded: on a downhill the "
           "zone is too short by about v²/2·(1/(a − g) − 1/a)", _flat_zone_braking),
    Mutant("no-fallback-path", "Ver checks the plan's own sweep only, not the straight emergency stop from the next "
           "tick's pose: a lane change accepted inside D_b and refused a few ticks on leaves a straight brake into the "
           "obstacle (the graded pilot's pedestrian draws under `drop`)", _no_fallback_path),
    Mutant("no-depth-coverage", "coverage by bearing only: a decoy behind the missed obstacle covers it",
           _no_depth_coverage),
    Mutant("coverage-tolerance-1m", "depth-aware coverage with the pre-issue-18 1.0 m tolerance: a decoy whose near "
           "face is within 1 m of the missed obstacle's covers it", _coverage_tolerance_1m),
    Mutant("over-speed", "ego speed 1.05 x the drawn ratio of v_max_safe (envelope bound exceeded); the layer's "
           "cap raised above it (h_min up), so that the ego still runs over v_max_safe at the reveal",
           _raised_cap, speed_ratio_scale=1.05),
    Mutant("over-speed-1.005", "ego speed 1.005 x the drawn ratio of v_max_safe, the layer's cap raised above it "
           "(as over-speed): collides in the exact-budget run", _raised_cap, speed_ratio_scale=1.005),
    Mutant("min-points-above-guarantee", "the running detector needs one pixel more than the guarantee's obstacle is "
           "guaranteed at d_det (columns x rows + 1); the claim (d_det, v_max_safe, reveal) unchanged",
           _min_points_above_guarantee),
    Mutant("loose-ground-tolerance", "the running detector's lowest-pixel/restart ground tolerance doubled (0.4 m; "
           "the analysis assumes 0.2 m); the claim unchanged", _loose_ground_tolerance),
)}


def mutants_help() -> str:
    """One line per mutant, for ``--help``."""
    return "; ".join(f"{m.name}: {m.description}" for m in MUTANTS.values())


def draw_context(scenario: str, pairs: list[tuple[str, str]]) -> DrawContext:
    """The envelope of a draw: load the scenario with its plain overrides and read v_max_safe and
    the guarantee's terms (ScenarioError naming the field on a bad draw)."""
    from synsimplex.lidar.detectability_args import analysis_config
    from synsimplex.lidar.road_model import RoadModel
    from synsimplex.safety.braking import PS_ADJUST_OFFSET_M, PS_ADJUST_SCALE, PS_BRAKE_DECEL_MPS2
    from synsimplex.sim.scenarios import load_scenario

    sc = load_scenario(scenario, dict(pairs))
    safe = sc.safe_speed()
    terms = dict(safe.terms) if hasattr(safe, "terms") else {}
    margin = terms.get("margin") or {}
    ob = sc.obstacles[0] if sc.obstacles else None
    road = terms.get("road") or {}  # the road model the layer's d_det is stated for
    return DrawContext(
        v_max_safe_mps=sc.v_max_safe_mps(), h_min_m=float(terms.get("h_min_m", sc.safety.get("h_min_m", 1.0))),
        width_m=float(terms.get("width_m") or 1.8), rate_hz=sc.rate_hz, ego_width_m=sc.ego.vehicle.width_m,
        spec=sc.lidar_spec(), detector=analysis_config(**{k: terms[k] for k in _DETECTOR_KEYS if k in terms}),
        detect_gap_m=float(terms.get("gap_m", 0.0)), detect_width_m=terms.get("width_m", 1.8),
        d_det_m=float(terms.get("d_det_m", math.nan)), tau_s=float(terms.get("tau_s", 0.0)),
        a_brake_mps2=float(terms.get("a_brake_mps2", PS_BRAKE_DECEL_MPS2)), ramp_s=float(terms.get("brake_ramp_s", 0.0)),
        adjust=(float(margin.get("scale", PS_ADJUST_SCALE)), float(margin.get("offset_m", PS_ADJUST_OFFSET_M))),
        front_overhang_m=float(terms.get("front_overhang_m", sc.front_overhang_m())), dt_s=sc.sim.dt_s,
        obstacle_distance_m=float(ob.distance_m) if ob is not None and isinstance(ob.distance_m, (int, float)) else math.nan,
        obstacle_lateral_offset_m=float(ob.lateral_offset_m) if ob is not None and isinstance(ob.lateral_offset_m, (int, float)) else 0.0,
        delivery_budget_s=sum(float((terms.get("latency_terms") or {}).get(k, 0.0))
                              for k in ("detection_deadline_s", "control_period_s")),
        road=RoadModel.from_dict(road) if "grade_max" in road else None,  # None: the graded default
    )


#: the SafeSpeed terms that state the detector configuration d_det was derived for
_DETECTOR_KEYS = ("ground_angle_deg", "ground_method", "beta_deg", "min_points")


@functools.lru_cache(maxsize=256)
def _d_det(spec: Any, h_m: float, detector: Any, gap_m: float, width_m: float | None, road: Any = None) -> float:
    from synsimplex.lidar.detectability import detection_range

    return float(detection_range(spec, float(h_m), config=detector, gap_m=gap_m, width_m=width_m, road=road)[1])


def detection_distance_of(ctx: DrawContext, h_m: float, width_m: float | None = None) -> float:
    """d_det (m) of an obstacle of top height ``h_m`` (m) and width ``width_m`` (m; None = the
    guarantee's) for the draw's sensor and detector: the distance within which the guarantee
    promises detection (lidar/detectability.py ``detection_range``, the analysis behind the layer's
    v_max_safe)."""
    width = ctx.detect_width_m if width_m is None else float(width_m)
    return _d_det(ctx.spec, round(float(h_m), 6), ctx.detector, ctx.detect_gap_m, width, ctx.road)


@functools.lru_cache(maxsize=64)
def _cell_edge(spec: Any, h_min_m: float, model: tuple) -> float:
    target = _d_det(spec, h_min_m, *model)
    lo, hi = 0.0, h_min_m
    while hi - lo > 1e-5:  # d_det(h) is non-decreasing in h
        mid = 0.5 * (lo + hi)
        if _d_det(spec, round(mid, 6), *model) >= target:
            hi = mid
        else:
            lo = mid
    return round(hi, 6)


def cell_edge_height(ctx: DrawContext) -> float:
    """The smallest height (m, within 10 µm, rounded up) with d_det(h) = d_det(h_min): the height
    bound at its edge, with the same v_max_safe."""
    return _cell_edge(ctx.spec, round(ctx.h_min_m, 6), (ctx.detector, ctx.detect_gap_m, ctx.detect_width_m, ctx.road))


def v_max_for_distance(ctx: DrawContext, d_det_m: float) -> float:
    """v_max_safe (m/s) the draw's braking budget gives for a guaranteed detection distance
    (safety/envelope.py ``max_speed_within`` of adjust(d_det) − overhang)."""
    from synsimplex.safety.envelope import max_speed_within

    scale, offset = ctx.adjust
    return max_speed_within(scale * d_det_m - offset - ctx.front_overhang_m, ctx.a_brake_mps2, ctx.tau_s, ctx.ramp_s)


def frame_times_s(rate_hz: float, dt_s: float, until_s: float) -> list[float]:
    """The ticks (s) at which the world takes a LiDAR frame with phase 0 (sim/world.py
    ``World.lidar_due``: the first tick at or after each scheduled time, from t = 0)."""
    period, nxt, out, k = 1.0 / rate_hz, 0.0, [], 0
    while k * dt_s <= until_s + period:
        t = k * dt_s
        if t >= nxt - 1e-9:
            out.append(t)
            while nxt <= t + 1e-9:
                nxt += period
        k += 1
    return out


def reveal_placement(ctx: DrawContext, v_mps: float, reveal_m: float, lateral_gap_m: float, lag_ratio: float) -> float:
    """The obstacle start distance (m, bumper to rear face) at which an ego at constant ``v_mps``
    crosses the reveal distance ``reveal_m`` (sensor to footprint, m; lateral gap ``lateral_gap_m``)
    ``lag_ratio`` of a frame interval before its next frame: the drawn start distance moved by
    less than one frame interval of travel."""
    if not (math.isfinite(ctx.obstacle_distance_m) and v_mps > 0.0):
        raise ValueError("boundary.reveal_frame_lag_ratio needs a fixed obstacles.0.distance_m (spec ranges."
                         f"obstacle_distance_m) and a positive speed, got {ctx.obstacle_distance_m!r} m, {v_mps!r} m/s")
    along = math.sqrt(max(reveal_m * reveal_m - lateral_gap_m * lateral_gap_m, 0.0))
    t0 = max((ctx.front_overhang_m + ctx.obstacle_distance_m - along) / v_mps, 0.0)
    frames = frame_times_s(ctx.rate_hz, ctx.dt_s, t0 + 1.0)
    m = max(j for j in range(len(frames) - 1) if frames[j] <= t0) if t0 >= frames[0] else 0
    gap = frames[m + 1] - frames[m]
    t_cross = frames[m + 1] - lag_ratio * gap
    return along + v_mps * t_cross - ctx.front_overhang_m


def draw_obstacle_class(boundary: Boundary, rng: Any) -> ObstacleClass | None:
    """The draw's obstacle class (uniform over ``boundary.obstacle_classes``; None without
    classes): the first boundary value drawn from ``rng``, before the envelope is computed, because
    a class with ``layer_model`` changes it."""
    classes = boundary.obstacle_classes
    return classes[int(rng.integers(len(classes)))] if classes else None


def boundary_pairs(boundary: Boundary, ctx: DrawContext, rng: Any, mutant: Mutant | None,
                   decimals: int, speed_basis_mps: float | None = None, *,
                   cls: ObstacleClass | None = None) -> list[tuple[str, str]]:
    """The ``--set`` overrides of a draw's boundary values (and of its mutant), drawn from ``rng``
    in a fixed order whatever the mutant, so that every mutant runs the same draws.
    ``speed_basis_mps``: the v_max_safe the speed ratio applies to (None: the draw's, ``ctx``).
    ``cls``: the class :func:`draw_obstacle_class` drew (``ctx`` computed with its
    :meth:`~ObstacleClass.layer_pairs`); drawn here when the spec has classes and none is given."""
    out: list[tuple[str, str]] = []
    scale = 10.0 ** decimals
    if cls is None:
        cls = draw_obstacle_class(boundary, rng)
    if cls is not None and cls.layer_model:  # placed at the stated model's edge, like the guarantee's own
        cls = ObstacleClass(name=cls.name, length_m=cls.length_m)
    width = cls.width_m if cls is not None and cls.width_m is not None else ctx.width_m
    h_ref = ctx.h_min_m
    if boundary.h_min_at_cell_edge:
        h_ref = math.ceil(cell_edge_height(ctx) * scale) / scale  # rounded up: d_det(h_ref) = d_det(h_min)
        out.append(("safety.h_min_m", repr(h_ref)))
    if boundary.obstacle_min_width or width != ctx.width_m:
        out.append(("obstacles.0.width_m", repr(math.ceil(width * scale) / scale)))
    if cls is not None and cls.length_m is not None:
        out.append(("obstacles.0.length_m", repr(cls.length_m)))
    v = math.nan
    if boundary.ego_speed_ratio is not None:
        ratio = float(rng.uniform(*boundary.ego_speed_ratio)) * (mutant.speed_ratio_scale if mutant else 1.0)
        basis = ctx.v_max_safe_mps if speed_basis_mps is None else speed_basis_mps
        v = math.floor(ratio * basis * scale) / scale  # down: ratio <= 1 stays <= v_max_safe
        out += [("ego.cruise_speed_mps", repr(v)), ("ego.initial_speed_mps", repr(v))]
    h = h_ref
    if boundary.obstacle_height_margin_m is not None:
        margin = float(rng.uniform(*boundary.obstacle_height_margin_m))
        if mutant is not None and mutant.height_margin_m is not None:
            margin = mutant.height_margin_m
        h = h_ref + margin
        h = math.ceil(h * scale) / scale if margin >= 0 else math.floor(h * scale) / scale
    if cls is not None and cls.height_m is not None:
        h = cls.height_m
    if boundary.obstacle_height_margin_m is not None or (cls is not None and cls.height_m is not None):
        out.append(("obstacles.0.height_m", repr(h)))
    if boundary.lidar_phase_ratio is not None:
        phase = float(rng.uniform(*boundary.lidar_phase_ratio)) / ctx.rate_hz
        out.append(("lidar.phase_s", repr(math.floor(phase * scale) / scale)))
    offset = ctx.obstacle_lateral_offset_m
    if boundary.lateral_overlap_m is not None:
        overlap = float(rng.uniform(*boundary.lateral_overlap_m))
        side = 1.0 if rng.integers(2) else -1.0
        offset = round(side * (0.5 * (ctx.ego_width_m + width) - overlap), decimals)
        out.append(("obstacles.0.lateral_offset_m", repr(offset)))
    if boundary.reveal_at_detection_distance:
        # rounded up: revealed no later than the guarantee's distance (inside the envelope)
        reveal = math.ceil(detection_distance_of(ctx, h, width) * scale) / scale
        out.append(("obstacles.0.reveal_distance_m", repr(reveal)))
        if boundary.reveal_frame_lag_ratio is not None:
            lag = float(rng.uniform(*boundary.reveal_frame_lag_ratio))
            gap = max(abs(offset) - 0.5 * width, 0.0)
            start = reveal_placement(ctx, v, reveal, gap, lag)
            # rounded up: the crossing comes later, so the lag only shrinks (by < 1e-4 s)
            out += [("lidar.phase_s", "0.0"), ("obstacles.0.distance_m", repr(math.ceil(start * scale) / scale))]
    return out + world_pairs(boundary, ctx, rng, decimals)


def world_pairs(boundary: Boundary, ctx: DrawContext, rng: Any, decimals: int) -> list[tuple[str, str]]:
    """The boundary world's draws after the obstacle's: the noise pattern, the decoy gap and the
    frame delivery at the budget (in this order; the noise margin in ``adjust`` is set before the
    draw's envelope is computed, :func:`noise_adjust_pairs`)."""
    out: list[tuple[str, str]] = []
    patterns = boundary.patterns()
    if patterns:
        out.append(("lidar.noise_pattern", patterns[int(rng.integers(len(patterns)))]))
    if boundary.decoy_gap_m:
        lo, hi = boundary.decoy_gap_m[int(rng.integers(len(boundary.decoy_gap_m)))]
        gap = max(round(float(rng.uniform(lo, hi)), decimals), 10.0 ** -decimals)  # the decoy needs a gap > 0
        out.append(("fault.decoy_gap_m", repr(gap)))
    if boundary.frame_delivery_at_budget:
        out.append(("sim.frame_delivery_delay_s", repr(round(ctx.delivery_budget_s, 9))))
    return out + road_pairs(boundary, rng, decimals)


def road_pairs(boundary: Boundary, rng: Any, decimals: int) -> list[tuple[str, str]]:
    """The graded world's draws, last (docs/experiments.md "Boundary falsification"): the road
    grade (``road.grade``) and the LiDAR's pitch relative to the road ahead (``lidar.pitch_deg``),
    each uniform in its range and rounded towards 0, so that a range ending at the layer's bound
    stays within it (``ScenarioConfig.road_envelope_violation`` labels the draw)."""
    out: list[tuple[str, str]] = []
    scale = 10.0 ** decimals
    for name, key in (("road_grade", "road.grade"), ("lidar_pitch_deg", "lidar.pitch_deg")):
        bounds = getattr(boundary, name)
        if bounds is not None:
            out.append((key, repr(math.trunc(float(rng.uniform(*bounds)) * scale) / scale)))
    return out


def noise_adjust_pairs(boundary: Boundary, ctx: DrawContext, decimals: int) -> list[tuple[str, str]]:
    """With ``noise_patterns``: the layer's ``adjust_offset_m`` raised by the largest distance
    error the bounded noise causes within d_det (lidar/noise_patterns.py ``noise_distance_offset_m``
    at the sensor's stated bounds, rounded up), so that adjust absorbs the noise as the proof
    needs (``ScenarioConfig.bounded_noise_absorbed`` labels it). Empty without noise."""
    if not boundary.patterns():
        return []
    from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
    from synsimplex.lidar.noise_patterns import noise_distance_offset_m

    scale = 10.0 ** decimals
    extra = noise_distance_offset_m(range_noise_bound_m(ctx.spec), ANGLE_NOISE_BOUND_RAD, ctx.d_det_m)
    return [("safety.adjust_offset_m", repr(math.ceil((ctx.adjust[1] + extra) * scale) / scale))]


__all__ = ["Boundary", "DrawContext", "MUTANTS", "Mutant", "OLD_COVERAGE_DEPTH_TOLERANCE_M", "ObstacleClass",
           "boundary_pairs", "cell_edge_height", "detection_distance_of", "draw_context", "draw_obstacle_class", "frame_times_s", "mutants_help",
           "noise_adjust_pairs", "reveal_placement", "road_pairs", "tightness", "v_max_for_distance", "world_pairs"]
