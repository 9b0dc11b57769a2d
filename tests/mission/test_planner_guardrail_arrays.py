"""The planner under guardrails given as arrays (issue 19, dec8): ``Planner.replan`` reads
``Guardrails.keep_out_arrays``, and replans the same under ``Guardrails.of_arrays`` as under the
polylines of the same keep-outs (the oracle: the tuple form, which the planner read before), without
making the polylines. Mutant tried: the planner reading the arrays with x and y swapped (the replan assert fails)."""

from __future__ import annotations

import numpy as np

from synsimplex.mission.planner import Planner, PlannerConfig
from synsimplex.mission.types import Guardrails, as_polyline
from synsimplex.sim.world import ObstacleSpec, World, WorldConfig


def test_the_planner_replans_the_same_under_arrays_and_polylines():
    car = ObstacleSpec.of_kind("car", 60.0, -3.5)
    other = ObstacleSpec.of_kind("car", 45.0, 3.5, object_id=2)
    w = World(WorldConfig(), (car, other), ego_lane=1, initial_speed_mps=18.0)
    obs = w.observe()
    xy = [np.asarray(w.to_ego_frame(c.corners()), dtype=np.float64) for c in (car, other)]
    for cap in (18.3, 9.0):
        eager = Guardrails(keep_out=tuple(as_polyline(a) for a in xy), speed_cap_mps=cap)
        lazy = Guardrails.of_arrays(xy, cap)
        want = Planner(PlannerConfig(cruise_speed_mps=21.0)).replan(obs.ego, [], obs.lanes, eager)
        got = Planner(PlannerConfig(cruise_speed_mps=21.0)).replan(obs.ego, [], obs.lanes, lazy)
        assert want is not None and got == want
        free = Planner(PlannerConfig(cruise_speed_mps=21.0)).replan(obs.ego, [], obs.lanes, Guardrails(speed_cap_mps=cap))
        assert free != want  # (the keep-outs change the plan)
        assert "keep_out" not in vars(lazy)  # the planner read the arrays, not the polylines
