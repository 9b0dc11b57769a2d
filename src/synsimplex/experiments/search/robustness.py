"""The robustness a falsification search minimises (docs/experiments.md "Falsification by search").

The requirement is a conjunction over the episode, each part in metres:

    φ = G (gap > 0)  ∧  G ∀o ahead: ¬(tol_sound < δ*(o) ≤ tol_in)

1. ``always (gap > 0)``, "the ego never touches an obstacle":

   * no contact: the smallest footprint gap to an obstacle over the episode (every tick's
     ``distance_to_obstacle`` and the gap at the end), the stop gap of an episode that stops;
   * contact: minus the braking distance still missing at contact, ``-v_c**2 / (2 a)``, with
     ``v_c`` the ego's speed at the tick of contact (the obstacles of the boundary specs are
     parked, so this is the closing speed) and ``a`` the braking deceleration of the layer's
     v_max_safe. It is 0 for a contact at walking pace and grows with the impact, so the value is
     continuous through 0 and a deeper collision ranks lower.

2. sound coverage (docs/safety.md "Coverage", docs/assurance.md 2b): no obstacle is trusted to
   the ML layer on a depth error the braking decision does not absorb; its robustness, the
   signed distance of the obstacle's coverage depth δ* from the interval (tol_sound, tol_in], is
   :mod:`.soundness` (+inf when the rule in force is the sound one: the layer itself).

Both parts are distances along the line of sight to the obstacle, in metres (the gap left; the
depth error a detection would have to gain or lose to be trusted unsoundly), so they share one
scale and the conjunction's robustness is their minimum (``robustness_m``; the parts are
``gap_robustness_m`` and ``coverage_margin_m``). A collision stays negative.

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


def gap_robustness_fields(result: Any) -> dict[str, Any]:
    """Part 1, ``always (gap > 0)``: ``gap_robustness_m``, ``contact_speed_mps`` (None without
    contact) and ``min_gap_m`` of an :class:`~synsimplex.sim.episode_result.EpisodeResult` run with
    its trace."""
    from synsimplex.safety.braking import PS_BRAKE_DECEL_MPS2

    trace = result.trace or {}
    gaps = [float(d) for d in trace.get("distance_to_obstacle") or () if d is not None and math.isfinite(d)]
    if math.isfinite(result.stop_gap_m):
        gaps.append(float(result.stop_gap_m))
    min_gap = min(gaps) if gaps else None
    if not result.collided:
        value = None if min_gap is None else round(min_gap, 6)
        return {"gap_robustness_m": value, "contact_speed_mps": None, "min_gap_m": value}
    speeds = trace.get("speed") or [0.0]
    v_contact = abs(float(speeds[-1]))  # the row of the tick whose step made contact
    a = result.params.get("v_max_a_brake_mps2")
    a = float(a) if isinstance(a, (int, float)) and a > 0 else PS_BRAKE_DECEL_MPS2
    return {"gap_robustness_m": round(-v_contact * v_contact / (2.0 * a), 6), "contact_speed_mps": round(v_contact, 6),
            "min_gap_m": 0.0}


def conjunction_m(parts: Sequence[float | None]) -> float | None:
    """The robustness of a conjunction: the least of its parts (None = the part never applied,
    +inf); None when no part applied."""
    values = [float(p) for p in parts if p is not None]
    return min(values) if values else None


def robustness_fields(result: Any, coverage: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The record's requirement fields: part 1 (:func:`gap_robustness_fields`), part 2 (the
    :class:`~.soundness.CoverageTrustMonitor` ``fields``, None = not monitored) and
    ``robustness_m``, the conjunction's."""
    out = gap_robustness_fields(result)
    if coverage is not None:
        out.update(coverage)
    out["robustness_m"] = conjunction_m([out["gap_robustness_m"], out.get("coverage_margin_m")])
    return out


def run_search_task(task: Any, trace_dir: Path | None = None) -> dict:
    """Run one searched episode (as the campaign's ``run_task``, with the trace kept and the
    coverage monitor on the safety layer's steps) and return its record with the requirement's
    robustness (:func:`robustness_fields`)."""
    import json
    import time

    from synsimplex.experiments.campaign_store import _json_default, atomic_write_text
    from synsimplex.experiments.campaign_tasks import finish_record, trace_payload
    from synsimplex.experiments.search.soundness import CoverageTrustMonitor
    from synsimplex.sim.runner import run_episode
    from synsimplex.sim.scenarios import load_scenario

    t0 = time.perf_counter()
    config = load_scenario(task.scenario, dict(task.overrides) if task.overrides else None)
    monitor = None if task.architecture == "ml" else CoverageTrustMonitor()
    result = run_episode(config, task.architecture, task.seed, trace=True, on_step=monitor)
    record = dict(result.to_record())
    record.update(robustness_fields(result, None if monitor is None else monitor.fields()))
    if trace_dir is not None:
        name = f"{task.trace_name}.json"
        atomic_write_text(Path(trace_dir) / name, json.dumps(trace_payload(task, result), default=_json_default))
        record["trace_file"] = name  # relative to the trace folder
    return finish_record(task, record, time.perf_counter() - t0)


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
