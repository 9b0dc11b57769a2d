"""``info["shield"]`` of each ``step`` (docs/integrations.md "What info["shield"] holds"): the
strongest response of the policy period, Algorithm 1's branch, whether the action changed, the
interventions, the verified obstacles. A mixin of the shield plus the per-frame record.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry import Point

from synsimplex.safety.zones import LEVEL_RANK

_BRANCH_RANK = {"accepted": 0, "recomputed": 1, "fallback": 2}


@dataclass(frozen=True)
class FrameRecord:
    """What the shield did in one simulation frame.

    Attributes:
        level, branch, interventions, reason, fault: the safety layer's decision (SafetyStep).
        modified: the executed (acceleration, steering) differs from what the policy's command
            gives — both after the no-reverse clamp at standstill, which is not an intervention.
    """

    level: str
    branch: str
    modified: bool
    interventions: tuple[str, ...]
    reason: str
    fault: str | None


class InfoMixin:
    """``info["shield"]`` of :class:`~synsimplex.integrations.gym_shield.SynergisticSimplexShield`."""

    def _empty_info(self) -> dict[str, Any]:
        return {
            "level": "none",
            "branch": "accepted",
            "modified": False,
            "action": None,
            "effective_action": None,
            "interventions": {"throttle_release": 0, "brake": 0, "speed_cap": 0},
            "frames": 0,
            "obstacles": [],
            "speed_cap_mps": float(self.safety.speed_cap_mps),
            "reason": "",
            "fault": None,
        }

    def _policy_step_info(self, action: Any) -> dict[str, Any]:
        out = self._empty_info()
        frames = self._frames
        if frames:
            worst = max(frames, key=lambda r: (LEVEL_RANK[r.level], _BRANCH_RANK[r.branch]))
            out["level"] = worst.level
            out["branch"] = max((r.branch for r in frames), key=_BRANCH_RANK.__getitem__)
            out["reason"] = worst.reason
            out["fault"] = next((r.fault for r in frames if r.fault), None)
            for r in frames:
                for kind in r.interventions:
                    out["interventions"][kind] = out["interventions"].get(kind, 0) + 1
        out["frames"] = len(frames)
        changed = any(r.modified for r in frames)
        if self._kind == "discrete":
            out["action"] = self._action_name
            out["effective_action"] = self._recomputed_meta or self._meta_override or self._action_name
            changed = changed or out["effective_action"] != out["action"]
        else:
            out["action"] = [float(a) for a in np.asarray(action, dtype=np.float64).ravel()]
        # "modified" = the action changed (issue 13): not when level is none and only the
        # standstill clamp or an unchanged meta-action is involved
        out["modified"] = changed
        if self.last_step is not None:
            out["obstacles"] = [_obstacle_info(o) for o in self.last_step.verified_obstacles]
            out["speed_cap_mps"] = float(self.last_step.speed_cap_mps)
        return out


def _obstacle_info(o: Any) -> dict[str, Any]:
    """JSON-ready view of a verified obstacle (ego frame)."""
    from shapely.ops import nearest_points

    p = nearest_points(o.footprint, Point(0.0, 0.0))[0]
    c = o.footprint.centroid
    return {
        "closest_xy_m": [float(p.x), float(p.y)],
        "centroid_xy_m": [float(c.x), float(c.y)],
        "distance_m": float(o.distance_m),
        "height_m": float(o.height_m),
        "n_points": int(o.n_points),
        "seen": bool(o.seen),
        "zone": int(o.zone),
        "critical": bool(o.critical),
    }


