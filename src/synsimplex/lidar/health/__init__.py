"""LiDAR frame health and the per-beam conformance monitor (docs/safety.md "Sensor health").

``from synsimplex.lidar.health import frame_health, FrameHealth, corridor_cells`` keeps working:
:mod:`.frame` holds the verdict, :mod:`.corridor` the expected cells and must-hit beams,
:mod:`.kernels` the one-call-per-frame counting kernels, :mod:`.monitor` the per-sensor monitor
that calls them (``health_monitor``; ``frame_health`` looks it up by its arguments).
"""

from synsimplex.lidar.health.corridor import RANGE_USE, CorridorTable, corridor_cells, corridor_table
from synsimplex.lidar.health.frame import (
    DEFAULT_CORRIDOR_HALF_WIDTH_M,
    DEFAULT_MAX_BEAM_OFF_SHARE,
    DEFAULT_MAX_DARK_COLUMNS,
    DEFAULT_MIN_BEAM_SHARE,
    DEFAULT_MIN_VALID_SHARE,
    SENSOR_BOUND,
    BeamFault,
    FrameHealth,
    Verdict,
    monitored_road,
    noise_estimate_limit_m,
)
from synsimplex.lidar.health.monitor import FrameMonitor, frame_health, health_monitor

__all__ = [
    "DEFAULT_CORRIDOR_HALF_WIDTH_M", "DEFAULT_MAX_BEAM_OFF_SHARE", "DEFAULT_MAX_DARK_COLUMNS", "DEFAULT_MIN_BEAM_SHARE",
    "DEFAULT_MIN_VALID_SHARE", "RANGE_USE", "SENSOR_BOUND", "BeamFault", "CorridorTable", "FrameHealth", "FrameMonitor",
    "Verdict", "corridor_cells", "corridor_table", "frame_health", "health_monitor", "monitored_road",
    "noise_estimate_limit_m",
]
