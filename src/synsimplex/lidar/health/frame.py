"""LiDAR frame health: does this frame return what the sensor geometry and the modelled road must
return where the braking corridor needs it? (paper Assumption "No Sensor Failure" turned into a
run-time monitor of the validity domain; docs/safety.md "Sensor health"; docs/assurance.md).

Two groups of tests on the corridor cells of :mod:`synsimplex.lidar.health.corridor`, counted in one
kernel call per frame (:mod:`synsimplex.lidar.health.kernels`, called by the per-sensor monitor of
:mod:`synsimplex.lidar.health.monitor`, whose ``frame_health`` runs them):

* **the corridor as a whole** (issue 11): the share of expected cells holding a return
  (``min_valid_share``), the widest dark azimuth gap (``max_dark_columns``), the range-noise σ
  estimated from azimuth-adjacent returns of a beam (``max_range_noise_m``, by default the
  sensor's stated bound the ``noise_aware`` derivation uses, ``lidar.ground.range_noise_bound_m``:
  one threshold, one source);
* **per beam** (the conformance monitor, issue 18): every beam that must hit the modelled road
  (``lidar.road_model.RoadModel``: grade bound, pitch tolerance) is checked — a *dead beam*
  returns in fewer than ``min_beam_share`` of its corridor cells; a beam is *off the model* when more
  than ``max_beam_off_share`` of its cells return farther than the far plane of the road wedge
  (+ the noise bound) along their own ray — no downward ray can pass through the road, so this is a
  range that cannot be (max range written as "no return", a positive range bias, a range scale
  > 1) — or, with the detector's ground mask, return *ground* nearer than the near plane
  (− the noise bound) in at least half the must-hit beams: a road above any modelled road (a range
  scale < 1). Returns nearer than the interval that are not ground are obstacles and always allowed.
  A beam must also return where a *shallower* beam of the same column returned (the steeper ray
  crosses any height-field surface first): a dead beam the road model lets pass over a falling road
  is still caught wherever the beams above it see something.

A frame that fails any test cannot support the detection guarantee there; the safety layer brakes
(safety/sensing.py) with the reason naming the beam(s) and the test.
"""

from __future__ import annotations

import math
from functools import lru_cache
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
from synsimplex.lidar.health.corridor import RANGE_USE, CorridorTable, corridor_cells
from synsimplex.lidar.health.kernels import MAD_TO_SIGMA, MIN_NOISE_PAIRS
from synsimplex.lidar.road_model import RoadModel

Verdict = Literal["ok", "blind", "dropout", "blackout", "dead_beam", "off_model", "noisy"]

#: defaults of the health test (docs/safety.md "Sensor health" gives the reasoning)
DEFAULT_CORRIDOR_HALF_WIDTH_M = 1.5  # ego half width (1.0 m) + 0.5 m: the swept corridor ahead
DEFAULT_MIN_VALID_SHARE = 0.8  # below: dropout the guarantee's min-points count does not model
DEFAULT_MAX_DARK_COLUMNS = 2  # a run of wider dark columns can hide a pedestrian-width gap
#: a beam returning in fewer than half its corridor cells is dead (the shared real sweeps' must-hit
#: beams return in ≥ 0.84 of theirs; a dead ring in 0)
DEFAULT_MIN_BEAM_SHARE = 0.5
#: a beam with more than this share of its corridor cells off the road model is out of the domain
#: (the shared real sweeps have none; a stray multipath return does not trip it)
DEFAULT_MAX_BEAM_OFF_SHARE = 0.1
#: a beam's shallower-supported cells below this count: too few to call it dead by support
MIN_SUPPORTED_CELLS = 5
#: ``max_range_noise_m`` default: the sensor's stated range-noise bound (lidar.ground)
SENSOR_BOUND = "sensor"
#: kept for callers of the earlier module
_MAD_TO_SIGMA = MAD_TO_SIGMA
_MIN_NOISE_PAIRS = MIN_NOISE_PAIRS


@dataclass(frozen=True)
class BeamFault:
    """One beam that fails a per-beam test: its row, inclination (deg), the test (``"dead"``,
    ``"beyond"``: returns farther than the road model allows, ``"ground_high"``: ground above
    it), its corridor cells and how many fail."""

    row: int
    inclination_deg: float
    test: Literal["dead", "beyond", "ground_high"]
    cells: int
    count: int

    def to_dict(self) -> dict:
        return {"row": self.row, "inclination_deg": round(self.inclination_deg, 4), "test": self.test,
                "cells": self.cells, "count": self.count}


@dataclass(frozen=True)
class FrameHealth:
    """The health of one frame in the braking corridor (docs/safety.md "Sensor health").

    Attributes:
        verdict: ``"ok"``, or why the layer cannot see there: ``"blind"`` (no valid return in the
            corridor), ``"dropout"`` (valid share below the threshold), ``"blackout"`` (a dark
            azimuth gap), ``"dead_beam"`` (a must-hit beam returns too little), ``"off_model"``
            (a must-hit beam returns where the road model allows nothing), ``"noisy"`` (range
            noise above the model).
        ok: verdict == "ok".
        reason: one line naming the measured values and the thresholds (and the failing beams).
        expected_cells: corridor cells the geometry must return.
        valid_cells: of those, the cells holding a return.
        valid_share: valid / expected (0 when nothing is expected).
        dark_run_columns: widest run of adjacent corridor columns with no valid expected cell.
        range_noise_m: robust range-noise estimate in the corridor, m (None: too few pairs).
        dropped: drop counts per reason: the projection's (``nonfinite``, ``too_close``, ...)
            plus ``corridor_missing`` = expected − valid.
        beams_checked: corridor beams held to the per-beam tests (0 with the per-beam check off).
        beam_faults: the per-beam failures (empty when the per-beam check is off or all pass).
        range_noise_limit_m: the noise σ accepted, m (None: not checked).
    """

    verdict: Verdict
    ok: bool
    reason: str
    expected_cells: int
    valid_cells: int
    valid_share: float
    dark_run_columns: int
    range_noise_m: float | None
    dropped: dict[str, int] = field(default_factory=dict)
    beams_checked: int = 0
    beam_faults: tuple[BeamFault, ...] = ()
    range_noise_limit_m: float | None = None

    def to_dict(self) -> dict:
        """A JSON-ready dict (for ``synsimplex detect --json``; the first nine keys are the
        issue-11 contract, the rest are added by the per-beam monitor)."""
        return {
            "verdict": self.verdict,
            "ok": self.ok,
            "reason": self.reason,
            "expected_cells": self.expected_cells,
            "valid_cells": self.valid_cells,
            "valid_share": round(self.valid_share, 6),
            "dark_run_columns": self.dark_run_columns,
            "range_noise_m": None if self.range_noise_m is None else round(self.range_noise_m, 6),
            "dropped": dict(self.dropped),
            "beams_checked": self.beams_checked,
            "beam_faults": [b.to_dict() for b in self.beam_faults],
            "range_noise_limit_m": self.range_noise_limit_m,
        }


def _beam_faults(table: CorridorTable, counts: np.ndarray, incl: tuple[float, ...], min_beam_share: float,
                 max_beam_off_share: float) -> list[BeamFault]:
    """The must-hit beams failing a per-beam test, from the kernel's counts (the tests on every
    segment at once; a BeamFault only for the few that fail, in segment order)."""
    n = np.diff(table.seg_start)
    valid, beyond, high, supported, supported_valid = counts[:, :5].T
    # (int × float comparisons as in Python: the counts are exact in float64)
    sup_dead = (supported >= MIN_SUPPORTED_CELLS) & (supported_valid < min_beam_share * supported)
    must = table.seg_must & ~sup_dead
    dead = must & (valid < min_beam_share * n)
    far = must & (beyond > max_beam_off_share * n)
    above = must & (high > max_beam_off_share * n)
    out: list[BeamFault] = []
    for s in np.flatnonzero(sup_dead | dead | far | above).tolist():
        row, cells = int(table.seg_row[s]), int(n[s])
        deg = math.degrees(incl[row])
        if sup_dead[s]:
            out.append(BeamFault(row, deg, "dead", int(supported[s]), int(supported[s] - supported_valid[s])))
            continue
        if dead[s]:
            out.append(BeamFault(row, deg, "dead", cells, cells - int(valid[s])))
        if far[s]:
            out.append(BeamFault(row, deg, "beyond", cells, int(beyond[s])))
        if above[s]:
            out.append(BeamFault(row, deg, "ground_high", cells, int(high[s])))
    return _widespread_ground_high(out, int(np.count_nonzero(table.seg_must & (n > 0))))


def _widespread_ground_high(faults: list[BeamFault], n_must: int) -> list[BeamFault]:
    """Keep the "ground above the model" faults only when at least half the must-hit beams show
    them: a road above every modelled road (a range scale < 1) lifts them all, while the foot of an
    obstacle a few metres ahead that the detector labels ground lifts only the steepest beams —
    an obstacle, not a sensor fault (it was seen: the golden exp1 ss-s2m episode, 1.5 m short)."""
    high = [f for f in faults if f.test == "ground_high"]
    if 2 * len(high) >= max(n_must, 2):
        return faults
    return [f for f in faults if f.test != "ground_high"]


def _rows_text(faults: list[BeamFault]) -> str:
    rows = [f.row for f in faults]
    if len(rows) <= 6:
        return ", ".join(str(r) for r in rows)
    return f"{', '.join(str(r) for r in rows[:5])}, … ({len(rows)} beams)"


_TEST_TEXT = {
    "dead": "dead beam: returns in {ret} of {cells} corridor cells where it must (need {share:.0%})",
    "beyond": "returns beyond the road model (farther than any modelled road allows) in {bad} of {cells} corridor cells",
    "ground_high": "ground above the road model (nearer than any modelled road allows) in {bad} of {cells} corridor cells",
}


def beam_fault_reason(faults: list[BeamFault], min_beam_share: float, road: RoadModel,
                      noise_m: float) -> str:
    """One line naming the failing beams per test (first beam's counts as the example)."""
    parts = []
    for test in ("dead", "beyond", "ground_high"):
        fs = [f for f in faults if f.test == test]
        if not fs:
            continue
        f0 = fs[0]
        what = _TEST_TEXT[test].format(ret=f0.cells - f0.count, bad=f0.count, cells=f0.cells, share=min_beam_share)
        parts.append(f"beam row {_rows_text(fs)} ({f0.inclination_deg:.2f}°…): {what}")
    model = (f"road model: grade ≤ {road.relative_grade:.0%}, pitch ± {math.degrees(road.pitch_tolerance_rad):g}°, "
             f"noise ± {noise_m:g} m")
    return "; ".join(parts) + f" ({model})"


def noise_estimate_limit_m(bound_m: float) -> float:
    """The largest robust noise estimate (median |Δr| of azimuth neighbours · 1.4826/√2) that range
    errors within the guarantee's bound |e| ≤ ``bound_m`` can produce on a smooth surface, m:
    |Δe| ≤ 2·bound, so the estimate is ≤ 2·bound·1.4826/√2 ≈ 2.1·bound. A larger estimate cannot
    come from noise inside the bound the derivation uses (one source: ``range_noise_bound_m``);
    bounded worst-case noise with alternating signs reaches it and must pass (issue 18 item 5)."""
    return 2.0 * float(bound_m) * MAD_TO_SIGMA


def sensor_noise_limit_m(spec) -> float:
    """The noise estimate the health check accepts for ``spec``'s sensor by default, m:
    :func:`noise_estimate_limit_m` of the detection guarantee's bound (``lidar.ground``)."""
    return noise_estimate_limit_m(range_noise_bound_m(spec))


@lru_cache(maxsize=16)
def monitored_road(road: RoadModel) -> RoadModel:
    """The wedge the per-beam tests use: the road model's, widened by the sensor's stated inclination
    error bound (``lidar.ground.ANGLE_NOISE_BOUND_RAD``, the one the noise_aware derivation carries):
    a return's ray is off its beam's by up to that angle, which moves its road hit like a pitch does;
    without it bounded angle noise on a flat model reads as "beyond the road model"."""
    return replace(road, pitch_tolerance_rad=float(road.pitch_tolerance_rad) + ANGLE_NOISE_BOUND_RAD)


def _verdict(expected: int, n_valid: int, share: float, dark: int, noise: float | None, faults: list[BeamFault],
             min_valid_share: float, max_dark_columns: int, limit: float | None, beam_text) -> tuple[Verdict, str]:
    what = f"{n_valid}/{expected} corridor cells valid ({share:.0%}, need {min_valid_share:.0%})"
    if not expected:
        return "blind", "no corridor cell is expected from this geometry (no downward beam in range)"
    if n_valid == 0:
        return "blind", f"blind frame: {what}"
    if share < min_valid_share:
        return "dropout", f"dropout: {what}"
    if dark > max_dark_columns:
        return "blackout", f"sector blackout: {dark} adjacent dark columns ahead (> {max_dark_columns}); {what}"
    if any(f.test == "dead" for f in faults):
        return "dead_beam", f"{beam_text()}; {what}"
    if limit is not None and noise is not None and noise > limit:  # before off_model: noise also scatters far
        return "noisy", (f"range noise {noise:.3f} m > {limit:.4f} m (the most that errors within the detection "
                         f"guarantee's noise bound can give); {what}")
    if faults:
        return "off_model", f"{beam_text()}; {what}"
    return "ok", what


__all__ = ["RANGE_USE", "BeamFault", "FrameHealth", "SENSOR_BOUND", "Verdict", "beam_fault_reason", "corridor_cells",
           "monitored_road", "noise_estimate_limit_m", "sensor_noise_limit_m"]
