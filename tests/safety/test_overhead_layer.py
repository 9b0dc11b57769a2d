"""The safety layer ignores only parts *proven* above the ego's swept volume (issue 12 item 2;
lidar/overhead.py): a sign board hanging high over the lane 40 m ahead, a building 20 m behind it
(the beam below the board must return from beyond it: over open sky nothing is proven), is not
tracked and the layer does not brake for it; the same board hanging lower — its lowest return still above ego height +
clearance, its underside between two beams below it — stays an obstacle and the layer brakes.
The mutant (overhead_clearance_m=None, the rule off) brakes for the high board too, which shows
that the first case is decided by the rule, not by a miss of the detector."""

from __future__ import annotations

import numpy as np

from synsimplex.lidar.raycast import ground_box, simulate_range_image
from synsimplex.lidar.sensors import get_sensor
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import ego_state, proposal, straight_plan

SPEC = get_sensor("hdl64")
H = SPEC.mount_height_m
X_SIGN, LENGTH = 40.0, 0.2  # m: a thin board across the lane
WALL = ground_box(H, 60.0, 0.0, 2.0, 30.0, 12.0)  # a building front 60 m ahead


def _step(underside_m: float, **cfg):
    board = ground_box(H, X_SIGN, 0.0, LENGTH, 3.0, 0.8, gap_m=underside_m)
    layer = SafetyLayer(SPEC, SafetyConfig(h_min_m=None, **cfg), clock=None)
    # 22 m/s: a board 40 m ahead is inside the braking zone (D_b ≈ 43 m), the building 60 m ahead is not
    return layer.step(0.0, simulate_range_image(SPEC, [board, WALL]), ego_state(22.0), proposal(plan=straight_plan(22.0)))


def _near_board(step) -> list:
    return [o for o in step.verified_obstacles if abs(o.distance_m - (X_SIGN - LENGTH / 2)) < 0.3]


def test_high_board_is_outside_the_swept_volume():
    out = _step(2.8)  # underside 2.8 m >= ego 2.0 m + 0.5 m clearance, proven by the beam below
    assert not _near_board(out) and out.level == "none", out.reason


def test_rule_off_mutant_brakes_for_the_high_board():
    out = _step(2.8, overhead_clearance_m=None)
    assert _near_board(out) and out.level == "brake", out.reason


def test_board_just_too_low_is_kept_and_braked_for():
    """Underside 2 cm above a descending beam that lies below the required 2.5 m, so the lowest
    return (the next beam up) can sit above 2.5 m while the underside is below it: not proven."""
    rho = X_SIGN - LENGTH / 2
    heights = H + rho * np.tan(np.asarray(SPEC.beam_inclinations_rad))
    below = heights[heights < 2.5]
    underside = float(below.max() + 0.02)
    assert underside < 2.5
    out = _step(underside)
    assert _near_board(out) and out.level == "brake", out.reason
