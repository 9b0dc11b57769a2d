"""Fault injectors for the ML layer (paper §Fault Injection; docs/design.md "Mission layer").

Each injector wraps a :class:`~synsimplex.mission.types.MissionLayer` (or a record of one) and is
itself a MissionLayer, so the runner and the safety layer see an ordinary ML layer.

* :class:`ReplayFault` — the paper's injection: the ML layer's *nominal* proposals, recorded in
  the same scenario **without** the obstacle (same seed), are replayed tick by tick with the
  obstacle present. The replay exposes the recorded controls, plans and detections (so none of the
  missed obstacle), while the lane estimate is **re-estimated from the current observation** by a
  live lane detector: lane detection is independent of the obstacle (Theorem 2) and the paper's
  Assumption 3 (lanes correct) must keep holding after the safety layer changed the ego's speed.
  ``recompute`` (S2M): by default ``None`` — a replayed end-to-end policy cannot take constraints
  (the paper: TransFuser++ "does not support constraint injection", so S2M falls back to the safe
  action). With ``live`` given and ``takeover=True``, a recompute asks the live planner (fed with
  the replayed detections — the obstacle stays missed — and the guardrails) and from then on the
  live stack drives: replaying open-loop steering after the ego has been steered elsewhere would
  leave it holding a heading that no longer fits the road. Past the end of the record the last proposal is
  held (the runner records until shortly after the nominal route end: on the obstacle-free
  straight road that last proposal is the steady cruise command).
* :class:`DropDetections` — the obstacle-existence fault of a *live* ML layer: the chosen objects
  are removed from every observation before the wrapped stack sees it, so its planner keeps
  working and can replan under S2M guardrails (the paper's nuPlan S2M study).
* :class:`PerturbLanes` — a lane-detection fault: every lane boundary the stack sees is shifted
  by ``offset_m`` (+ = left) plus optional Gaussian jitter; the perturbed lanes are what the ML
  layer exposes (outside the guarantee envelope: the paper's regions 2-3).
* :class:`CrashAfter` — the ML layer raises from ``t_s`` on (an exception is a fault like any
  other: the runner passes ``proposal=None`` to the safety layer, which brakes).
* :class:`DecoyDetections` — on top of another fault: the proposals also report a decoy behind
  each missed obstacle, on its bearing (issue 10.4's coverage soundness case).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, replace
from typing import Callable, Iterable, Sequence

import numpy as np

from synsimplex.mission.types import DetectedObject, Guardrails, LaneEstimate, MissionLayer, Observation, Proposal


def _with_objects(observation: Observation, objects: tuple[DetectedObject, ...]) -> Observation:
    """``replace(observation, objects=objects)``; for an :class:`Observation` itself (every tick
    of a blinded stack) its constructor called with the fields in hand, without ``replace``'s
    per-field introspection (the same fields: tested against ``replace`` over ``fields(Observation)``)."""
    if type(observation) is Observation:
        o = observation
        return Observation(t_s=o.t_s, ego=o.ego, objects=objects, lanes=o.lanes, lane_width_m=o.lane_width_m,
                           n_lanes=o.n_lanes, cloud=o.cloud)
    return replace(observation, objects=objects)


class MLCrash(RuntimeError):
    """Raised by :class:`CrashAfter`: the injected ML-layer failure."""


@dataclass(frozen=True)
class RecordedProposal:
    """One tick of a nominal run: its time (s) and the proposal the ML layer made."""

    t_s: float
    proposal: Proposal


class ReplayFault:
    """Replay recorded nominal proposals (see the module docstring).

    Args:
        record: the nominal run, in time order.
        lane_detector: re-estimates the lanes from the current observation (anything with
            ``detect(observation) -> LaneEstimate``, e.g. ``ReferenceStack.lane_detector``);
            None = expose the recorded lanes.
        live: a live stack that answers S2M requests and then takes over (None = cannot replan).
        hidden_object_ids: objects the live stack must not see (the missed obstacles); None =
            every object absent from the record's detections.
        extend: a lazily recorded nominal run: ``extend(t_s)`` returns the nominal record from
            its first tick, run on to at least ``t_s`` where it can (``record`` is its first
            part); what lies beyond the replay's copy is appended, and no growth means the
            recording has ended. Called only when a tick lies beyond the copy, so an episode
            that ends early never pays for the rest of the nominal run.
    """

    def __init__(self, record: Sequence[RecordedProposal], *, lane_detector=None, live: MissionLayer | None = None,
                 hidden_object_ids: Iterable[int] | None = None,
                 extend: Callable[[float], Sequence[RecordedProposal]] | None = None) -> None:
        if not record:
            raise ValueError("ReplayFault needs a non-empty record of nominal proposals")
        self.record: list[RecordedProposal] = []
        self._times: list[float] = []
        self._append(record)
        self._extend = extend
        self.lane_detector = lane_detector
        self.live = live
        self.hidden_object_ids = None if hidden_object_ids is None else frozenset(int(i) for i in hidden_object_ids)
        self.replayed_index = -1
        self.taken_over_at_s: float | None = None

    def reset(self, seed: int | None = None) -> None:
        self.replayed_index = -1
        self.taken_over_at_s = None
        if self.live is not None:
            self.live.reset(seed)

    def _blind(self, observation: Observation, rec: Proposal) -> Observation:
        if self.hidden_object_ids is None:
            seen = {d.object_id for d in rec.detections}
            objects = tuple(o for o in observation.objects if o.object_id in seen)
        else:
            objects = tuple(o for o in observation.objects if o.object_id not in self.hidden_object_ids)
        return _with_objects(observation, objects)

    def _append(self, more: Sequence[RecordedProposal]) -> None:
        times = [float(r.t_s) for r in more]
        seq = self._times[-1:] + times
        if any(b < a for a, b in zip(seq, seq[1:])):
            raise ValueError("ReplayFault record must be in time order")
        self.record.extend(more)
        self._times.extend(times)

    def _at(self, t_s: float) -> Proposal:
        if self._extend is not None and float(t_s) > self._times[-1] + 1e-9:
            more = self._extend(float(t_s))[len(self.record):]
            if more:
                self._append(more)
            else:  # the recording has ended: hold its last proposal
                self._extend = None
        k = bisect.bisect_right(self._times, float(t_s) + 1e-9) - 1
        k = min(max(k, 0), len(self.record) - 1)
        self.replayed_index = k
        return self.record[k].proposal

    def step(self, observation: Observation) -> Proposal:
        rec = self._at(observation.t_s)
        if self.taken_over_at_s is not None and self.live is not None:
            return self.live.step(self._blind(observation, rec))
        lanes = self.lane_detector.detect(observation) if self.lane_detector is not None else rec.lanes
        meta = {**rec.meta, "replayed_tick": self.replayed_index}
        if type(rec) is Proposal:  # = replace(rec, ...) without its per-field introspection (every tick)
            return Proposal(control=rec.control, plan=rec.plan, detections=rec.detections, lanes=lanes,
                            ego_speed_mps=float(observation.ego.speed_mps), meta=meta)
        return replace(rec, lanes=lanes, ego_speed_mps=float(observation.ego.speed_mps), meta=meta)

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        if self.live is None:
            return None
        rec = self._at(observation.t_s)
        plan = self.live.recompute(self._blind(observation, rec), guardrails)
        if plan is not None and self.taken_over_at_s is None:
            self.taken_over_at_s = float(observation.t_s)
        return plan


class DropDetections:
    """The wrapped stack never perceives ``object_ids`` (None = every object); its planner stays live."""

    def __init__(self, stack: MissionLayer, object_ids: Iterable[int] | None = None) -> None:
        self.stack = stack
        self.object_ids = None if object_ids is None else frozenset(int(i) for i in object_ids)

    def _filter(self, observation: Observation) -> Observation:
        if self.object_ids is None:
            return _with_objects(observation, ())
        return _with_objects(observation, tuple(o for o in observation.objects if o.object_id not in self.object_ids))

    def reset(self, seed: int | None = None) -> None:
        self.stack.reset(seed)

    def step(self, observation: Observation) -> Proposal:
        return self.stack.step(self._filter(observation))

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        return self.stack.recompute(self._filter(observation), guardrails)


class DecoyDetections:
    """The wrapped stack's proposals also report a *decoy* behind each of ``object_ids`` (None =
    every object): the same footprint pushed ``gap_m`` farther along its bearing from the sensor
    and enlarged so that it subtends at least the angle of the real one (x ``margin``). The
    decoys go to the safety layer only (M2S detections); the ML's control is the wrapped stack's.

    This is issue 10's soundness case for coverage: "an ML detection of a truck at 40 m covers a
    pedestrian at 10 m on the same bearing". Combined with a fault that hides the real obstacle
    (replay, drop), a coverage test by bearing alone trusts the decoy and does not brake; a
    depth-aware one (the ML places nothing as near as the verified obstacle) brakes.
    """

    def __init__(self, stack: MissionLayer, object_ids: Iterable[int] | None = None, *, gap_m: float = 20.0,
                 margin: float = 1.2) -> None:
        if not (math.isfinite(gap_m) and gap_m > 0.0):
            raise ValueError(f"DecoyDetections.gap_m must be finite and > 0, got {gap_m!r}")
        if not (math.isfinite(margin) and margin >= 1.0):
            raise ValueError(f"DecoyDetections.margin must be finite and >= 1, got {margin!r}")
        self.stack = stack
        self.object_ids = None if object_ids is None else frozenset(int(i) for i in object_ids)
        self.gap_m = float(gap_m)
        self.margin = float(margin)

    def decoys(self, observation: Observation) -> tuple[DetectedObject, ...]:
        """One decoy per selected ground-truth object of ``observation`` ahead of the sensor."""
        out = []
        for o in observation.objects:
            if self.object_ids is not None and o.object_id not in self.object_ids:
                continue
            cx = sum(p[0] for p in o.footprint) / len(o.footprint)
            cy = sum(p[1] for p in o.footprint) / len(o.footprint)
            r = math.hypot(cx, cy)
            if cx <= 0.0 or r <= 0.0:
                continue  # behind the sensor: nothing to hide behind
            scale = (r + self.gap_m) / r  # the decoy's centre, and its size so it spans the same angle
            grow = scale * self.margin
            footprint = tuple((cx * scale + (px - cx) * grow, cy * scale + (py - cy) * grow) for px, py in o.footprint)
            out.append(DetectedObject(footprint=footprint, label="truck", object_id=DECOY_ID_OFFSET + o.object_id))
        return tuple(out)

    def reset(self, seed: int | None = None) -> None:
        self.stack.reset(seed)

    def _with_decoys(self, proposal: Proposal | None, observation: Observation) -> Proposal | None:
        if proposal is None:
            return None
        return replace(proposal, detections=tuple(proposal.detections) + self.decoys(observation))

    def step(self, observation: Observation) -> Proposal:
        return self._with_decoys(self.stack.step(observation), observation)

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        return self._with_decoys(self.stack.recompute(observation, guardrails), observation)


#: decoys carry the hidden object's id plus this (so they never collide with a real id)
DECOY_ID_OFFSET = 100_000


class PerturbLanes:
    """Shift every lane boundary the wrapped stack sees by ``offset_m`` (+ = left) plus jitter.

    Args:
        stack: the ML layer.
        offset_m: constant lateral offset of all boundaries, m.
        noise_std_m: per-point Gaussian jitter, m.
        seed: seeds the jitter.
    """

    def __init__(self, stack: MissionLayer, offset_m: float = 0.0, noise_std_m: float = 0.0, seed: int | None = 0) -> None:
        if not np.isfinite(offset_m) or not np.isfinite(noise_std_m) or noise_std_m < 0:
            raise ValueError(f"PerturbLanes needs a finite offset_m and noise_std_m >= 0, got {offset_m!r}, {noise_std_m!r}")
        self.stack = stack
        self.offset_m = float(offset_m)
        self.noise_std_m = float(noise_std_m)
        self._seed = seed
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(self._seed if seed is None else seed)
        self.stack.reset(seed)

    def perturb(self, lanes: LaneEstimate) -> LaneEstimate:
        out = []
        for b in lanes.boundaries:
            pts = np.asarray(b, dtype=np.float64).copy()
            pts[:, 1] += self.offset_m
            if self.noise_std_m > 0:
                pts[:, 1] += self._rng.normal(0.0, self.noise_std_m, size=len(pts))
            out.append(tuple(map(tuple, pts.tolist())))
        return LaneEstimate(boundaries=tuple(out), ego_lane=lanes.ego_lane)

    def _obs(self, observation: Observation) -> Observation:
        return replace(observation, lanes=self.perturb(observation.lanes))

    def step(self, observation: Observation) -> Proposal:
        return self.stack.step(self._obs(observation))

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        return self.stack.recompute(self._obs(observation), guardrails)


class CrashAfter:
    """The wrapped stack raises :class:`MLCrash` on every call from ``t_s`` (s) on."""

    def __init__(self, stack: MissionLayer, t_s: float) -> None:
        self.stack = stack
        self.t_s = float(t_s)

    def reset(self, seed: int | None = None) -> None:
        self.stack.reset(seed)

    def step(self, observation: Observation) -> Proposal:
        if observation.t_s >= self.t_s - 1e-9:
            raise MLCrash(f"injected ML-layer crash at t = {observation.t_s:.2f} s")
        return self.stack.step(observation)

    def recompute(self, observation: Observation, guardrails: Guardrails) -> Proposal | None:
        if observation.t_s >= self.t_s - 1e-9:
            raise MLCrash(f"injected ML-layer crash at t = {observation.t_s:.2f} s (recompute)")
        return self.stack.recompute(observation, guardrails)
