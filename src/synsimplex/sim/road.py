"""The closed-loop world's straight road on highway-env and the checks of the ego's start
(docs/design.md "Closed loop and experiments"); :class:`synsimplex.sim.world.World` builds its
road with them. World frame and highway-env frame as in :mod:`synsimplex.sim.world`.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork

from synsimplex.sim.world_config import WorldConfig, WorldError, _positive
from synsimplex.validation import check_integer


def _check_start(config: WorldConfig, ego_lane: int, initial_speed_mps: float) -> None:
    """WorldError unless the ego starts in a lane of the road at a speed in [0, max_speed_mps]."""
    check_integer("ego_lane", ego_lane, lo=0, hi=config.n_lanes - 1, error=WorldError)
    _positive("initial_speed_mps", initial_speed_mps, allow_zero=True)
    if initial_speed_mps > config.vehicle.max_speed_mps:
        raise WorldError(
            f"initial_speed_mps {initial_speed_mps!r} exceeds VehicleParams.max_speed_mps {config.vehicle.max_speed_mps!r}"
        )


def _straight_road(config: WorldConfig, start_x_m: float, seed: int) -> Road:
    """The straight road (as highway-env's ``RoadNetwork.straight_road_network``, with our lane
    width), from ``road_margin_m`` behind ``start_x_m`` to ``road_margin_m`` beyond the route end."""
    w, n = config.lane_width_m, config.n_lanes
    x0 = start_x_m - config.road_margin_m
    length = config.route_length_m + 2 * config.road_margin_m
    net = RoadNetwork()
    for lane in range(n):
        line_types = (
            LineType.CONTINUOUS_LINE if lane == 0 else LineType.STRIPED,
            LineType.CONTINUOUS_LINE if lane == n - 1 else LineType.NONE,
        )
        net.add_lane("0", "1", StraightLane([x0, lane * w], [x0 + length, lane * w], width=w, line_types=line_types,
                                            speed_limit=config.vehicle.max_speed_mps))
    return Road(network=net, np_random=np.random.RandomState(seed), record_history=False)
