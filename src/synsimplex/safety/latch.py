"""Latched emergency brake (issue 10; docs/safety.md "Latched emergency brake").

PS re-decides every tick, so once braking has shrunk D_b(v) below the remaining gap the override
ends, the ML layer throttles again, and the car pulses towards the obstacle. The paper's braking
"halts progress once the vehicle enters the braking zone". Once the layer brakes for an uncovered
critical obstacle, :class:`BrakeLatch` holds the brake until

* standstill (speed ≤ ``standstill_mps``), or
* the latched obstacle has been verifiably outside the braking zone *of the speed at which the
  latch engaged* (so the zone does not shrink as the car slows) for ``clear_frames`` consecutive
  healthy, in-domain LiDAR frames (the sensor-health monitor passed them: lidar/health; a frame
  it could not judge does not count and restarts the count): in each such frame either a verified
  obstacle overlapping the latched footprint is found and none of them is within that zone, or
  none is found although the latched footprint lies where the detector guarantees detection —
  between x_min and d_det of the detectability analysis — and the latched obstacle was at least
  h_min high (issue 18 item 11: a vanished obstacle the detector need not see is not "clear").

The latched footprints are kept in the world frame (static-obstacle assumption, as between
frames) and refreshed from the matching verified obstacles of each frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import shapely
from shapely.geometry import Polygon

from synsimplex.safety.interface import EgoState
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
        heights_m: height of each latched obstacle above the ground, m (nan = unknown).
    """

    clear_frames: int
    standstill_mps: float
    footprints_world: tuple[Polygon, ...] = ()
    v_latch_mps: float = 0.0
    frames_clear: int = 0
    heights_m: tuple[float, ...] = ()  # the latched obstacles' heights above the ground (nan: unknown)

    @property
    def active(self) -> bool:
        """The brake is latched."""
        return bool(self.footprints_world)

    def engage(self, footprints: Sequence[Polygon], ego: EgoState, heights_m: Sequence[float] | None = None) -> None:
        """Latch on these obstacles (ego frame now; ``heights_m`` their heights above the ground,
        None = unknown); an active latch keeps its speed and adds them."""
        if self.clear_frames <= 0 or not footprints:
            return
        if not self.active:
            self.v_latch_mps, self.frames_clear, self.heights_m = float(ego.speed_mps), 0, ()
        world = relative_transform(tuple(footprints), _pose(ego), _WORLD)
        self.footprints_world = tuple(self.footprints_world) + tuple(world)
        hs = [math.nan] * len(footprints) if heights_m is None else [float(h) for h in heights_m]
        self.heights_m = tuple(self.heights_m) + tuple(hs)

    def release(self) -> None:
        """Forget the latch."""
        self.footprints_world, self.v_latch_mps, self.frames_clear, self.heights_m = (), 0.0, 0, ()

    def _vanished_outside(self, now: Sequence[Polygon], band: tuple[float | None, float | None],
                          h_min_m: float | None) -> bool:
        """A vanished latched obstacle counts as outside only where the detector guarantees to see
        it: every footprint within [x_min, d_det] and every latched height ≥ h_min."""
        lo, hi = band
        if lo is None or hi is None or h_min_m is None:
            return False
        if not all(h >= h_min_m for h in self.heights_m):  # (nan: unknown height, not ≥)
            return False
        origin = shapely.points(0.0, 0.0)
        return all(lo <= shapely.distance(f, origin) <= hi for f in now)

    def update(
        self,
        ego: EgoState,
        new_frame: bool,
        verified: Sequence[TrackedObstacle],
        in_zone: Callable[[TrackedObstacle, float], bool],
        guaranteed_from_m: float | None,
        guaranteed_to_m: float | None = None,
        frame_in_domain: bool = False,
        h_min_m: float | None = None,
    ) -> str | None:
        """Advance the latch at one tick; returns the release reason when it releases, else None.

        ``in_zone(obstacle, v)``: the obstacle is ahead and within the braking zone D_b(v);
        ``guaranteed_from_m`` / ``guaranteed_to_m``: the band (m) in which the detector guarantees
        detection of obstacles ≥ ``h_min_m`` (x_min, d_det; None = unknown: a vanished obstacle
        never counts as outside); ``frame_in_domain``: the new frame passed the sensor-health
        monitor (a frame it could not judge never counts as clear)."""
        if not self.active:
            return None
        if float(ego.speed_mps) <= self.standstill_mps:
            self.release()
            return f"latched brake released at standstill ({float(ego.speed_mps):.2f} m/s)"
        if not new_frame:
            return None
        if not frame_in_domain:
            self.frames_clear = 0
            return None
        now = relative_transform(self.footprints_world, _WORLD, _pose(ego))
        union = shapely.union_all(now)
        matches = [o for o in verified if o.footprint.distance(union) <= MATCH_DISTANCE_M]
        if matches:
            inside = any(in_zone(o, self.v_latch_mps) for o in matches)
            self.footprints_world = tuple(relative_transform(tuple(o.footprint for o in matches), _pose(ego), _WORLD))
        else:  # vanished: outside only where the detector would have seen it
            inside = not self._vanished_outside(now, (guaranteed_from_m, guaranteed_to_m), h_min_m)
        self.frames_clear = 0 if inside else self.frames_clear + 1
        if self.frames_clear >= self.clear_frames:
            n = self.frames_clear
            self.release()
            return f"latched brake released: obstacle outside the braking zone for {n} frame(s)"
        return None


__all__ = ["BrakeLatch", "MATCH_DISTANCE_M"]
