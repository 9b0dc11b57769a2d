"""Where a scenario's obstacles go (docs/simulator.md "Scenario files"): the checks that every
obstacle a distribution can produce stays on the road and before the route end, and the
placement of a drawn obstacle in the world frame (from the ego's front bumper, by lane and
lateral offset or inner-edge offset).
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from synsimplex.sim.distributions import Choice, draw, support
from synsimplex.sim.scenario_sections import EgoConfig, ObstacleConfig, RoadConfig
from synsimplex.sim.world_config import OBSTACLE_KINDS, ObstacleSpec


class RoadAndEgo(Protocol):
    """What placement reads of a scenario: its road and ego sections. A ``scenario_config.ScenarioConfig``
    is one; named by this protocol, not imported, because that module imports this one."""

    @property
    def road(self) -> RoadConfig: ...

    @property
    def ego(self) -> EgoConfig: ...


def _static_or_moving_away(o: ObstacleSpec) -> bool:
    """Parked, or moving straight along the road away from the ego (vx >= 0, no lateral motion):
    the motion the static-obstacle guarantee still covers (paper §Application, "Static Obstacles")."""
    vx, vy = o.velocity_xy()
    return vx >= 0.0 and abs(vy) <= 1e-9


def _obstacle_size(ob: ObstacleConfig, kind: str) -> tuple[float, float, float]:
    length, width, height = OBSTACLE_KINDS[kind]
    return (ob.length_m or length, ob.width_m or width, ob.height_m or height)


def _lateral_center_range(sc: RoadAndEgo, ob: ObstacleConfig, lane: int, width: float) -> tuple[float, float, str]:
    """World-y range of the obstacle centre over the lateral distribution's support."""
    w = sc.road.lane_width_m
    center = -lane * w
    if ob.inner_edge_offset_m is not None:
        lo, hi = support(ob.inner_edge_offset_m)
        ego = sc.ego.lane
        if lane > ego:  # right of the ego: the shared boundary is the lane's left edge
            edge = center + 0.5 * w
            return edge - hi - 0.5 * width, edge - lo - 0.5 * width, "inner_edge_offset_m"
        edge = center - 0.5 * w
        return edge + lo + 0.5 * width, edge + hi + 0.5 * width, "inner_edge_offset_m"
    lo, hi = support(ob.lateral_offset_m if ob.lateral_offset_m is not None else 0.0)
    return center + lo, center + hi, "lateral_offset_m"


def _check_obstacle(sc: RoadAndEgo, i: int, ob: ObstacleConfig) -> None:
    where = f"obstacles.{i}"
    lane = sc.ego.lane if ob.lane is None else ob.lane
    if lane >= sc.road.n_lanes:
        raise ValueError(f"{where}.lane {lane} is off the road (road.n_lanes = {sc.road.n_lanes})")
    if ob.inner_edge_offset_m is not None and lane == sc.ego.lane:
        raise ValueError(f"{where}.inner_edge_offset_m needs an obstacle lane other than the ego lane ({sc.ego.lane}); use lateral_offset_m")
    kinds = ob.kind.values if isinstance(ob.kind, Choice) else (ob.kind,)
    road_left = 0.5 * sc.road.lane_width_m
    road_right = road_left - sc.road.n_lanes * sc.road.lane_width_m
    for kind in kinds:
        length, width, _ = _obstacle_size(ob, kind)
        lo, hi, fname = _lateral_center_range(sc, ob, lane, width)
        if hi + 0.5 * width > road_left + 1e-9 or lo - 0.5 * width < road_right - 1e-9:
            raise ValueError(
                f"{where}.{fname}: a {kind} ({width} m wide) would be placed off the road: its footprint spans "
                f"y in [{lo - 0.5 * width:.2f}, {hi + 0.5 * width:.2f}] m, the road y in [{road_right:.2f}, {road_left:.2f}] m"
            )
        _, d_hi = support(ob.distance_m)
        if d_hi + length > sc.road.route_length_m:
            raise ValueError(
                f"{where}.distance_m can be {d_hi!r} m: a {kind} would end beyond the route "
                f"(road.route_length_m = {sc.road.route_length_m!r} m)"
            )
    y_lo, y_hi = support(ob.yaw_rad)
    if max(abs(y_lo), abs(y_hi)) > math.pi / 2:
        raise ValueError(f"{where}.yaw_rad must stay within ±pi/2, got support ({y_lo}, {y_hi})")


def _place(sc: RoadAndEgo, ob: ObstacleConfig, rng: np.random.Generator, overhang: float, *,
           object_id: int) -> tuple[ObstacleSpec, dict]:
    kind = str(draw(ob.kind, rng)) if isinstance(ob.kind, Choice) else ob.kind
    length, width, height = _obstacle_size(ob, kind)
    lane = sc.ego.lane if ob.lane is None else ob.lane
    distance = float(draw(ob.distance_m, rng))
    w = sc.road.lane_width_m
    center = -lane * w
    drawn: dict[str, Any] = {"kind": kind, "lane": lane, "distance_m": distance, "height_m": height}
    if ob.inner_edge_offset_m is not None:
        off = float(draw(ob.inner_edge_offset_m, rng))
        if lane > sc.ego.lane:
            y = center + 0.5 * w - off - 0.5 * width
        else:
            y = center - 0.5 * w + off + 0.5 * width
        drawn["inner_edge_offset_m"] = off
        drawn["encroaches"] = off < 0.0
    else:
        off = float(draw(ob.lateral_offset_m, rng)) if ob.lateral_offset_m is not None else 0.0
        y = center + off
        drawn["lateral_offset_m"] = off
    yaw = float(draw(ob.yaw_rad, rng))
    x = overhang + distance + 0.5 * length  # ego reference point at x = 0
    drawn.update({"x_m": x, "y_m": y, "yaw_rad": yaw})
    # drawn after everything else (constants draw nothing): parked scenes sample exactly as before
    speed = float(draw(ob.speed_mps, rng))
    heading = None if ob.heading_rad is None else float(draw(ob.heading_rad, rng))
    if speed > 0.0:
        drawn.update({"speed_mps": speed, "heading_rad": yaw if heading is None else heading})
    if ob.reveal_distance_m is not None:
        drawn["reveal_distance_m"] = float(ob.reveal_distance_m)
    return ObstacleSpec(x, y, length, width, height, yaw, kind, object_id, speed_mps=speed, heading_rad=heading,
                        reveal_distance_m=ob.reveal_distance_m), drawn
