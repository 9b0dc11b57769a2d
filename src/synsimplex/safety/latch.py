"""Latched emergency brake (issue 10; docs/safety.md "Latched emergency brake").

PS re-decides every tick, so once braking has shrunk D_b(v) below the remaining gap the override
ends, the ML layer throttles again, and the car pulses towards the obstacle. The paper's braking
"halts progress once the vehicle enters the braking zone". Once the layer brakes for an uncovered
critical obstacle, :class:`BrakeLatch` holds the brake until

* standstill (speed ≤ ``standstill_mps``), or
* the latched obstacle has been verifiably outside the braking zone *of the speed at which the
  latch engaged* (so the zone does not shrink as the car slows) for ``clear_frames`` consecutive
  healthy LiDAR frames: in each such frame either a verified obstacle overlapping the latched
  footprint is found and none of them is within that zone, or none is found although the latched
  footprint lies where the detector guarantees detection (≥ x_min of the detectability analysis).

The latched footprints are kept in the world frame (static-obstacle assumption, as between
frames) and refreshed from the matching verified obstacles of each frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import shapely
from shapely.geometry import Polygon

from synsimplex.mission.types import EgoState
from synsimplex.safety.tracking import TrackedObstacle, relative_transform

_WORLD = (0.0, 0.0, 0.0)
#: a verified obstacle within this distance (m) of a latched footprint is the same obstacle
MATCH_DISTANCE_M = 0.5


def _pose(ego: EgoState) -> tuple[float, float, float]:
    return (float(ego.x_m), float(ego.y_m), float(ego.heading_rad))


@dataclass
class BrakeLatch:
    """State of the latched emergency brake (module docstring).

    Attributes:
        clear_frames: consecutive frames outside the zone that release the latch (0 = no latch).
        standstill_mps: at or below this speed the latch releases, m/s.
        footprints_world: the latched obstacles' footprints, world frame (empty = not latched).
        v_latch_mps: ego speed when the latch engaged, m/s (fixes the zone).
        frames_clear: consecutive healthy frames with the obstacle outside that zone so far.
    """

    clear_frames: int
    standstill_mps: float
    footprints_world: tuple[Polygon, ...] = ()
    v_latch_mps: float = 0.0
    frames_clear: int = 0

    @property
    def active(self) -> bool:
        """The brake is latched."""
        return bool(self.footprints_world)

    def engage(self, footprints: Sequence[Polygon], ego: EgoState) -> None:
        """Latch on these obstacles (ego frame now); an active latch keeps its speed and adds them."""
        if self.clear_frames <= 0 or not footprints:
            return
        if not self.active:
            self.v_latch_mps, self.frames_clear = float(ego.speed_mps), 0
        world = relative_transform(tuple(footprints), _pose(ego), _WORLD)
        self.footprints_world = tuple(self.footprints_world) + tuple(world)

    def release(self) -> None:
        """Forget the latch."""
        self.footprints_world, self.v_latch_mps, self.frames_clear = (), 0.0, 0

    def update(
        self,
        ego: EgoState,
        new_frame: bool,
        verified: Sequence[TrackedObstacle],
        in_zone: Callable[[TrackedObstacle, float], bool],
        guaranteed_from_m: float | None,
    ) -> str | None:
        """Advance the latch at one tick; returns the release reason when it releases, else None.

        ``in_zone(obstacle, v)``: the obstacle is ahead and within the braking zone D_b(v);
        ``guaranteed_from_m``: the distance (m) from which the detector guarantees detection
        (None = unknown: a vanished obstacle never counts as outside)."""
        if not self.active:
            return None
        if float(ego.speed_mps) <= self.standstill_mps:
            self.release()
            return f"latched brake released at standstill ({float(ego.speed_mps):.2f} m/s)"
        if not new_frame:
            return None
        now = relative_transform(self.footprints_world, _WORLD, _pose(ego))
        union = shapely.union_all(now)
        matches = [o for o in verified if o.footprint.distance(union) <= MATCH_DISTANCE_M]
        if matches:
            inside = any(in_zone(o, self.v_latch_mps) for o in matches)
            self.footprints_world = tuple(relative_transform(tuple(o.footprint for o in matches), _pose(ego), _WORLD))
        else:  # vanished: outside only where the detector would have seen it
            inside = guaranteed_from_m is None or any(
                shapely.distance(f, shapely.points(0.0, 0.0)) < guaranteed_from_m for f in now)
        self.frames_clear = 0 if inside else self.frames_clear + 1
        if self.frames_clear >= self.clear_frames:
            n = self.frames_clear
            self.release()
            return f"latched brake released: obstacle outside the braking zone for {n} frame(s)"
        return None


__all__ = ["BrakeLatch", "MATCH_DISTANCE_M"]
