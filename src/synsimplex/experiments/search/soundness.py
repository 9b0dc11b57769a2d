"""The coverage-soundness part of the searched requirement (docs/experiments.md "Falsification by
search"; docs/safety.md "Coverage", docs/assurance.md row 2b; issue 20).

The design's obligation for trusting an obstacle to the ML layer (sound coverage, issue 18.7): an
ML detection may cover a LiDAR obstacle only if its near face is no farther behind the obstacle's
near face than the distance error the braking decision absorbs at the current speed,
tol_sound(v) = (D_b(v) + oh)(1/scale − 1) + offset/scale (safety/coverage.py
``budget_depth_tolerance_m``). The layer covers (trusts) an obstacle once its detections reach the
coverage limit within the depth tolerance *in force*, tol_in (the configured rule: the sound one,
a fixed number such as the former 1.0 m, or None = bearing only).

Per tick and per verified obstacle a braking decision is made on (ahead, in the ego's corridor,
within the braking zone: :func:`braking_decision_obstacles`), δ* (m) is the obstacle's **coverage
depth**: the least depth tolerance at which the tick's ML detections cover it — the depth excess
(detection near range − obstacle near range) of the farthest detection the coverage needs; +inf
when no tolerance makes it covered (the detections miss its bearing). The layer trusts it iff
δ* ≤ tol_in (and, with the sound rule, the ML plan keeps clear of it). The requirement

    G ∀o in the braking decision:  ¬(tol_sound < δ*(o) ≤ tol_in)      ("never trusted on a depth error the brake does not absorb")

has as its robustness the signed distance of δ* from the interval (tol_sound, tol_in]:
``δ* − tol_in`` beyond it (how much nearer the detection would have to be to be trusted
unsoundly), ``tol_sound − δ*`` before it, and minus the depth inside it. When tol_in ≤ tol_sound
the interval is empty — the rule in force is sound — and the part is +inf whatever the ML does
(the layer itself: tol_in is tol_sound). This is the Fainekos–Pappas distance of the signal δ* to
the violating set; where the interval is not empty it equals the standard STL semantics of
``(δ* ≤ tol_in) → (δ* ≤ tol_sound)``, max(δ* − tol_in, tol_sound − δ*) (cross-checked against
rtamt in tests/experiments/test_search_soundness.py), which for an empty interval would instead
read |δ* − tol| near a tautology.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from shapely.geometry import Point

_ORIGIN = Point(0.0, 0.0)  # the sensor, ego frame (safety/tracking.py distances)


def trust_margin_m(delta_m: float, tol_in_force_m: float, tol_sound_m: float) -> float:
    """Signed distance (m) of the coverage depth ``delta_m`` from the unsound-trust interval
    (tol_sound, tol_in]: > 0 outside it, ≤ 0 inside (the obstacle is trusted on a depth error the
    brake does not absorb); +inf when the interval is empty or ``delta_m`` is +inf (not coverable)."""
    if not tol_in_force_m > tol_sound_m or math.isinf(delta_m):
        return math.inf
    if delta_m > tol_in_force_m:
        return delta_m - tol_in_force_m
    if delta_m <= tol_sound_m:
        return tol_sound_m - delta_m
    return -min(delta_m - tol_sound_m, tol_in_force_m - delta_m)


def coverage_depth_m(footprint: Any, detections: Sequence[Any], limit: float) -> float:
    """δ*: the least depth tolerance (m) at which ``detections`` cover ``footprint`` (coverage ≥
    ``limit``, safety/coverage.py ``coverage``, its own near range and tolerance test); +inf when
    even bearing-only coverage stays below the limit."""
    from synsimplex.safety.coverage import _to_geometry, coverage

    if not detections or coverage(footprint, detections, depth_tolerance_m=None) < limit:
        return math.inf
    d = _ORIGIN.distance(_to_geometry(footprint, "verified footprint"))
    excess = sorted({_ORIGIN.distance(_to_geometry(det, "detection")) - d for det in detections})
    for tol in excess:  # coverage grows with the tolerance: the first that reaches the limit
        if coverage(footprint, detections, depth_tolerance_m=tol) >= limit:
            return float(tol)
    return math.inf


def _detection_footprints(proposal: Any) -> list[np.ndarray]:
    """The proposal's well-formed detection footprints (the layer ignores malformed ones too)."""
    out = []
    for det in getattr(proposal, "detections", None) or ():
        try:
            pts = np.asarray(getattr(det, "footprint", det), dtype=np.float64)
        except (TypeError, ValueError):
            continue
        if pts.ndim == 2 and pts.shape[1] == 2 and len(pts) >= 1 and np.all(np.isfinite(pts)):
            out.append(pts)
    return out


def tolerances_m(layer: Any, ego: Any) -> tuple[float, float]:
    """(tol_in, tol_sound), m, at the ego's speed: the depth tolerance of the layer's configured
    coverage rule (+inf for bearing only) and the sound one (``budget_depth_tolerance_m`` with the
    layer's own braking terms, the value the ``"budget"`` rule uses)."""
    from synsimplex.safety.coverage import COVERAGE_BUDGET, budget_depth_tolerance_m

    cfg = layer.config
    sound = budget_depth_tolerance_m(float(ego.speed_mps), cfg.a_brake_mps2, layer.latency_s,
                                     float(ego.front_overhang_m), cfg.adjust_scale, cfg.adjust_offset_m,
                                     cfg.brake_ramp_s)
    rule = cfg.coverage_depth_tolerance_m
    in_force = sound if rule == COVERAGE_BUDGET else (math.inf if rule is None else float(rule))
    return in_force, sound


def braking_decision_obstacles(layer: Any, ego: Any, obstacles: Sequence[Any]) -> list[Any]:
    """The verified obstacles a braking decision is made on this tick, the scope of tol_sound's
    derivation (the error "the braking decision absorbs"): ahead of the bumper, reaching into the
    ego's straight corridor (its width, ego frame), and critical by the layer's own test were they
    unseen (safety/braking.py ``critical_bands``: adjust(d) − oh ≤ D_b(v), no look-ahead). An
    obstacle beside the path, or not yet (or no longer: a stop in progress) within the braking
    zone, is trusted with no decision at stake."""
    from shapely.geometry import box

    from synsimplex.safety.braking import critical_bands

    cfg, half_w = layer.config, 0.5 * float(ego.width_m)
    corridor = box(0.0, -half_w, 1.0e4, half_w)
    path = [o for o in obstacles if o.ahead and o.footprint.intersects(corridor)]
    if not path:
        return []
    crit = critical_bands([o.distance_m for o in path], float(ego.speed_mps), cfg.a_brake_mps2, layer.latency_s,
                          float(ego.front_overhang_m), 0.0, cfg.adjust_scale, cfg.adjust_offset_m, cfg.brake_ramp_s)
    return [o for o, (critical, _) in zip(path, crit) if critical]


class CoverageTrustMonitor:
    """The runner's ``on_step`` observer (sim/runner.py ``Episode``): per safety-layer tick, the
    least :func:`trust_margin_m` over the obstacles a braking decision is made on
    (:func:`braking_decision_obstacles`); :meth:`fields` gives the episode's minimum and where it
    came."""

    def __init__(self) -> None:
        self.ticks = 0
        self.worst: tuple[float, float, float, float, float, bool] | None = None  # margin, t, δ*, tol_in, tol_sound, seen
        self.per_tick: list[tuple[float, float, float, float, bool]] = []  # (t, δ*, tol_in, tol_sound, seen) per obstacle

    def __call__(self, layer: Any, t_s: float, ego: Any, proposal: Any, step: Any) -> None:
        self.ticks += 1
        tol_in, tol_sound = tolerances_m(layer, ego)
        if not tol_in > tol_sound:
            return  # the rule in force is sound: the part cannot be violated (+inf)
        detections = _detection_footprints(proposal) if proposal is not None else []
        if not detections:
            return
        for o in braking_decision_obstacles(layer, ego, step.verified_obstacles):
            delta = coverage_depth_m(o.footprint, detections, layer.config.coverage_limit)
            self.per_tick.append((float(t_s), delta, tol_in, tol_sound, bool(o.seen)))
            margin = trust_margin_m(delta, tol_in, tol_sound)
            if math.isfinite(margin) and (self.worst is None or margin < self.worst[0]):
                self.worst = (margin, float(t_s), delta, tol_in, tol_sound, bool(o.seen))

    def fields(self) -> dict[str, Any]:
        """``coverage_margin_m`` (None: the part never applied, +inf) and, at its tick,
        ``coverage_margin_t_s``, ``coverage_depth_m`` (δ*), ``coverage_tolerance_in_force_m``,
        ``coverage_tolerance_sound_m``, ``coverage_trusted`` (the layer's own seen flag)."""
        w = self.worst
        keys = ("coverage_margin_m", "coverage_margin_t_s", "coverage_depth_m", "coverage_tolerance_in_force_m",
                "coverage_tolerance_sound_m")
        if w is None:
            return {**{k: None for k in keys}, "coverage_trusted": None}
        return {**{k: _finite(v) for k, v in zip(keys, w[:5])}, "coverage_trusted": w[5]}


def _finite(x: float) -> float | None:
    return round(float(x), 6) if math.isfinite(x) else None
