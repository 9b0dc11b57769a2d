"""The boundary campaign's report (issue 10.6 / 18; docs/experiments.md "Boundary falsification"):
where collisions start and how far each stop lies above the floor (``summary.json`` "boundary")."""

from __future__ import annotations

import math
from typing import Any, Mapping


#: the floor a stop gap must stay above, m: the ego's front bumper touching the obstacle's rear face
STOP_GAP_FLOOR_M = 0.0
#: up to this many stopped episodes, :func:`tightness` lists every stop gap draw by draw
LISTED_STOP_GAPS = 200


def tightness(records: list[Mapping[str, Any]]) -> dict[str, Any]:
    """Where the collisions start (issue 10.6): per architecture, the smallest speed ratio
    v / v_max_safe and the largest height deficit h_min − h (m) among the collisions, and the stop
    gaps (m, distance left at standstill) of the stopped episodes as quantiles; with at most
    :data:`LISTED_STOP_GAPS` of them also every gap above the floor :data:`STOP_GAP_FLOOR_M`, draw
    by draw (``stop_gaps_m``: draw, sensor, rate, v / v_max_safe, gap − floor; issue 18's
    exact-budget report)."""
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
            "stop_gap_floor_m": STOP_GAP_FLOOR_M,
        }
        stopped = sorted((r for r in rows if r.get("end_reason") == "stopped" and isinstance(r.get("stop_gap_m"), (int, float))
                          and math.isfinite(r["stop_gap_m"])), key=lambda r: float(r["stop_gap_m"]))
        if 0 < len(stopped) <= LISTED_STOP_GAPS:
            out[arch]["stop_gaps_m"] = [
                {"draw": r.get("draw"), "sensor": r.get("param_sensor"), "rate_hz": r.get("param_lidar_rate_hz"),
                 "speed_ratio": None if _ratio(r) is None else round(_ratio(r), 5),
                 "above_floor_m": round(float(r["stop_gap_m"]) - STOP_GAP_FLOOR_M, 4)} for r in stopped]
    return out


def _ratio(r: Mapping[str, Any]) -> float | None:
    v, vmax = r.get("param_cruise_speed_mps"), r.get("param_v_max_safe_envelope_mps", r.get("param_v_max_safe_mps"))
    return float(v) / float(vmax) if isinstance(v, (int, float)) and isinstance(vmax, (int, float)) and vmax > 0 else None


def _deficit(r: Mapping[str, Any]) -> float | None:
    # the envelope's h_min (a mutant may move the layer's), else the layer's
    h, h_min = r.get("param_obstacle0_height_m"), r.get("param_h_min_envelope_m", r.get("param_v_max_h_min_m"))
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


__all__ = ["LISTED_STOP_GAPS", "STOP_GAP_FLOOR_M", "tightness"]
