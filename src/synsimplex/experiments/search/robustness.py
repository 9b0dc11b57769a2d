"""The robustness a falsification search minimises (docs/experiments.md "Falsification by search").

The requirement is "the ego never touches an obstacle", ``always (gap > 0)`` over the episode. Its
robustness, in metres:

* no contact: the smallest footprint gap to an obstacle over the episode (every tick's
  ``distance_to_obstacle`` and the gap at the end: the STL robustness of ``always (gap > 0)``),
  the stop gap of an episode that stops;
* contact: minus the braking distance still missing at contact, ``-v_c**2 / (2 a)``, with ``v_c``
  the ego's speed at the tick of contact (the obstacles of the boundary specs are parked, so this
  is the closing speed) and ``a`` the braking deceleration of the layer's v_max_safe. It is 0 for
  a contact at walking pace and grows with the impact, so the value is continuous through 0 and a
  deeper collision ranks lower.

A draw outside the guarantee envelope is no counterexample: its objective is
:data:`OUT_OF_ENVELOPE_M` whatever happened (the search is pushed back inside), except for a mutant
that exceeds an envelope bound by design (experiments/boundary.py ``over-speed``, ``under-height``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

#: the objective of a draw outside the envelope, m: above every in-envelope gap of the specs
OUT_OF_ENVELOPE_M = 1000.0

#: architectures whose collisions are safety violations (``ml`` collides by the injected fault)
SAFETY_BACKED_EXCLUDED = frozenset({"ml"})


def robustness_fields(result: Any) -> dict[str, Any]:
    """``robustness_m``, ``contact_speed_mps`` (None without contact) and ``min_gap_m`` of an
    :class:`~synsimplex.sim.episode_result.EpisodeResult` run with its trace."""
    from synsimplex.safety.braking import PS_BRAKE_DECEL_MPS2

    trace = result.trace or {}
    gaps = [float(d) for d in trace.get("distance_to_obstacle") or () if d is not None and math.isfinite(d)]
    if math.isfinite(result.stop_gap_m):
        gaps.append(float(result.stop_gap_m))
    min_gap = min(gaps) if gaps else None
    if not result.collided:
        return {"robustness_m": None if min_gap is None else round(min_gap, 6), "contact_speed_mps": None,
                "min_gap_m": None if min_gap is None else round(min_gap, 6)}
    speeds = trace.get("speed") or [0.0]
    v_contact = abs(float(speeds[-1]))  # the row of the tick whose step made contact
    a = result.params.get("v_max_a_brake_mps2")
    a = float(a) if isinstance(a, (int, float)) and a > 0 else PS_BRAKE_DECEL_MPS2
    return {"robustness_m": round(-v_contact * v_contact / (2.0 * a), 6), "contact_speed_mps": round(v_contact, 6),
            "min_gap_m": 0.0}


def run_search_task(task: Any, trace_dir: Path | None = None) -> dict:
    """Run one searched episode (the campaign's :func:`run_task`) with its robustness in the record."""
    from synsimplex.experiments.campaign_tasks import run_task

    return run_task(task, trace_dir, annotate=robustness_fields)


def counts_as_counterexample(record: Mapping[str, Any], envelope_exempt: bool) -> bool:
    """A collision of a safety-backed architecture inside the envelope (or under a mutant that
    leaves the envelope by design, ``envelope_exempt``)."""
    from synsimplex.experiments.report import envelope_of

    return (bool(record.get("collided")) and str(record.get("architecture")) not in SAFETY_BACKED_EXCLUDED
            and (envelope_exempt or envelope_of(record) == "in"))


def episode_objective(record: Mapping[str, Any], envelope_exempt: bool) -> float:
    """The value the search minimises for one episode: its robustness (m), or
    :data:`OUT_OF_ENVELOPE_M` outside the envelope or without any obstacle gap."""
    from synsimplex.experiments.report import envelope_of

    rob = record.get("robustness_m")
    if not envelope_exempt and envelope_of(record) != "in":
        return OUT_OF_ENVELOPE_M
    return float(rob) if isinstance(rob, (int, float)) and math.isfinite(rob) else OUT_OF_ENVELOPE_M


def point_objective(records: Sequence[Mapping[str, Any]], envelope_exempt: bool) -> float:
    """A draw's value: the smallest episode objective over its safety-backed architectures (all of
    them when only ``ml`` runs)."""
    backed = [r for r in records if str(r.get("architecture")) not in SAFETY_BACKED_EXCLUDED] or list(records)
    return min(episode_objective(r, envelope_exempt) for r in backed)
