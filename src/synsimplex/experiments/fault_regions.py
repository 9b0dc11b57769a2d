"""The fault-regions study: the paper's Venn figure of ML fault regions measured in closed loop
(paper §Application to AVs, "ML Layer to Safety Layer Communication", Fig. "ML fault regions";
Theorems 2 and 4; docs/beyond-the-paper.md).

Regions (the paper's numbering):

* **r1** — obstacle-detection fault only: the ML layer misses the obstacle (the paper's replay
  injection: obstacle-free nominal actions replayed with the obstacle present); lanes correct.
  Inside the guarantee: PS and SS must never collide.
* **r3** — lane-detection fault only: the ML layer detects the obstacle (a live reference stack,
  obstacle detector correct) but its lane estimate is wrong (:class:`LaneFault`).
* **r2** — both: the obstacle is missed (replay) *and* the lanes are wrong.

A lane fault is a rigid error of the lane estimate in the ego frame (:class:`LaneFault`):
``shift`` (all boundaries offset laterally by a fraction of the lane width), ``drift`` (the offset
grows linearly from an onset time up to a maximum) or ``heading`` (the boundaries rotated about the
ego, so the error grows with distance). It reaches the consumers named in ``channels``:

* ``"m2s"`` — the lanes the ML layer exposes (``Proposal.lanes``), i.e. the SS safety layer's zone
  classification (the fault graph's B → D_S edge, f3);
* ``"planner"`` — the ML planner's lane semantics: in which lane it believes each object is, so
  which object it follows or brakes for and whether a lane change is clear (the edge B → A, f1).

The ML layer's low-level lane keeping is *not* affected: its path stays on the true lane centre (as
a stack whose waypoints come from another head than its lane output, e.g. TransFuser++). A lane
fault that also drove the lane keeping would steer the ego off its lane or off the road, which the
simulator does not score (there is no road-edge collision) — that study would measure nothing.
The planner channel is realised exactly: planning with the faulty lanes T(L) and the true objects
O is the same as planning with the true lanes L and the objects T⁻¹(O) (T rigid), so the stack is
given T⁻¹ of its objects (and of the S2M keep-outs) and its path stays in the true geometry; the
detections it exposes are mapped back by T (they are correct: the obstacle is detected).

Scenes: ``examples/scenarios/region_exp1.yaml`` (in-lane parked vehicle) and ``region_exp2.yaml``
(near-lane parked vehicle), both with every premise of the guarantee true for the scene (LiDAR at
10 Hz, speeds ≤ v_max_safe, obstacles ≥ h_min and ≥ 1.8 m wide). Each (experiment, region,
lane-fault kind) cell runs the same seeds for every architecture (``ml``, ``ps``, ``ss-m2s``,
``ss``), so the architectures face identical scenes and identical faults. The tasks go through
:func:`synsimplex.experiments.campaign.run_many` (process pool, resumable).

Reported per cell and architecture: collisions k of n runs with the Wilson 95 % interval, RCR,
and whether the ordering PS ≤ SS ≤ ML of Theorem 4 holds for the measured collision counts.

Ablation ``ss-m2s-zones`` (region 2 only by default): SS(M2S) with the paper's lane zoning alone.
The project's safety layer also promotes a critical zone-2/3 obstacle to zone 1 when the ML plan
being verified sweeps it (``SafetyLayer._promote_entered``, docs/safety.md "Zones"); the ablation
switches that rule off (:class:`ZonesOnlySafetyLayer`) to measure what the lane fault does to the
zoning by itself. It is a measurement device, not an architecture to deploy.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from synsimplex.errors import Error
from synsimplex.architectures import LABELS
from synsimplex.experiments.campaign import EpisodeTask, finish_record, fingerprint, resolved_fingerprint
from synsimplex.mission.types import Guardrails, LaneEstimate, MissionLayer, Observation, Proposal

REGIONS: tuple[str, ...] = ("r1", "r2", "r3")
REGION_LABELS: dict[str, str] = {
    "r1": "region 1: obstacle-detection fault only",
    "r2": "region 2: lane + obstacle-detection faults",
    "r3": "region 3: lane-detection fault only",
}
LANE_FAULT_KINDS: tuple[str, ...] = ("shift", "drift", "heading")
LANE_CHANNELS: tuple[str, ...] = ("m2s", "planner")
#: the architectures of the study, in table order
STUDY_ARCHITECTURES: tuple[str, ...] = ("ml", "ps", "ss-m2s", "ss")
#: the zones-only ablation's label in records and tables (runs as ``ss-m2s`` with the promotion off)
ZONES_ONLY: str = "ss-m2s-zones"
#: experiment → scenario file (examples/scenarios/<name>.yaml)
REGION_SCENARIOS: dict[str, str] = {"exp1": "region_exp1", "exp2": "region_exp2"}


class StudyError(Error, ValueError):
    """Bad study input; the message names the field and the value."""


# ----------------------------------------------------------------------------------------------
# statistics
# ----------------------------------------------------------------------------------------------
def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (default 95 %, z = 1.96).

    Returns ``(low, high)`` in [0, 1]; ``(0.0, 1.0)`` when ``n == 0`` (nothing known).
    Raises :class:`StudyError` for k outside [0, n] or a non-positive z.
    """
    if isinstance(k, bool) or isinstance(n, bool) or not isinstance(k, (int, np.integer)) or not isinstance(n, (int, np.integer)):
        raise StudyError(f"wilson_interval needs integer counts, got k={k!r}, n={n!r}")
    if n < 0 or not 0 <= k <= max(n, 0):
        raise StudyError(f"wilson_interval needs 0 <= k <= n, got k={k!r}, n={n!r}")
    if not (isinstance(z, (int, float)) and math.isfinite(z) and z > 0):
        raise StudyError(f"wilson_interval needs z > 0, got {z!r}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    return max(0.0, centre - half) if k > 0 else 0.0, min(1.0, centre + half) if k < n else 1.0


def rate_cell(k: int, n: int) -> dict:
    """``{"k", "n", "rate", "ci95": [low, high]}`` of k events in n runs."""
    lo, hi = wilson_interval(int(k), int(n))
    return {"k": int(k), "n": int(n), "rate": (k / n) if n else None, "ci95": [round(lo, 4), round(hi, 4)]}


def ordering_check(collisions: Mapping[str, int], ss_arch: str = "ss") -> dict:
    """Does PS ≤ SS ≤ ML (Theorem 4) hold for measured collision counts (same n per architecture)?

    Args:
        collisions: architecture → number of runs that collided (``ml``, ``ps`` and ``ss_arch``).
        ss_arch: which SS variant to compare (``ss-m2s`` or ``ss``).

    Returns ``{"holds": bool | None, "ps_le_ss": bool, "ss_le_ml": bool, "chain": "0 ≤ 3 ≤ 30"}``;
    ``holds`` is None when an architecture is missing.
    """
    need = ("ps", ss_arch, "ml")
    if any(a not in collisions for a in need):
        return {"holds": None, "ps_le_ss": None, "ss_le_ml": None, "chain": "n/a"}
    ps, ss, ml = (int(collisions[a]) for a in need)
    a, b = ps <= ss, ss <= ml
    return {"holds": a and b, "ps_le_ss": a, "ss_le_ml": b, "chain": f"{ps} ≤ {ss} ≤ {ml}"}


# ----------------------------------------------------------------------------------------------
# lane faults
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LaneFault:
    """A rigid error T of the ML lane estimate in the ego frame (see the module docstring).

    Attributes:
        kind: ``shift`` | ``drift`` | ``heading``.
        offset_lanes: ``shift``: lateral offset of every boundary, in lane widths (+ = left);
            ``drift``: the offset it drifts to (signed), lane widths.
        rate_lanes_per_s: ``drift``: how fast the offset grows, lane widths per s (> 0).
        onset_s: the fault is absent before this time, s (``drift`` starts growing here).
        heading_deg: ``heading``: rotation of the boundaries about the ego, deg (+ = counter-clockwise,
            i.e. the lanes far ahead appear to the left).
        channels: consumers of the faulty lanes, a subset of :data:`LANE_CHANNELS`.
    """

    kind: str
    offset_lanes: float = 0.0
    rate_lanes_per_s: float = 0.0
    onset_s: float = 0.0
    heading_deg: float = 0.0
    channels: tuple[str, ...] = LANE_CHANNELS

    def __post_init__(self) -> None:
        if self.kind not in LANE_FAULT_KINDS:
            raise StudyError(f"LaneFault.kind must be one of {', '.join(LANE_FAULT_KINDS)}, got {self.kind!r}")
        for name in ("offset_lanes", "rate_lanes_per_s", "onset_s", "heading_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise StudyError(f"LaneFault.{name} must be a finite number, got {v!r}")
        if self.onset_s < 0:
            raise StudyError(f"LaneFault.onset_s must be >= 0, got {self.onset_s!r}")
        if self.kind == "drift" and self.rate_lanes_per_s <= 0:
            raise StudyError(f"LaneFault.rate_lanes_per_s must be > 0 for a drift, got {self.rate_lanes_per_s!r}")
        if abs(self.heading_deg) >= 45.0:
            raise StudyError(f"LaneFault.heading_deg must be within (-45, 45), got {self.heading_deg!r}")
        chans = tuple(self.channels)
        bad = [c for c in chans if c not in LANE_CHANNELS]
        if bad or not chans or len(set(chans)) != len(chans):
            raise StudyError(f"LaneFault.channels must be distinct values of {LANE_CHANNELS}, got {self.channels!r}")
        object.__setattr__(self, "channels", chans)

    # --- the transform T(t) ----------------------------------------------------------------
    def offset_m(self, t_s: float, lane_width_m: float) -> float:
        """Lateral offset of the faulty lanes at time ``t_s``, m (+ = left)."""
        if t_s < self.onset_s - 1e-12 or self.kind == "heading":
            return 0.0
        if self.kind == "shift":
            return self.offset_lanes * lane_width_m
        grown = self.rate_lanes_per_s * (t_s - self.onset_s)
        return math.copysign(min(grown, abs(self.offset_lanes)), self.offset_lanes) * lane_width_m

    def angle_rad(self, t_s: float) -> float:
        """Rotation of the faulty lanes about the ego at time ``t_s``, rad (+ = counter-clockwise)."""
        if self.kind != "heading" or t_s < self.onset_s - 1e-12:
            return 0.0
        return math.radians(self.heading_deg)

    def apply(self, points: np.ndarray, t_s: float, lane_width_m: float, *, inverse: bool = False) -> np.ndarray:
        """T (or T⁻¹) applied to (N, 2) ego-frame points, m: rotate about the ego by the angle,
        then shift laterally by the offset."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        a = self.angle_rad(t_s)
        dy = self.offset_m(t_s, lane_width_m)
        if a == 0.0 and dy == 0.0:
            return pts.copy()
        c, s = math.cos(a), math.sin(a)
        if inverse:
            q = pts - np.array([0.0, dy])
            return np.stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]], axis=1)
        rot = np.stack([c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]], axis=1)
        return rot + np.array([0.0, dy])

    def perturb(self, lanes: LaneEstimate, t_s: float, lane_width_m: float) -> LaneEstimate:
        """The faulty lane estimate T(lanes) at ``t_s`` (same ego-lane index)."""
        out = tuple(tuple(map(tuple, self.apply(np.asarray(b, dtype=np.float64), t_s, lane_width_m).tolist()))
                    for b in lanes.boundaries)
        return LaneEstimate(boundaries=out, ego_lane=lanes.ego_lane)

    def describe(self) -> str:
        """One line, e.g. ``shift +0.62 lane`` or ``drift -> -1.00 lane at 0.30 lane/s from 1.2 s``."""
        if self.kind == "shift":
            return f"shift {self.offset_lanes:+.2f} lane"
        if self.kind == "drift":
            return f"drift -> {self.offset_lanes:+.2f} lane at {self.rate_lanes_per_s:.2f} lane/s from {self.onset_s:.1f} s"
        return f"heading {self.heading_deg:+.1f} deg"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "LaneFault":
        known = {"kind", "offset_lanes", "rate_lanes_per_s", "onset_s", "heading_deg", "channels"}
        unknown = set(d) - known
        if unknown:
            raise StudyError(f"LaneFault: unknown field(s) {sorted(unknown)}")
        kw = dict(d)
        if "channels" in kw:
            kw["channels"] = tuple(kw["channels"])
        return cls(**kw)


@dataclass(frozen=True)
class LaneFaultModel:
    """How the study draws a lane fault of each kind for a seed (ranges fixed before any run).

    Attributes:
        shift_lanes: |offset| of a shift ~ U[low, high] lane widths; sign ± with probability 1/2.
        drift_rate_lanes_per_s: drift rate ~ U[low, high] lane widths per s.
        drift_max_lanes: |offset| a drift ends at, lane widths; sign ± with probability 1/2.
        drift_onset_s: drift onset ~ U[low, high] s.
        heading_deg: |rotation| ~ U[low, high] deg; sign ± with probability 1/2.
        channels: consumers of the faulty lanes (:data:`LANE_CHANNELS`).
    """

    shift_lanes: tuple[float, float] = (0.3, 0.9)
    drift_rate_lanes_per_s: tuple[float, float] = (0.1, 0.5)
    drift_max_lanes: float = 1.0
    drift_onset_s: tuple[float, float] = (0.0, 3.0)
    heading_deg: tuple[float, float] = (2.0, 8.0)
    channels: tuple[str, ...] = LANE_CHANNELS

    def __post_init__(self) -> None:
        for name in ("shift_lanes", "drift_rate_lanes_per_s", "drift_onset_s", "heading_deg"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or lo < 0:
                raise StudyError(f"LaneFaultModel.{name} must be 0 <= low <= high (finite), got {(lo, hi)!r}")
        if self.drift_rate_lanes_per_s[0] <= 0:
            raise StudyError(f"LaneFaultModel.drift_rate_lanes_per_s must be > 0, got {self.drift_rate_lanes_per_s!r}")
        if self.heading_deg[1] >= 45:
            raise StudyError(f"LaneFaultModel.heading_deg must stay below 45 deg, got {self.heading_deg!r}")
        if not (math.isfinite(self.drift_max_lanes) and self.drift_max_lanes > 0):
            raise StudyError(f"LaneFaultModel.drift_max_lanes must be > 0, got {self.drift_max_lanes!r}")
        LaneFault("shift", channels=self.channels)  # validates the channels

    def sample(self, kind: str, seed: int) -> LaneFault:
        """The lane fault of ``kind`` for episode ``seed`` (its own generator: the scene's draws
        do not change)."""
        if kind not in LANE_FAULT_KINDS:
            raise StudyError(f"lane fault kind must be one of {', '.join(LANE_FAULT_KINDS)}, got {kind!r}")
        rng = np.random.default_rng([int(seed), 0x1A7E, LANE_FAULT_KINDS.index(kind)])
        sign = 1.0 if rng.random() < 0.5 else -1.0
        if kind == "shift":
            return LaneFault("shift", offset_lanes=round(sign * rng.uniform(*self.shift_lanes), 4), channels=self.channels)
        if kind == "drift":
            rate = round(float(rng.uniform(*self.drift_rate_lanes_per_s)), 4)
            onset = round(float(rng.uniform(*self.drift_onset_s)), 3)
            return LaneFault("drift", offset_lanes=sign * self.drift_max_lanes, rate_lanes_per_s=rate, onset_s=onset,
                             channels=self.channels)
        return LaneFault("heading", heading_deg=round(sign * rng.uniform(*self.heading_deg), 3), channels=self.channels)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d


# ----------------------------------------------------------------------------------------------
# ML-layer wrappers
# ----------------------------------------------------------------------------------------------
def _map_polyline(fault: LaneFault, poly: Sequence, t_s: float, w: float, *, inverse: bool) -> tuple:
    pts = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    return tuple(map(tuple, fault.apply(pts, t_s, w, inverse=inverse).tolist()))


class FaultyLaneDetector:
    """A lane detector whose estimate is T(t) of the wrapped detector's (``detect(obs)``)."""

    def __init__(self, detector: Any, fault: LaneFault) -> None:
        self.detector = detector
        self.fault = fault

    def detect(self, observation: Observation) -> LaneEstimate:
        lanes = self.detector.detect(observation) if self.detector is not None else observation.lanes
        return self.fault.perturb(lanes, observation.t_s, observation.lane_width_m)


class LaneFaultStack:
    """An ML layer with a lane-detection fault (see the module docstring for the two channels).

    Args:
        stack: the wrapped ML layer (e.g. ``ReferenceStack``).
        fault: the lane fault.
    """

    def __init__(self, stack: MissionLayer, fault: LaneFault) -> None:
        self.stack = stack
        self.fault = fault

    def reset(self, seed: int | None = None) -> None:
        self.stack.reset(seed)

    def _believed(self, observation: Observation) -> Observation:
        """What the planner's faulty lane semantics amount to: the objects mapped by T⁻¹."""
        if "planner" not in self.fault.channels:
            return observation
        t, w = observation.t_s, observation.lane_width_m
        objects = tuple(replace(o, footprint=_map_polyline(self.fault, o.footprint, t, w, inverse=True))
                        for o in observation.objects)
        return replace(observation, objects=objects)

    def _expose(self, observation: Observation, proposal: Proposal) -> Proposal:
        t, w = observation.t_s, observation.lane_width_m
        detections = proposal.detections
        if "planner" in self.fault.channels:  # map back: the obstacle detector itself is correct
            detections = tuple(replace(d, footprint=_map_polyline(self.fault, d.footprint, t, w, inverse=False))
                               for d in detections)
        lanes = proposal.lanes
        if "m2s" in self.fault.channels and lanes is not None:
            lanes = self.fault.perturb(lanes, t, w)
        meta = {**proposal.meta, "lane_offset_m": self.fault.offset_m(t, w), "lane_angle_rad": self.fault.angle_rad(t)}
        return replace(proposal, detections=detections, lanes=lanes, meta=meta)

    def step(self, observation: Observation) -> Proposal:
        return self._expose(observation, self.stack.step(self._believed(observation)))

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        believed = self._believed(observation)
        if "planner" in self.fault.channels and guardrails.keep_out:
            t, w = observation.t_s, observation.lane_width_m
            guardrails = replace(guardrails, keep_out=tuple(
                _map_polyline(self.fault, p, t, w, inverse=True) for p in guardrails.keep_out))
        p = self.stack.recompute(believed, guardrails)
        return None if p is None else self._expose(observation, p)


def build_region_mission(instance: Any, region: str, fault: LaneFault | None) -> MissionLayer | None:
    """The ML layer of one region episode (``None`` = the runner's own: the scenario's replay fault).

    Built from :func:`synsimplex.sim.runner.build_mission`, so each region shares everything else
    with the runner's own set-up (e.g. how a replayed ML layer answers S2M requests):

    * r1: ``None`` (replay of the obstacle-free actions, correct lanes — the paper's Exp 1/2 set-up);
    * r3: the scene's nominal ML layer (fault type ``none``: it detects the obstacle) wrapped in
      :class:`LaneFaultStack`;
    * r2: the scene's :class:`~synsimplex.mission.faults.ReplayFault` with its re-estimated lanes
      made faulty (m2s channel) and its live replanning stack, if any, wrapped in
      :class:`LaneFaultStack`.
    """
    from synsimplex.mission.faults import ReplayFault
    from synsimplex.sim.runner import build_mission

    if region not in REGIONS:
        raise StudyError(f"region must be one of {', '.join(REGIONS)}, got {region!r}")
    if region == "r1":
        if fault is not None:
            raise StudyError("region r1 has no lane fault (lanes correct); got one")
        return None
    if fault is None:
        raise StudyError(f"region {region} needs a lane fault")
    sc = instance.scenario
    if region == "r3":
        nominal = sc.model_copy(update={"fault": sc.fault.model_copy(update={"type": "none"})})
        return LaneFaultStack(build_mission(replace(instance, scenario=nominal)), fault)
    mission = build_mission(instance)
    if not isinstance(mission, ReplayFault):
        raise StudyError(f"region r2 needs a scenario with fault.type 'replay', got {sc.fault.type!r} ({sc.name})")
    if "m2s" in fault.channels:
        mission.lane_detector = FaultyLaneDetector(mission.lane_detector, fault)
    if mission.live is not None:
        mission.live = LaneFaultStack(mission.live, fault)
    return mission


# ----------------------------------------------------------------------------------------------
# the zones-only ablation
# ----------------------------------------------------------------------------------------------
def zones_only_layer_class() -> type:
    """:class:`~synsimplex.safety.layer.SafetyLayer` with the plan-path promotion switched off
    (the paper's M2S zoning alone); StudyError if the safety layer no longer has that rule."""
    from synsimplex.safety.layer import SafetyLayer

    if not callable(getattr(SafetyLayer, "_promote_entered", None)):
        raise StudyError("the zones-only ablation needs SafetyLayer._promote_entered (the plan-path promotion rule); "
                         "the safety layer no longer has it")

    class ZonesOnlySafetyLayer(SafetyLayer):
        """SS(M2S) zones from the ML lanes only: a critical zone-2/3 obstacle stays zone 2/3 even
        when the ML plan drives into it (ablation of the fault-regions study)."""

        def _promote_entered(self, tracked, zones, idx_unseen, proposal, ego):  # noqa: D401 - rule off
            return tracked, zones

    return ZonesOnlySafetyLayer


_ZONES_ONLY_LAYERS: dict[Any, Any] = {}


def _zones_only_safety_layer(instance: Any, architecture: str) -> Any:
    """Stand-in for the runner's safety-layer factory during an ablation episode (one layer per
    spec and config and process, reset per episode, as the runner does)."""
    from synsimplex.safety.layer import SafetyConfig

    if architecture != "ss-m2s":
        raise StudyError(f"the zones-only ablation runs as ss-m2s, got {architecture!r}")
    config = SafetyConfig.for_architecture("ss-m2s", **instance.scenario.safety_overrides())
    key = (instance.world_config.lidar.spec, config)
    if key not in _ZONES_ONLY_LAYERS:
        _ZONES_ONLY_LAYERS[key] = zones_only_layer_class()(instance.world_config.lidar.spec, config)
    layer = _ZONES_ONLY_LAYERS[key]
    layer.reset()
    return layer


def _run_episode_zones_only(config: Any, seed: int, mission: Any) -> Any:
    """run_episode as ss-m2s with the zones-only layer in place of the runner's own."""
    from unittest import mock

    from synsimplex.sim import runner

    if not callable(getattr(runner, "_safety_layer", None)):
        raise StudyError("the zones-only ablation needs synsimplex.sim.runner._safety_layer (the runner's "
                         "safety-layer factory); the runner no longer has it")
    zones_only_layer_class()  # fail early and clearly if the rule is gone
    with mock.patch.object(runner, "_safety_layer", _zones_only_safety_layer):
        return runner.run_episode(config, "ss-m2s", seed, trace=True, mission=mission)


# ----------------------------------------------------------------------------------------------
# tasks and the episode function
# ----------------------------------------------------------------------------------------------
def cell_name(experiment: str, region: str, kind: str | None) -> str:
    """The study key of one cell, e.g. ``exp1-r1`` or ``exp2-r2-drift`` (also the trace-file stem)."""
    return f"{experiment}-{region}" + (f"-{kind}" if kind else "")


def parse_cell(name: str) -> tuple[str, str, str | None]:
    """Inverse of :func:`cell_name`."""
    parts = str(name).split("-")
    if len(parts) not in (2, 3) or parts[1] not in REGIONS or (len(parts) == 3 and parts[2] not in LANE_FAULT_KINDS):
        raise StudyError(f"not a fault-regions cell name: {name!r} (e.g. exp1-r1, exp2-r2-shift)")
    return parts[0], parts[1], (parts[2] if len(parts) == 3 else None)


@dataclass(frozen=True)
class RegionsStudy:
    """What ``synsimplex study regions`` runs.

    Attributes:
        runs: seeds per cell (``seed … seed + runs − 1``).
        seed: first seed.
        experiments: experiment keys of :data:`REGION_SCENARIOS`.
        regions: regions to run.
        kinds: lane-fault kinds for r2 / r3 (one cell each).
        architectures: architectures per cell.
        model: the lane-fault distributions.
        scenarios: experiment → scenario name or YAML path.
        ablation_regions: regions whose cells also run the zones-only ablation (:data:`ZONES_ONLY`).
    """

    runs: int = 30
    seed: int = 0
    experiments: tuple[str, ...] = ("exp1", "exp2")
    regions: tuple[str, ...] = REGIONS
    kinds: tuple[str, ...] = LANE_FAULT_KINDS
    architectures: tuple[str, ...] = STUDY_ARCHITECTURES
    model: LaneFaultModel = field(default_factory=LaneFaultModel)
    scenarios: Mapping[str, str] = field(default_factory=lambda: dict(REGION_SCENARIOS))
    ablation_regions: tuple[str, ...] = ("r2",)

    def __post_init__(self) -> None:
        from synsimplex.sim.runner import ARCHITECTURES

        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise StudyError(f"runs must be an integer >= 1, got {self.runs!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise StudyError(f"seed must be an integer >= 0, got {self.seed!r}")
        for name, values, allowed in (("experiments", self.experiments, tuple(self.scenarios)),
                                      ("regions", self.regions, REGIONS),
                                      ("kinds", self.kinds, LANE_FAULT_KINDS),
                                      ("architectures", self.architectures, ARCHITECTURES)):
            vals = tuple(values)
            bad = [v for v in vals if v not in allowed]
            if bad or len(set(vals)) != len(vals) or (not vals and name != "kinds"):
                raise StudyError(f"{name} must be distinct values of {', '.join(allowed)}, got {list(values)!r}")
        bad = [r for r in self.ablation_regions if r not in REGIONS]
        if bad:
            raise StudyError(f"ablation_regions must be values of {', '.join(REGIONS)}, got {list(self.ablation_regions)!r}")
        if not self.kinds and any(r in ("r2", "r3") for r in self.regions):
            raise StudyError("kinds must not be empty when regions r2 or r3 are run")

    def cells(self) -> list[tuple[str, str, str | None]]:
        """(experiment, region, kind) of every cell, in report order."""
        out = []
        for exp in self.experiments:
            for region in self.regions:
                for kind in ((None,) if region == "r1" else self.kinds):
                    out.append((exp, region, kind))
        return out

    def tasks(self) -> list[EpisodeTask]:
        """All episode tasks, seed-major within a cell (the architectures of one seed run together)."""
        model_json = json.dumps(self.model.to_dict(), sort_keys=True)
        out = []
        resolved_of: dict[str, str] = {}
        for exp, region, kind in self.cells():
            scenario = self.scenarios[exp]
            if scenario not in resolved_of:
                try:
                    resolved_of[scenario] = resolved_fingerprint(scenario)  # covers the scenario file's text
                except (ValueError, OSError) as exc:
                    raise StudyError(f"scenario {scenario!r} of {exp}: {exc}") from None
            resolved = resolved_of[scenario]
            name = cell_name(exp, region, kind)
            for s in range(self.seed, self.seed + self.runs):
                fault = self.model.sample(kind, s) if kind else None
                fault_json = json.dumps(fault.to_dict(), sort_keys=True) if fault else ""
                digest = fingerprint(scenario, (), f"{resolved} regions {region} {fault_json} {model_json}")
                params = (("region", region), ("lane_fault_kind", kind or "none"), ("lane_fault", fault_json),
                          ("cell", name))
                for arch in self.architectures:
                    out.append(EpisodeTask(name, scenario, arch, s, (), digest, params=params))
                if region in self.ablation_regions:
                    out.append(EpisodeTask(name, scenario, "ss-m2s", s, (), fingerprint(digest, (), ZONES_ONLY),
                                           params=params + (("variant", ZONES_ONLY),)))
        return out


def task_architecture(task: EpisodeTask) -> str:
    """The architecture label of a task's record: its architecture, or :data:`ZONES_ONLY`."""
    return ZONES_ONLY if dict(task.params).get("variant") == ZONES_ONLY else task.architecture


def reproduce_command(task: EpisodeTask) -> str:
    """The command that re-runs one region episode and prints its record (the channels when they
    are not both)."""
    p = dict(task.params)
    chans = json.loads(p["lane_fault"]).get("channels") if p.get("lane_fault") else None
    extra = f" --channels {','.join(chans)}" if chans and tuple(chans) != LANE_CHANNELS else ""
    return f"synsimplex study regions --reproduce {task.experiment}/{task_architecture(task)}/{task.seed}{extra}"


def _first_critical(trace: Mapping[str, list] | None) -> dict:
    """Diagnostics from the trace: the response at the first tick with a critical unseen obstacle
    (brake = zone 1, throttle_release = zone 2, none = zone 3 or S2M accepted) and its time."""
    if not trace or not trace.get("critical"):
        return {"first_critical_t_s": None, "first_critical_level": None}
    for t, crit, level in zip(trace["t"], trace["critical"], trace["level"]):
        if crit:
            return {"first_critical_t_s": float(t), "first_critical_level": str(level)}
    return {"first_critical_t_s": None, "first_critical_level": None}


def run_region_episode(task: EpisodeTask, *, trace: bool = True) -> tuple[dict, Any]:
    """Run one region task in this process; returns ``(record, EpisodeResult)``."""
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    p = dict(task.params)
    region = p.get("region")
    fault = LaneFault.from_dict(json.loads(p["lane_fault"])) if p.get("lane_fault") else None
    config = load_scenario(task.scenario, dict(task.overrides) if task.overrides else None)
    instance = config.sample(task.seed)
    mission = build_region_mission(instance, region, fault)
    if p.get("variant") == ZONES_ONLY:
        result = _run_episode_zones_only(config, task.seed, mission)
    else:
        result = run_episode(config, task.architecture, task.seed, trace=True, mission=mission)
    record = dict(result.to_record())
    record["architecture"] = task_architecture(task)
    scene_in = bool(record.get("param_in_envelope"))
    record.update({
        "region": region,
        "cell": p.get("cell"),
        "lane_fault_kind": p.get("lane_fault_kind"),
        "lane_fault": fault.describe() if fault else "none",
        "lane_fault_channels": ",".join(fault.channels) if fault else "",
        "obstacle_fault": "missed (replay)" if region in ("r1", "r2") else "none (detected)",
        "param_fault": "replay" if region in ("r1", "r2") else "none",
        "param_scene_in_envelope": scene_in,
        # the guarantee covers region 1 only (paper Fig. "ML fault regions")
        "param_in_envelope": scene_in and region == "r1",
    })
    record.update(_first_critical(result.trace))
    if not trace:
        result.trace = None
    return record, result


def run_region_task(task: EpisodeTask, trace_dir: Path | None = None) -> dict:
    """:func:`~synsimplex.experiments.campaign.run_many` episode function of the regions study."""
    import time

    from synsimplex.experiments.campaign import atomic_write_text, finite_or_none, trace_payload

    t0 = time.perf_counter()
    record, result = run_region_episode(task, trace=trace_dir is not None)
    if trace_dir is not None and result.trace is not None:
        name = f"{task.experiment}-{task_architecture(task)}-{task.seed}.json"
        atomic_write_text(Path(trace_dir) / name, json.dumps(finite_or_none(trace_payload(task, result)), default=str))
        record["trace_file"] = name
    record = finish_record(task, record, time.perf_counter() - t0)
    record["architecture"] = task_architecture(task)
    record["command"] = reproduce_command(task)
    return record


# ----------------------------------------------------------------------------------------------
# summary
# ----------------------------------------------------------------------------------------------
def _truthy(v: Any) -> bool:
    return v is True or (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0) or str(v).lower() == "true"


def summarize_regions(records: Iterable[Mapping[str, Any]], meta: Mapping[str, Any] | None = None) -> dict:
    """summary.json of the regions study.

    ``{"cells": {cell: {"experiment", "region", "kind", "by_architecture": {arch: {"collisions":
    rate_cell, "completed": rate_cell, "TC", "CR", "end_reasons", "first_critical_levels"}},
    "ordering": {"ss-m2s": ordering_check, "ss": ordering_check}}}, "regions": {experiment:
    {region: {arch: rate_cell}}} (kinds pooled), "meta": meta}``.
    """
    from synsimplex.sim.metrics import group_metrics

    by_cell: dict[str, dict[str, list[Mapping[str, Any]]]] = {}
    for r in records:
        by_cell.setdefault(str(r["experiment"]), {}).setdefault(str(r["architecture"]), []).append(r)
    cells: dict[str, Any] = {}
    pooled: dict[str, dict[str, dict[str, list[int]]]] = {}
    for name in sorted(by_cell, key=_cell_sort_key):
        exp, region, kind = parse_cell(name)
        archs = by_cell[name]
        entry: dict[str, Any] = {"experiment": exp, "region": region, "kind": kind, "by_architecture": {}}
        counts: dict[str, int] = {}
        for arch in sorted(archs, key=_arch_key):
            rs = archs[arch]
            n = len(rs)
            k = sum(1 for r in rs if _truthy(r.get("collided")))
            done = sum(1 for r in rs if _truthy(r.get("completed")))
            m = group_metrics(rs)
            levels: dict[str, int] = {}
            for r in rs:
                lv = r.get("first_critical_level")
                levels[str(lv)] = levels.get(str(lv), 0) + 1
            entry["by_architecture"][arch] = {
                "collisions": rate_cell(k, n), "completed": rate_cell(done, n), "CR": m["CR"], "TC": m["TC"],
                "RCR": m["RCR"], "end_reasons": m["end_reasons"], "first_critical_levels": dict(sorted(levels.items())),
            }
            counts[arch] = k
            acc = pooled.setdefault(exp, {}).setdefault(region, {}).setdefault(arch, [0, 0])
            acc[0] += k
            acc[1] += n
        entry["ordering"] = {ss: ordering_check(counts, ss) for ss in ("ss-m2s", "ss", ZONES_ONLY) if ss in counts}
        cells[name] = entry
    regions = {exp: {reg: {a: rate_cell(k, n) for a, (k, n) in sorted(archs.items(), key=lambda kv: _arch_key(kv[0]))}
                     for reg, archs in sorted(by_reg.items())}
               for exp, by_reg in pooled.items()}
    for exp, by_reg in regions.items():
        for reg, archs in by_reg.items():
            counts = {a: c["k"] for a, c in archs.items()}
            archs_order = {ss: ordering_check(counts, ss) for ss in ("ss-m2s", "ss", ZONES_ONLY) if ss in counts}
            by_reg[reg] = {"by_architecture": archs, "ordering": archs_order}
    return {"cells": cells, "regions": regions, "meta": dict(meta or {})}


def _arch_key(arch: str) -> tuple[int, str]:
    order = ("ml", "ps", "ss-m2s", "ss-s2m", "ss", ZONES_ONLY)
    return (order.index(arch), arch) if arch in order else (len(order), arch)


def _cell_sort_key(name: str) -> tuple:
    exp, region, kind = parse_cell(name)
    return (exp, REGIONS.index(region), LANE_FAULT_KINDS.index(kind) if kind else -1)


ARCH_LABELS: dict[str, str] = {**LABELS, ZONES_ONLY: "SS(M2S) zones only"}


def _cell_text(c: Mapping[str, Any]) -> str:
    lo, hi = c["ci95"]
    return f"{c['k']}/{c['n']} [{lo:.2f}, {hi:.2f}]"


def _order_text(o: Mapping[str, Any] | None) -> str:
    if not o or o.get("holds") is None:
        return "n/a"
    return ("holds" if o["holds"] else "FAILS") + f" ({o['chain']})"


def regions_table_md(summary: Mapping[str, Any]) -> str:
    """table.md of the regions study: collisions per cell and architecture (k/n [Wilson 95 %]),
    completion, and the Theorem 4 ordering check."""
    cells = summary.get("cells", {})
    archs = sorted({a for c in cells.values() for a in c["by_architecture"]}, key=_arch_key)
    orders = [ss for ss in ("ss-m2s", "ss", ZONES_ONLY) if ss in archs]
    lines = [
        "# Fault regions in closed loop (paper Fig. \"ML fault regions\")",
        "",
        "Collisions: runs that collided / runs [Wilson 95 % interval]. r1 = obstacle-detection fault only "
        "(inside the guarantee), r2 = lane + obstacle faults, r3 = lane fault only. Ordering = PS ≤ SS ≤ ML "
        "on the collision counts (Theorem 4).",
        "",
        "| Exp | region | lane fault | " + " | ".join(ARCH_LABELS.get(a, a) for a in archs)
        + " | " + " | ".join(f"PS ≤ {ARCH_LABELS[ss]} ≤ ML" for ss in orders) + " |",
        "|:--|:--|:--|" + "--:|" * len(archs) + ":--|" * len(orders),
    ]
    for name, c in cells.items():
        row = [c["experiment"], c["region"], c["kind"] or "none"]
        row += [_cell_text(c["by_architecture"][a]["collisions"]) if a in c["by_architecture"] else "–" for a in archs]
        row += [_order_text(c["ordering"].get(ss)) for ss in orders]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Pooled over lane-fault kinds", "",
              "| Exp | region | " + " | ".join(ARCH_LABELS.get(a, a) for a in archs) + " | "
              + " | ".join(f"PS ≤ {ARCH_LABELS[ss]} ≤ ML" for ss in orders) + " |",
              "|:--|:--|" + "--:|" * len(archs) + ":--|" * len(orders)]
    for exp, by_reg in summary.get("regions", {}).items():
        for reg, g in by_reg.items():
            row = [exp, reg] + [_cell_text(g["by_architecture"][a]) if a in g["by_architecture"] else "–" for a in archs]
            row += [_order_text(g["ordering"].get(ss)) for ss in orders]
            lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Route completion (runs that completed / runs)", "",
              "| Exp | region | lane fault | " + " | ".join(ARCH_LABELS.get(a, a) for a in archs) + " |",
              "|:--|:--|:--|" + "--:|" * len(archs)]
    for name, c in cells.items():
        row = [c["experiment"], c["region"], c["kind"] or "none"]
        row += [f"{c['by_architecture'][a]['completed']['k']}/{c['by_architecture'][a]['completed']['n']}"
                if a in c["by_architecture"] else "–" for a in archs]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Response at the first critical tick (SS(M2S): brake = zone 1, throttle_release = zone 2, "
              "none = zone 3; None = never critical)", "",
              "| Exp | region | lane fault | PS | SS(M2S) | SS(M2S) zones only |", "|:--|:--|:--|:--|:--|:--|"]
    for name, c in cells.items():
        row = [c["experiment"], c["region"], c["kind"] or "none"]
        for a in ("ps", "ss-m2s", ZONES_ONLY):
            g = c["by_architecture"].get(a)
            row.append(", ".join(f"{k}: {v}" for k, v in g["first_critical_levels"].items()) if g else "–")
        lines.append("| " + " | ".join(row) + " |")
    from synsimplex.experiments.report import study_meta_footer

    lines += study_meta_footer(summary.get("meta", {}))
    return "\n".join(lines) + "\n"


def write_regions_report(out_dir: Path | str, records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict[str, Path]:
    """Write summary.json, table.md and runs.csv of the regions study (atomic)."""
    from synsimplex.experiments.report import write_study_report

    summary = summarize_regions(records, meta)
    return write_study_report(out_dir, records, summary, regions_table_md(summary))


__all__ = [
    "FaultyLaneDetector", "LANE_CHANNELS", "LANE_FAULT_KINDS", "LaneFault", "LaneFaultModel", "LaneFaultStack",
    "REGIONS", "REGION_LABELS", "REGION_SCENARIOS", "RegionsStudy", "STUDY_ARCHITECTURES", "StudyError",
    "build_region_mission", "cell_name", "ordering_check", "parse_cell", "rate_cell", "regions_table_md",
    "reproduce_command", "run_region_episode", "run_region_task", "summarize_regions", "wilson_interval",
    "write_regions_report",
]
