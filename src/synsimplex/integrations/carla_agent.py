"""A CARLA leaderboard-style agent that puts the Synergistic Simplex safety layer around any agent.

Paper §Application to Autonomous Vehicles (the CARLA instantiation: an end-to-end ML agent such as
TransFuser++ as the ML layer, the verifiable LiDAR safety layer of Perception Simplex beside it,
lane estimates through the M2S link); docs/integrations.md "CARLA agent"; docs/design.md "Integrations".

:class:`SafetyShieldAgent` follows the leaderboard's ``AutonomousAgent`` protocol (``setup``,
``sensors``, ``run_step``, ``set_global_plan``, ``destroy``, ``__call__``) and wraps an *inner*
agent of the same protocol. Each ``run_step``:

1. runs the inner agent → its ``VehicleControl`` is the ML action a_M (an exception or ``None``
   counts as an ML fault: the safety layer brakes);
2. converts the leaderboard LiDAR array (CARLA's left-handed sensor frame, y to the right) to the
   right-handed sensor frame with :func:`synsimplex.lidar.io.from_carla_buffer`;
3. joins partial sweeps (at 20 FPS a 10 Hz LiDAR delivers half a turn per tick) with
   :class:`SweepJoiner`, which moves the older halves by the ego's own motion (speedometer +
   IMU yaw rate) and refuses to emit a frame whose azimuth coverage has gaps (fail-safe: the
   safety layer brakes once its frame deadline passes without a frame);
4. feeds the frame, the dead-reckoned ego state and the inner agent's optional exposed outputs
   (M2S: detections, lanes, plan; S2M: a replanning hook) to :class:`~synsimplex.safety.layer.SafetyLayer`;
5. maps the safety response to a ``VehicleControl``: emergency brake → ``brake=1, throttle=0``;
   throttle release → ``throttle=0`` (the inner agent's brake and steer kept); none → a_M unchanged.

Frames. CARLA's vehicle and sensor frames are left-handed (x forward, y right, z up) and CARLA's
``steer`` is positive to the right. The safety layer works in the right-handed ego frame of
``docs/interfaces.md`` (x forward, y left, origin on the ground under the LiDAR) with ``steer``
positive to the left; this module converts both ways (:func:`carla_vehicle_to_ego_xy`).

Optional hooks an inner agent may define (duck-typed; each may be absent):

* ``safety_detections() -> Sequence[DetectedObject | (N, 2) polygon]`` — ML obstacle detections in
  the ego frame (used for the coverage test; without them every verified obstacle counts as unseen);
* ``safety_lanes() -> LaneEstimate | None`` — ML lane boundaries in the ego frame (M2S zones);
* ``safety_plan() -> Plan | None`` — the ML plan (target speed, path) for the S2M verifier;
* ``safety_recompute(guardrails: Guardrails) -> VehicleControl | Proposal | None`` — replan under
  the S2M guardrails (Algorithm 1's ``recompute``); absent → the fallback is the emergency brake.

The ``carla`` Python package is optional (extra ``carla``): with it, :func:`make_vehicle_control`
returns ``carla.VehicleControl``; without it, the look-alike :class:`VehicleControl` (same fields)
so the agent can be driven and tested without a CARLA installation.

This module is the file the leaderboard loads (``--agent``; it calls :func:`get_entry_point`), so it
stays one small file that re-exports the agent; the parts live in
:mod:`synsimplex.integrations.carla_shield` (config, controls, sweeps, agent).
"""

from __future__ import annotations

from synsimplex.integrations.carla_shield.agent import SafetyShieldAgent, ShieldRecord
from synsimplex.integrations.carla_shield.config import ARCHITECTURES, CarlaAgentError, CarlaShieldConfig
from synsimplex.integrations.carla_shield.controls import (
    HAVE_CARLA,
    VehicleControl,
    carla_vehicle_to_ego_xy,
    control_from_carla,
    control_to_carla,
    make_vehicle_control,
    points_from_carla,
)
from synsimplex.integrations.carla_shield.sweeps import JoinResult, SweepJoiner, azimuth_coverage, transform_points_2d


def get_entry_point() -> str:
    """Leaderboard hook: the name of the agent class in this module."""
    return "SafetyShieldAgent"


__all__ = [
    "ARCHITECTURES",
    "CarlaAgentError",
    "CarlaShieldConfig",
    "HAVE_CARLA",
    "JoinResult",
    "SafetyShieldAgent",
    "ShieldRecord",
    "SweepJoiner",
    "VehicleControl",
    "azimuth_coverage",
    "carla_vehicle_to_ego_xy",
    "control_from_carla",
    "control_to_carla",
    "get_entry_point",
    "make_vehicle_control",
    "points_from_carla",
    "transform_points_2d",
]
