"""Boundary falsification: campaign draws relative to each draw's own envelope, and mutants
(issue 10.6; docs/experiments.md "Boundary falsification").

A campaign spec's ``boundary:`` section (:class:`Boundary`) places every draw at the edge of the
guarantee envelope *of that draw*: the ego speed as a ratio of the draw's computed v_max_safe,
the obstacle height as a margin above the guarantee's height h_min, the narrowest obstacle the
guarantee covers, the LiDAR frame clock at a random phase and the obstacle's lateral overlap with
the ego's path at the corridor's border. The values are resolved by :func:`boundary_pairs` after
the spec's plain ranges and choices, from the same generator, so every mutant sees the same draws.

A mutant (:data:`MUTANTS`, ``synsimplex campaign … --mutate NAME``) runs the same draws with one
safeguard of the safety layer removed or one envelope bound exceeded; each must produce
collisions, which shows that the campaign can see the failures the envelope excludes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from pydantic import BaseModel, ConfigDict, model_validator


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
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    ego_speed_ratio: tuple[float, float] | None = None
    obstacle_height_margin_m: tuple[float, float] | None = None
    obstacle_min_width: bool = False
    lidar_phase_ratio: tuple[float, float] | None = None
    lateral_overlap_m: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _check(self) -> "Boundary":
        bounds = {"ego_speed_ratio": (0.0, 2.0), "obstacle_height_margin_m": (-1.0, 1.0),
                  "lidar_phase_ratio": (0.0, 1.0), "lateral_overlap_m": (0.0, 3.0)}
        for name, (lo_ok, hi_ok) in bounds.items():
            value = getattr(self, name)
            if value is None:
                continue
            lo, hi = value
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ValueError(f"boundary.{name} needs finite min <= max, got [{lo}, {hi}]")
            if lo < lo_ok or hi > hi_ok or (name in ("ego_speed_ratio", "lateral_overlap_m") and lo <= 0.0):
                raise ValueError(f"boundary.{name} must lie in {'(' if lo_ok == 0.0 and name != 'lidar_phase_ratio' else '['}"
                                 f"{lo_ok:g}, {hi_ok:g}], got [{lo}, {hi}]")
        if self.lidar_phase_ratio is not None and self.lidar_phase_ratio[1] >= 1.0:
            raise ValueError(f"boundary.lidar_phase_ratio must stay below 1 (one period), got {list(self.lidar_phase_ratio)}")
        return self

    @property
    def active(self) -> bool:
        return any(getattr(self, n) not in (None, False) for n in type(self).model_fields)


@dataclass(frozen=True)
class DrawContext:
    """What a draw's envelope is: its computed v_max_safe and the guarantee's terms."""

    v_max_safe_mps: float
    h_min_m: float
    width_m: float
    rate_hz: float
    ego_width_m: float


@dataclass(frozen=True)
class Mutant:
    """One safeguard removed or one envelope bound exceeded.

    Attributes:
        name, description: registry key and the one line ``--help`` shows.
        safety: ``(context, safety field names) -> {scenario --set key: value}`` for the layer.
        speed_ratio_scale: multiplies the drawn ``ego_speed_ratio``.
        height_margin_m: replaces the drawn ``obstacle_height_margin_m`` (None: keep it).
    """

    name: str
    description: str
    safety: Callable[[DrawContext, frozenset], dict[str, str]] = field(default=lambda ctx, known: {})
    speed_ratio_scale: float = 1.0
    height_margin_m: float | None = None


def _no_frame_latency(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    if "latency_includes_frame_age" in known:
        return {"safety.latency_includes_frame_age": "false"}
    # a layer without the switch: τ without the frame period (a 1 µs "period"), deadline unchanged
    return {"safety.lidar_period_s": "1e-06", "safety.frame_deadline_s": repr(2.0 / ctx.rate_hz + 0.05)}


def _no_actuator_delay(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    # the layer assumes an ideal brake; the vehicle keeps its dead time and ramp
    return {"safety.actuator_dead_time_s": "0.0", "safety.brake_ramp_s": "0.0"}


def _no_latency_chain(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    return {**_no_frame_latency(ctx, known), **_no_actuator_delay(ctx, known)}


def _no_depth_coverage(ctx: DrawContext, known: frozenset) -> dict[str, str]:
    return {"safety.coverage_depth_tolerance_m": "null"}


#: the mutants of ``synsimplex campaign … --mutate NAME``
MUTANTS: dict[str, Mutant] = {m.name: m for m in (
    Mutant("no-frame-latency", "the layer's latency τ leaves out the frame age (LiDAR period)", _no_frame_latency),
    Mutant("no-actuator-delay", "the layer assumes an ideal brake (0 dead time, 0 ramp); the vehicle keeps both",
           _no_actuator_delay),
    Mutant("no-latency-chain", "no-frame-latency and no-actuator-delay together (each alone is absorbed by slack)",
           _no_latency_chain),
    Mutant("no-depth-coverage", "coverage by bearing only: a decoy behind the missed obstacle covers it",
           _no_depth_coverage),
    Mutant("over-speed", "ego speed 1.05 x the drawn ratio of v_max_safe (envelope bound exceeded)",
           speed_ratio_scale=1.05),
    Mutant("under-height", "obstacle 2 cm below the guarantee's height h_min (envelope bound exceeded)",
           height_margin_m=-0.02),
)}


def mutants_help() -> str:
    """One line per mutant, for ``--help``."""
    return "; ".join(f"{m.name}: {m.description}" for m in MUTANTS.values())


def draw_context(scenario: str, pairs: list[tuple[str, str]]) -> DrawContext:
    """The envelope of a draw: load the scenario with its plain overrides and read v_max_safe and
    the guarantee's terms (ScenarioError naming the field on a bad draw)."""
    from synsimplex.sim.scenarios import load_scenario

    sc = load_scenario(scenario, dict(pairs))
    safe = sc.safe_speed()
    terms = dict(safe.terms) if hasattr(safe, "terms") else {}
    return DrawContext(v_max_safe_mps=sc.v_max_safe_mps(), h_min_m=float(terms.get("h_min_m", sc.safety.get("h_min_m", 1.0))),
                       width_m=float(terms.get("width_m") or 1.8), rate_hz=sc.rate_hz, ego_width_m=sc.ego.vehicle.width_m)


def boundary_pairs(boundary: Boundary, ctx: DrawContext, rng: Any, mutant: Mutant | None,
                   decimals: int) -> list[tuple[str, str]]:
    """The ``--set`` overrides of a draw's boundary values (and of its mutant), drawn from ``rng``
    in a fixed order whatever the mutant, so that every mutant runs the same draws."""
    out: list[tuple[str, str]] = []
    scale = 10.0 ** decimals
    width = ctx.width_m
    if boundary.obstacle_min_width:
        out.append(("obstacles.0.width_m", repr(math.ceil(width * scale) / scale)))
    if boundary.ego_speed_ratio is not None:
        ratio = float(rng.uniform(*boundary.ego_speed_ratio)) * (mutant.speed_ratio_scale if mutant else 1.0)
        v = math.floor(ratio * ctx.v_max_safe_mps * scale) / scale  # down: ratio <= 1 stays <= v_max_safe
        out += [("ego.cruise_speed_mps", repr(v)), ("ego.initial_speed_mps", repr(v))]
    if boundary.obstacle_height_margin_m is not None:
        margin = float(rng.uniform(*boundary.obstacle_height_margin_m))
        if mutant is not None and mutant.height_margin_m is not None:
            margin = mutant.height_margin_m
        h = ctx.h_min_m + margin
        h = math.ceil(h * scale) / scale if margin >= 0 else math.floor(h * scale) / scale
        out.append(("obstacles.0.height_m", repr(h)))
    if boundary.lidar_phase_ratio is not None:
        phase = float(rng.uniform(*boundary.lidar_phase_ratio)) / ctx.rate_hz
        out.append(("lidar.phase_s", repr(math.floor(phase * scale) / scale)))
    if boundary.lateral_overlap_m is not None:
        overlap = float(rng.uniform(*boundary.lateral_overlap_m))
        side = 1.0 if rng.integers(2) else -1.0
        offset = side * (0.5 * (ctx.ego_width_m + width) - overlap)
        out.append(("obstacles.0.lateral_offset_m", repr(round(offset, decimals))))
    return out


def tightness(records: list[Mapping[str, Any]]) -> dict[str, Any]:
    """Where the collisions start (issue 10.6): per architecture, the smallest speed ratio
    v / v_max_safe and the largest height deficit h_min − h (m) among the collisions, and the stop
    gaps (m, distance left at standstill) of the stopped episodes as quantiles."""
    out: dict[str, Any] = {}
    for arch in sorted({str(r.get("architecture")) for r in records}):
        rows = [r for r in records if str(r.get("architecture")) == arch]
        coll = [r for r in rows if r.get("collided")]
        ratios = [_ratio(r) for r in coll if _ratio(r) is not None]
        deficits = [_deficit(r) for r in coll if _deficit(r) is not None]
        gaps = sorted(float(r["stop_gap_m"]) for r in rows if r.get("end_reason") == "stopped"
                      and isinstance(r.get("stop_gap_m"), (int, float)) and math.isfinite(r["stop_gap_m"]))
        out[arch] = {
            "episodes": len(rows), "collisions": len(coll),
            "min_speed_ratio_collided": min(ratios) if ratios else None,
            "max_height_deficit_collided_m": max(deficits) if deficits else None,
            "speed_ratio_range": _range([_ratio(r) for r in rows]),
            "stop_gap_m": _quantiles(gaps),
        }
    return out


def _ratio(r: Mapping[str, Any]) -> float | None:
    v, vmax = r.get("param_cruise_speed_mps"), r.get("param_v_max_safe_envelope_mps", r.get("param_v_max_safe_mps"))
    return float(v) / float(vmax) if isinstance(v, (int, float)) and isinstance(vmax, (int, float)) and vmax > 0 else None


def _deficit(r: Mapping[str, Any]) -> float | None:
    h, h_min = r.get("param_obstacle0_height_m"), r.get("param_v_max_h_min_m")
    return float(h_min) - float(h) if isinstance(h, (int, float)) and isinstance(h_min, (int, float)) else None


def _range(values: list[float | None]) -> list[float] | None:
    vals = [v for v in values if v is not None]
    return [round(min(vals), 4), round(max(vals), 4)] if vals else None


def _quantiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    import numpy as np

    q = np.quantile(np.asarray(values), [0.0, 0.05, 0.5, 0.95, 1.0])
    return {"n": len(values), "min": round(float(q[0]), 3), "p05": round(float(q[1]), 3), "median": round(float(q[2]), 3),
            "p95": round(float(q[3]), 3), "max": round(float(q[4]), 3)}


__all__ = ["Boundary", "DrawContext", "MUTANTS", "Mutant", "boundary_pairs", "draw_context", "mutants_help", "tightness"]
