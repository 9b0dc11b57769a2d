"""d_det and v_max_safe per sensor preset for the obstacle classes of interest (issue 18;
docs/detectability.md "Obstacle model"): a car (1.8 m wide, h_min 1.0 m) and a pedestrian-sized
target (0.5 m wide, 1.5 m tall), on the flat plane and on the default graded road, with the safety
layer's latency chain and brake profile (SafetyConfig defaults, front overhang 2.4 m). Measured,
not typed: the docs table is this module's output.

Run: ``python -m synsimplex.experiments.obstacle_classes [--json] [--sensor NAME ...]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass

from synsimplex.lidar.detectability import DetectabilityError, RoadModel
from synsimplex.lidar.sensors import get_sensor, preset_names
from synsimplex.safety.config import SafetyConfig
from synsimplex.safety.envelope import speed_cap

FRONT_OVERHANG_M = 2.4


@dataclass(frozen=True)
class ObstacleClass:
    """A target: name, face width (m), top height above the road (m)."""

    name: str
    width_m: float
    height_m: float


CLASSES = (ObstacleClass("car", 1.8, 1.0), ObstacleClass("pedestrian", 0.5, 1.5))


def guarantee(sensor: str, target: ObstacleClass, road: RoadModel, cfg: SafetyConfig | None = None) -> dict:
    """{"d_det_m", "x_min_m", "v_max_safe_mps"} of ``target`` on ``road`` (v None where the sensor
    gives no positive v_max_safe)."""
    cfg = SafetyConfig() if cfg is None else cfg
    spec = get_sensor(sensor)
    try:
        s = speed_cap(spec, target.height_m, cfg.a_brake_mps2, cfg.latency_s(spec), front_overhang_m=FRONT_OVERHANG_M,
                      ramp_s=cfg.brake_ramp_s, latency_terms=cfg.latency_terms(spec), width_m=target.width_m,
                      road=road)
    except DetectabilityError:
        from synsimplex.lidar.detectability import detection_range

        x0, d = detection_range(spec, target.height_m, width_m=target.width_m, road=road)
        return {"d_det_m": d, "x_min_m": x0, "v_max_safe_mps": None}
    return {"d_det_m": s.terms["d_det_m"], "x_min_m": s.terms["x_min_m"], "v_max_safe_mps": s.v_max_mps}


def table(sensors: list[str]) -> list[dict]:
    """One record per sensor × class with the flat and the graded guarantee."""
    out = []
    for name in sensors:
        for target in CLASSES:
            out.append({"sensor": name, "class": target.name, "width_m": target.width_m, "height_m": target.height_m,
                        "flat": guarantee(name, target, RoadModel.flat()), "graded": guarantee(name, target, RoadModel())})
    return out


def _cell(g: dict) -> str:
    v = g["v_max_safe_mps"]
    d = g["d_det_m"]
    d_txt = f"{d:.1f}" if math.isfinite(d) and d > g["x_min_m"] else "—"
    return f"{d_txt} m / " + ("—" if v is None else f"{v:.2f} m/s")


def markdown(rows: list[dict]) -> str:
    """The docs/detectability.md table: d_det / v_max_safe, flat → graded."""
    lines = ["| sensor | car 1.8 m × 1.0 m, flat | car, graded | pedestrian 0.5 m × 1.5 m, flat | pedestrian, graded |",
             "|---|---|---|---|---|"]
    by = {(r["sensor"], r["class"]): r for r in rows}
    for name in dict.fromkeys(r["sensor"] for r in rows):
        car, ped = by[(name, "car")], by[(name, "pedestrian")]
        lines.append(f"| {name} | {_cell(car['flat'])} | {_cell(car['graded'])} | {_cell(ped['flat'])} | "
                     f"{_cell(ped['graded'])} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m synsimplex.experiments.obstacle_classes", description=__doc__.split("\n")[0])
    p.add_argument("--sensor", action="append", default=None, help="preset (repeatable; default every preset)")
    p.add_argument("--json", action="store_true", help="print JSON records instead of the table")
    args = p.parse_args(argv)
    sensors = args.sensor or preset_names()
    bad = [s for s in sensors if s not in preset_names()]
    if bad:
        print(f"error: --sensor {bad[0]!r} is not a preset ({', '.join(preset_names())})", file=sys.stderr)
        return 2
    rows = table(sensors)
    print(json.dumps(rows, indent=1) if args.json else markdown(rows))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
