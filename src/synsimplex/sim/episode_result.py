"""What one closed-loop episode produced (docs/interfaces.md): :class:`EpisodeResult`, its flat
record for runs.csv and campaigns, and the names of the counted quantities (intervention levels,
Algorithm 1 branches, end reasons, trace columns), defined here once for the runner and the
metrics (paper §Evaluation Metrics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from synsimplex.sim.scenario_config import ScenarioInstance

INTERVENTION_LEVELS: tuple[str, ...] = ("none", "throttle_release", "brake", "speed_cap")
BRANCHES: tuple[str, ...] = ("accepted", "recomputed", "fallback")
END_REASONS: tuple[str, ...] = ("completed", "collision", "stopped", "passed", "timeout")
TRACE_FIELDS: tuple[str, ...] = (
    "t", "x", "y", "heading", "speed", "accel", "throttle", "brake", "steer", "level", "branch",
    "distance_to_obstacle", "lane", "ml_ok", "unseen", "critical", "speed_cap",
)


@dataclass
class EpisodeResult:
    """The outcome of one episode (docs/interfaces.md).

    Attributes:
        experiment, architecture, seed: what ran.
        collided, n_collisions: whether / how many obstacles the ego hit (c(τ) of the paper).
        completed: the route end was reached (τ = 1).
        time_s: simulated time at the end, s (the TC of a completed run).
        end_reason: ``completed`` | ``collision`` | ``stopped`` | ``passed`` | ``timeout``.
        interventions: control ticks per safety response level (``none``, ``throttle_release``,
            ``brake``) and ticks where the speed cap limited the command (``speed_cap``).
        branches: control ticks per Algorithm 1 branch (``accepted``, ``recomputed``, ``fallback``);
            all zero for ``ml``.
        params: the sampled values, v_max_safe and its terms, set-up names.
        trace: per-tick lists (:data:`TRACE_FIELDS`) or None.
        frames: rendered RGB frames (H, W, 3) or None.
        occurred: per level, whether it occurred at least once.
        ml_faults: ticks at which the ML layer raised or returned no Proposal.
        wall_s: wall-clock time of the episode, s.
        control_overridden: control ticks where the applied control differs from the ML layer's
            own (or the ML layer gave none): the safety layer's *real* overrides (issue 10.5),
            whatever its level or Algorithm 1 branch says; 0 for ``ml``.
        control_passed_through: control ticks where the ML layer's own control was applied.
        stop_gap_m: footprint distance from the ego to the nearest obstacle at the end, m (the
            stop gap of a ``stopped`` episode; inf without obstacles; ``None`` in the record then).
        max_speed_mps: the largest speed the ego drove, m/s (the initial speed and every tick end;
            the speed is monotone within a tick whenever the brake is not building up), the speed
            ``params["in_envelope"]`` is judged by (issue 18); NaN when not measured.
        timing_s: wall time by part, s: ``setup`` (scene, nominal record, layers), ``lidar``
            (ray casting), ``world`` (observe + step), ``mission``, ``safety``, ``trace``, ``render``.
    """

    experiment: str
    architecture: str
    seed: int
    collided: bool
    n_collisions: int
    completed: bool
    time_s: float
    end_reason: str
    interventions: dict[str, int]
    branches: dict[str, int]
    params: dict
    trace: dict[str, list] | None = None
    frames: list | None = None
    occurred: dict[str, bool] = field(default_factory=dict)
    ml_faults: int = 0
    wall_s: float = 0.0
    timing_s: dict[str, float] = field(default_factory=dict)
    control_overridden: int = 0
    control_passed_through: int = 0
    stop_gap_m: float = math.inf
    max_speed_mps: float = math.nan

    def to_record(self) -> dict:
        """Flat row for runs.csv / campaign records: the scalar fields, ``interventions_<level>``,
        ``occurred_<level>``, ``branches_<branch>`` and every scalar parameter as ``param_<name>``."""
        rec: dict[str, Any] = {
            "experiment": self.experiment,
            "architecture": self.architecture,
            "seed": self.seed,
            "collided": self.collided,
            "n_collisions": self.n_collisions,
            "completed": self.completed,
            "time_s": round(float(self.time_s), 6),
            "end_reason": self.end_reason,
            "ml_faults": self.ml_faults,
            "control_overridden": int(self.control_overridden),
            "control_passed_through": int(self.control_passed_through),
            "stop_gap_m": round(float(self.stop_gap_m), 6) if math.isfinite(self.stop_gap_m) else None,
            "max_speed_mps": round(float(self.max_speed_mps), 6) if math.isfinite(self.max_speed_mps) else None,
        }
        for level in INTERVENTION_LEVELS:
            rec[f"interventions_{level}"] = int(self.interventions.get(level, 0))
        for level in INTERVENTION_LEVELS:
            rec[f"occurred_{level}"] = bool(self.occurred.get(level, False))
        for branch in BRANCHES:
            rec[f"branches_{branch}"] = int(self.branches.get(branch, 0))
        for k, v in self.params.items():
            if isinstance(v, (bool, int, float, str)) or v is None:
                rec[f"param_{k}"] = v
        return rec



def episode_params(instance: ScenarioInstance, max_speed_driven_mps: float | None = None) -> dict:
    """Sampled values, v_max_safe (and its terms, flattened as ``v_max_<term>``) and set-up names.

    ``in_envelope`` is judged by the largest speed actually driven (``max_speed_driven_mps``,
    issue 18: a cruise-speed parameter above v_max_safe that the speed cap holds down is inside
    the envelope; an initial speed or a driven speed above it is not); without it (an episode
    not run yet) by the speed parameters. ``in_envelope_by_parameters`` keeps the latter."""
    sc = instance.scenario
    params: dict[str, Any] = dict(instance.values)
    params.update({
        "scenario": sc.name,
        "preset": sc.preset,
        "sensor": sc.lidar.sensor,
        "lidar_rate_hz": sc.rate_hz,
        "fault": sc.fault.type,
        "v_max_safe_mps": instance.v_max_safe_mps,  # computed (issue 11), never the user cap below
        "speed_cap_mps": instance.user_speed_cap_mps,
        "sensor_healthy": instance.sensor_healthy,
        "in_envelope": (instance.in_envelope if max_speed_driven_mps is None
                        else instance.in_envelope_at(float(max_speed_driven_mps))),
        "in_envelope_by_parameters": instance.in_envelope,
        "max_speed_driven_mps": None if max_speed_driven_mps is None else round(float(max_speed_driven_mps), 6),
        "cruise_exceeds_v_max_safe": instance.cruise_speed_mps > instance.v_max_safe_mps,
    })
    for k, v in instance.v_max_terms.items():
        if isinstance(v, dict):
            for kk, vv in v.items():
                params[f"v_max_{k}_{kk}"] = vv
        else:
            params[f"v_max_{k}"] = v
    return params

