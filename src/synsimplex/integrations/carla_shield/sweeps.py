"""Joining CARLA's partial LiDAR sweeps into full 360° frames, never a frame with a blind sector
(docs/integrations.md "CARLA agent", "Sweeps"; paper Assumption "Static Obstacles" for the
motion compensation).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from synsimplex import libm
from synsimplex.integrations.carla_shield.config import CarlaAgentError
from synsimplex.lidar.io import PointCloud
from synsimplex.validation import check_integer


def transform_points_2d(xyz: np.ndarray, dx_m: float, dy_m: float, dyaw_rad: float) -> np.ndarray:
    """Express static points of an old sensor frame in a new one.

    The sensor moved by (dx, dy) and turned by dyaw (rad, + = left) between the frames, both
    given in the *old* frame; a static point p_old maps to R(−dyaw)·(p_old − t). z is unchanged
    (flat ground, no pitch/roll).
    """
    out = np.array(xyz, dtype=np.float64, copy=True)
    c, s = math.cos(dyaw_rad), math.sin(dyaw_rad)
    px = out[:, 0] - dx_m
    py = out[:, 1] - dy_m
    out[:, 0] = c * px + s * py
    out[:, 1] = -s * px + c * py
    return out.astype(np.float32)


def azimuth_coverage(xyz: np.ndarray, sector_deg: float = 10.0) -> np.ndarray:
    """Bool per azimuth sector of width ``sector_deg``: does the cloud have a return there?

    Sector k covers [k, k+1)·sector_deg of az = atan2(y, x) mod 360° (the range image's convention).
    Non-finite points are ignored.
    """
    n_sectors = int(math.ceil(360.0 / sector_deg - 1e-9))
    a = np.asarray(xyz, dtype=np.float64)
    finite = np.isfinite(a).all(axis=1)
    az = np.degrees(libm.atan2(a[finite, 1], a[finite, 0])) % 360.0
    idx = np.minimum((az / sector_deg).astype(np.int64), n_sectors - 1)
    covered = np.zeros(n_sectors, dtype=bool)
    covered[idx] = True
    return covered


@dataclass(frozen=True)
class JoinResult:
    """Outcome of :meth:`SweepJoiner.push`.

    Attributes:
        cloud: the joined full frame in the newest part's sensor frame, or ``None`` when no
            complete frame could be formed (``reason`` says why).
        coverage: fraction of azimuth sectors with returns in the joined parts (0..1).
        n_parts: number of parts joined.
        reason: ``"complete"``, ``"waiting"`` (not enough consecutive parts yet) or ``"gaps"``
            (the parts leave azimuth sectors without returns: wrong FPS/rotation, dropped ticks).
    """

    cloud: PointCloud | None
    coverage: float
    n_parts: int
    reason: str


class SweepJoiner:
    """Joins consecutive partial CARLA LiDAR sweeps into full 360° frames (sliding window).

    CARLA's ray-cast LiDAR emits, each simulator tick, the points of the azimuth range it swept
    during the tick: 360°·rotation_hz / fps (180° at the leaderboard's 20 FPS and 10 Hz). The
    joiner keeps the last ``parts_per_sweep`` parts, re-expresses the older ones in the newest
    part's sensor frame using the ego's motion between ticks (static world, paper Assumption
    "Static Obstacles"), and emits the union when (a) the parts come from consecutive ticks and
    (b) every azimuth sector holds a return. Otherwise it emits nothing (``cloud=None``) — never
    a frame with a blind sector, which the safety layer would read as "no obstacle there".
    """

    def __init__(self, parts_per_sweep: int, *, sector_deg: float = 10.0) -> None:
        parts_per_sweep = check_integer("parts_per_sweep", parts_per_sweep, lo=1, error=CarlaAgentError)
        if not (isinstance(sector_deg, (int, float)) and 0 < sector_deg <= 90):
            raise CarlaAgentError(f"sector_deg must be in (0, 90], got {sector_deg!r}")
        self.parts_per_sweep = parts_per_sweep
        self.sector_deg = float(sector_deg)
        self._parts: deque[tuple[int, PointCloud]] = deque(maxlen=parts_per_sweep)

    def reset(self) -> None:
        """Forget all stored parts."""
        self._parts.clear()

    def push(
        self,
        frame: int,
        part: PointCloud,
        motion: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> JoinResult:
        """Add the partial sweep of tick ``frame``; ``motion`` = (dx m, dy m, dyaw rad) of the
        sensor since the previous tick, in the previous tick's sensor frame (right-handed)."""
        frame = check_integer("frame (the tick number)", frame, error=CarlaAgentError)
        if len(motion) != 3 or not all(math.isfinite(float(m)) for m in motion):
            raise CarlaAgentError(f"motion must be three finite numbers (dx_m, dy_m, dyaw_rad), got {motion!r}")
        if self._parts and frame != self._parts[-1][0] + 1:
            # a skipped or repeated tick: the stored parts no longer tile one turn with this one
            self._parts.clear()
        if self._parts and any(float(m) != 0.0 for m in motion):
            dx, dy, dyaw = (float(m) for m in motion)
            moved = deque(maxlen=self.parts_per_sweep)
            for f, cloud in self._parts:
                moved.append((f, replace(cloud, xyz=transform_points_2d(cloud.xyz, dx, dy, dyaw))))
            self._parts = moved
        self._parts.append((frame, part))
        clouds = [c for _, c in self._parts]
        xyz = np.concatenate([c.xyz for c in clouds], axis=0)
        covered = azimuth_coverage(xyz, self.sector_deg)
        coverage = float(covered.mean())
        n = len(clouds)
        if n < self.parts_per_sweep:
            return JoinResult(None, coverage, n, "waiting")
        if not covered.all():
            return JoinResult(None, coverage, n, "gaps")
        intensity = None
        if all(c.intensity is not None for c in clouds):
            intensity = np.concatenate([c.intensity for c in clouds])
        ring = None
        if all(c.ring is not None for c in clouds) and len({c.ring_order for c in clouds}) == 1:
            ring = np.concatenate([c.ring for c in clouds])
        joined = PointCloud(
            xyz=xyz,
            intensity=intensity,
            ring=ring,
            ring_order=clouds[-1].ring_order,
            source=f"carla sweep frames {self._parts[0][0]}..{self._parts[-1][0]}",
        )
        return JoinResult(joined, coverage, n, "complete")

