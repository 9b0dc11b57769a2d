"""Braking envelope and speed cap of the AV safety layer: D_b(v) for the brake profile,
adjust(d), the braking-zone criticality test, Ver's stopping horizon and v_max_safe.

Paper §Application to AVs ("Safety Layer") and docs/design.md "Safety layer" / "LiDAR safety
perception — v_max_safe"; docs/safety.md "Latency chain and brake profile". The numbers default to
Perception Simplex's override decision (``data/sensors/apollo-lgsvl-32.json``,
``override_decision``): guaranteed braking deceleration 7.0 m/s², control latency 0.01 s,
distance adjustment adjust(d) = 0.95·d − 0.1 m, contact tolerance 0.1 m.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from synsimplex import libm


#: Perception Simplex override-decision numbers (apollo-lgsvl-32.json "override_decision").
PS_BRAKE_DECEL_MPS2 = 7.0
PS_CONTROL_LATENCY_S = 0.01
PS_COVERAGE_LIMIT = 0.75
PS_ADJUST_SCALE = 0.95
PS_ADJUST_OFFSET_M = 0.1
PS_CONTACT_TOLERANCE_M = 0.1

#: Ver's defaults: the plan path must start within this of the ego, m; slack of the speed-cap test, m/s
PATH_START_TOLERANCE_M = 0.5
SPEED_TOLERANCE_MPS = 1e-6


def check_number(name: str, value: Any, *, lo: float = 0.0, lo_open: bool = False, allow_inf: bool = False) -> float:
    """Validate a scalar: a real number (not bool), finite unless ``allow_inf``, ≥ lo (or > lo)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (not allow_inf and not math.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if (v <= lo) if lo_open else (v < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    return v


def _check_array(name: str, value: Any) -> np.ndarray:
    """Validate a scalar or array of non-negative finite numbers; returns float64 array (a
    numpy float64 scalar for a plain number: the per-tick hot path skips the array checks)."""
    if type(value) is float or type(value) is int:
        if 0.0 <= value < math.inf:  # False for NaN
            return np.float64(value)
    arr = np.asarray(value, dtype=np.float64) if not isinstance(value, (bool, np.bool_)) else None
    if arr is None or arr.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return arr


def _out(arr: np.ndarray) -> Any:
    return float(arr) if arr.ndim == 0 else arr


def braking_distance(v_mps: Any, a_brake_mps2: float, latency_s: float, ramp_s: float = 0.0, *,
                     downhill_mps2: float = 0.0) -> Any:
    """D_b(v), m: distance travelled from the moment an obstacle is sensed until standstill
    (docs/design.md "Braking zone"; docs/safety.md "Latency chain and brake profile"). The speed stays
    v during the total latency τ (``latency_s``: frame age + detection deadline + control period
    + actuator dead time, s); then the deceleration ramps linearly from 0 to ``a`` (m/s²) over
    ``ramp_s`` (s, jerk a/ramp_s) and stays at ``a``:

    * ramp_s = 0: D_b = v·τ + v²/(2a) (Perception Simplex);
    * v ≥ a·T/2 (the ramp ends before standstill): D_b = v·τ + v²/(2a) + v·T/2 − a·T²/24;
    * v < a·T/2 (standstill during the ramp, at t* = √(2vT/a)): D_b = v·τ + (2/3)·v·t*.

    On a downhill (``downhill_mps2`` = g·sin(atan(grade)) > 0, m/s², < a; issue 18) gravity acts
    through the whole profile: the net deceleration is a·t/T − g on the ramp and a − g after it
    (:func:`ramp_distance`). The latency term stays v·τ: the speed governor keeps the speed ≤ its
    cap through τ (docs/safety.md "Speed cap"), and the braking zone evaluates D_b at the speed
    bound of :func:`zone_speed_mps`, which covers the rise during τ.

    ``v_mps`` may be a scalar (returns float) or an array (returns an array).
    """
    v = _check_array("v_mps", v_mps)
    a = check_number("a_brake_mps2", a_brake_mps2, lo_open=True)
    tau = check_number("latency_s", latency_s)
    ramp = check_number("ramp_s", ramp_s)
    g = check_downhill(downhill_mps2, a)
    if ramp == 0.0 and g == 0.0:
        return _out(v * tau + v * v / (2.0 * a))
    return _out(v * tau + ramp_distance(v, a, ramp, downhill_mps2=g))


def check_downhill(downhill_mps2: Any, a_brake_mps2: float) -> float:
    """Validate the downhill pull g·sin(atan(grade)) (m/s², ≥ 0 and < the braking deceleration:
    else there is no braking guarantee); returns it as a float."""
    g = check_number("downhill_mps2", downhill_mps2)
    if g >= a_brake_mps2:
        raise ValueError(f"downhill_mps2 must be < a_brake_mps2 = {a_brake_mps2!r} (no braking guarantee), got {downhill_mps2!r}")
    return g


def ramp_distance(v_mps: Any, a: float, ramp_s: float, *, downhill_mps2: float = 0.0) -> Any:
    """Distance (m) from brake onset (after the dead time) to standstill at speed v (m/s) for a
    linear deceleration ramp 0 → ``a`` (m/s²) over ``ramp_s`` (s) then full deceleration; the
    integral of v(t) = v − a·t²/(2T) on the ramp and v₁ − a·t after it (:func:`braking_distance`).
    With a downhill pull g = ``downhill_mps2`` (m/s²): v(t) = v + g·t − a·t²/(2T) on the ramp
    (the speed still rises while a·t/T < g), v₁ = v + g·T − a·T/2 at its end, then v₁ − (a − g)·t.
    Numbers are not validated (the callers have)."""
    v = np.asarray(v_mps, dtype=np.float64)
    g = float(downhill_mps2)
    if g != 0.0:
        return _out(_graded_ramp(v, a, ramp_s, g))
    if ramp_s <= 0.0:
        return _out(v * v / (2.0 * a))
    full = v * v / (2.0 * a) + v * ramp_s / 2.0 - a * ramp_s * ramp_s / 24.0
    in_ramp = (2.0 / 3.0) * v * np.sqrt(np.maximum(2.0 * v * ramp_s / a, 0.0))
    return _out(np.where(v >= a * ramp_s / 2.0, full, in_ramp))


def _graded_ramp(v: Any, a: float, ramp: float, g: float) -> Any:
    """:func:`ramp_distance` with the downhill pull g > 0 (m): v scalar or array (numpy)."""
    if ramp <= 0.0:
        return v * v / (2.0 * (a - g))
    v1 = v + g * ramp - a * ramp / 2.0
    full = v * ramp + g * ramp * ramp / 2.0 - a * ramp * ramp / 6.0 + np.maximum(v1, 0.0) ** 2 / (2.0 * (a - g))
    # standstill inside the ramp: a·t²/(2T) − g·t − v = 0
    t = (g + np.sqrt(g * g + 2.0 * a * np.maximum(v, 0.0) / ramp)) * ramp / a
    in_ramp = v * t + g * t * t / 2.0 - a * libm.power(t, 3.0) / (6.0 * ramp)
    return np.where(v1 > 0.0, full, in_ramp)


def braking_terms(v_mps: float, a_brake_mps2: float, latency_s: float, ramp_s: float, *,
                  downhill_mps2: float = 0.0) -> dict:
    """The parts of D_b(v) (m) at one speed: ``latency_distance_m`` = v·τ, ``ramp_distance_m``
    (travelled during the ramp), ``full_decel_distance_m`` (after it), ``braking_distance_m``
    (their sum), and ``stops_during_ramp`` (with the downhill pull ``downhill_mps2``, m/s²)."""
    v, a, tau, ramp, g = float(v_mps), float(a_brake_mps2), float(latency_s), float(ramp_s), float(downhill_mps2)
    if ramp > 0.0 and g == 0.0 and v < a * ramp / 2.0:
        t_stop = math.sqrt(2.0 * v * ramp / a)
        ramp_d, full_d, during = v * t_stop - a * t_stop**3 / (6.0 * ramp), 0.0, True
    elif ramp > 0.0 and g > 0.0 and v + g * ramp - a * ramp / 2.0 <= 0.0:
        t_stop = (g + math.sqrt(g * g + 2.0 * a * v / ramp)) * ramp / a
        ramp_d, full_d, during = v * t_stop + g * t_stop**2 / 2.0 - a * t_stop**3 / (6.0 * ramp), 0.0, True
    else:
        ramp_d = v * ramp + g * ramp * ramp / 2.0 - a * ramp * ramp / 6.0
        v1 = v + g * ramp - a * ramp / 2.0
        full_d, during = v1 * v1 / (2.0 * (a - g)), False
    return {"latency_distance_m": v * tau, "ramp_distance_m": ramp_d, "full_decel_distance_m": full_d,
            "braking_distance_m": v * tau + ramp_d + full_d, "stops_during_ramp": during}


def max_speed_within(distance_m: float, a_brake_mps2: float, latency_s: float, ramp_s: float = 0.0, *,
                     downhill_mps2: float = 0.0) -> float:
    """The largest v (m/s) with D_b(v) ≤ ``distance_m`` (m) for this brake profile (the inverse
    of :func:`braking_distance`, which increases with v): closed form on the full-deceleration
    branch of the flat profile, bisection when the stop falls inside the ramp or on a downhill
    (``downhill_mps2``, m/s²). 0 for a distance ≤ 0."""
    d = check_number("distance_m", distance_m, lo=-math.inf)
    a = check_number("a_brake_mps2", a_brake_mps2, lo_open=True)
    tau = check_number("latency_s", latency_s)
    ramp = check_number("ramp_s", ramp_s)
    g = check_downhill(downhill_mps2, a)
    if d <= 0.0:
        return 0.0
    if g > 0.0:
        lo, hi = 0.0, 1.0
        while _db(hi, a, tau, ramp, g) <= d:
            hi *= 2.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if _db(mid, a, tau, ramp, g) <= d:
                lo = mid
            else:
                hi = mid
        return lo
    # v²/(2a) + v·(τ + T/2) − a·T²/24 = d
    tau_eff = tau + ramp / 2.0
    v = a * (-tau_eff + math.sqrt(tau_eff * tau_eff + 2.0 * (d + a * ramp * ramp / 24.0) / a))
    if ramp == 0.0 or v >= a * ramp / 2.0:
        return v
    lo, hi = 0.0, a * ramp / 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if float(mid * tau + ramp_distance(mid, a, ramp)) <= d:
            lo = mid
        else:
            hi = mid
    return lo


def zone_speed_mps(v_mps: float, cap_mps: float, rise_mps: float) -> float:
    """The speed (m/s) the braking zone evaluates D_b at (issue 18; docs/safety.md "Braking zone"):
    the most the speed can be when the brake starts to act if the layer lets this tick's command
    pass — ``v_mps`` plus ``rise_mps`` (m/s: full throttle and the downhill pull over one control
    period, then the pull over the actuator dead time), and never above the speed governor's cap
    ``cap_mps`` (inf without one): max(v, min(cap, v + rise)). A speed already above the cap is
    taken as it is. On validated floats."""
    return max(v_mps, min(cap_mps, v_mps + rise_mps))


def adjust_distance(d_m: Any, scale: float = PS_ADJUST_SCALE, offset_m: float = PS_ADJUST_OFFSET_M) -> Any:
    """adjust(d) = scale·d − offset (Perception Simplex margin: 0.95·d − 0.1 m), m.

    The measured distance is shrunk by 5 % and 0.1 m to absorb range and localisation error.
    """
    d = _check_array("d_m", d_m)
    s = check_number("scale", scale, lo_open=True)
    o = check_number("offset_m", offset_m)
    return _out(s * d - o)


def inverse_adjust_distance(y_m: Any, scale: float = PS_ADJUST_SCALE, offset_m: float = PS_ADJUST_OFFSET_M) -> Any:
    """The measured distance d with adjust(d) = y: (y + offset)/scale, m."""
    y = np.asarray(y_m, dtype=np.float64)
    if not np.all(np.isfinite(y)):
        raise ValueError(f"y_m must be finite, got {y_m!r}")
    s = check_number("scale", scale, lo_open=True)
    o = check_number("offset_m", offset_m)
    return _out((y + o) / s)


def is_critical(
    distance_m: Any,
    v_mps: Any,
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2,
    latency_s: float = PS_CONTROL_LATENCY_S,
    front_overhang_m: float = 0.0,
    lookahead_m: Any = 0.0,
    *,
    scale: float = PS_ADJUST_SCALE,
    offset_m: float = PS_ADJUST_OFFSET_M,
    ramp_s: float = 0.0,
    downhill_mps2: float = 0.0,
) -> Any:
    """An obstacle at horizontal distance ``distance_m`` (sensor → closest point, m) is critical
    when adjust(d) − front_overhang ≤ D_b(v) + lookahead (docs/design.md "Braking zone"; S2M adds the
    look-ahead band ``lookahead_m``, m; D_b for the brake ramp ``ramp_s``, s, and the downhill pull
    ``downhill_mps2``, m/s²: :func:`braking_distance`).
    Broadcasts over arrays; returns bool or a bool array.
    """
    d = _check_array("distance_m", distance_m)
    oh = check_number("front_overhang_m", front_overhang_m)
    la = _check_array("lookahead_m", lookahead_m)
    gap = adjust_distance(d, scale, offset_m) - oh
    need = np.asarray(braking_distance(v_mps, a_brake_mps2, latency_s, ramp_s, downhill_mps2=downhill_mps2)) + la
    out = np.asarray(gap) <= need
    return bool(out) if out.ndim == 0 else out


def critical_bands(
    distances_m: Sequence[float], v: float, a: float, tau: float, oh: float, lookahead_m: float, s: float, o: float,
    ramp_s: float = 0.0,
    downhill_mps2: float = 0.0,
) -> list[tuple[bool, bool]]:
    """(critical, in band) of each distance (m): :func:`is_critical` without and with the
    look-ahead ``lookahead_m`` (m), the safety layer's one criticality test (docs/design.md "Braking
    zone"; ``downhill_mps2``: :func:`braking_distance`). Every number is checked as is_critical
    checks it (ValueError naming it); the operations are is_critical's in its order, so the same booleans."""
    for k, d in enumerate(distances_m):
        check_number(f"distance_m[{k}]", d)
    oh = check_number("front_overhang_m", oh)
    lookahead_m = check_number("lookahead_m", lookahead_m)
    v = check_number("v_mps", v)
    a = check_number("a_brake_mps2", a, lo_open=True)
    tau = check_number("latency_s", tau)
    s = check_number("scale", s, lo_open=True)
    o = check_number("offset_m", o)
    ramp_s = check_number("ramp_s", ramp_s)
    return bands_of(distances_m, _db(v, a, tau, ramp_s, check_downhill(downhill_mps2, a)), lookahead_m, s, o, oh)


def bands_of(distances_m: Sequence[float], db: float, lookahead_m: float, s: float, o: float,
             oh: float) -> list[tuple[bool, bool]]:
    """:func:`critical_bands` on validated numbers with D_b = ``db`` (m) already computed (issue 19:
    the safety layer's assess stage computes D_b once per tick): the same operations, the same booleans."""
    need, need_band = db + 0.0, db + lookahead_m
    out = []
    for d in distances_m:
        gap = s * d - o - oh
        out.append((gap <= need, gap <= need_band))
    return out


def stopping_horizon_m(
    v_mps: float,
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2,
    latency_s: float = PS_CONTROL_LATENCY_S,
    front_overhang_m: float = 0.0,
    lookahead_m: float = 0.0,
    *,
    scale: float = PS_ADJUST_SCALE,
    offset_m: float = PS_ADJUST_OFFSET_M,
    ramp_s: float = 0.0,
    downhill_mps2: float = 0.0,
) -> float:
    """Arc length (m) of the plan path that must be free for Ver: the reference point travels H
    with H + overhang = adjust⁻¹(D_b(v) + lookahead + overhang) (D_b with the brake ramp
    ``ramp_s``, s: :func:`braking_distance`).

    Why the inverse adjust: then a straight path is rejected exactly when an obstacle on it is
    critical by the Perception Simplex rule (adjust(d) − overhang ≤ D_b + lookahead), so Ver is
    never less conservative than PS along the path.
    """
    oh = check_number("front_overhang_m", front_overhang_m)
    la = check_number("lookahead_m", lookahead_m)
    v = check_number("v_mps", v_mps)
    # the checks (and their order) of braking_distance, then of inverse_adjust_distance
    a = check_number("a_brake_mps2", a_brake_mps2, lo_open=True)
    y = stopping_reach(v, a, check_number("latency_s", latency_s), oh, la, check_number("ramp_s", ramp_s),
                       check_downhill(downhill_mps2, a))
    return stopping_horizon_from_reach(y, oh, check_number("scale", scale, lo_open=True), check_number("offset_m", offset_m))


def _db(v: float, a: float, tau: float, ramp: float, g: float = 0.0) -> float:
    """D_b(v) on validated floats (braking_distance's operations in its order: the same float);
    ``g`` the downhill pull, m/s²."""
    if g != 0.0:
        try:
            return v * tau + _graded_ramp_float(v, a, ramp, g)
        except OverflowError:  # a float ** past 1.8e308 raises where numpy gives inf: take numpy's value
            return v * tau + float(_graded_ramp(v, a, ramp, g))
    if ramp == 0.0:
        return v * tau + v * v / (2.0 * a)
    if v >= a * ramp / 2.0:
        return v * tau + (v * v / (2.0 * a) + v * ramp / 2.0 - a * ramp * ramp / 24.0)
    return v * tau + (2.0 / 3.0) * v * math.sqrt(2.0 * v * ramp / a)


def _graded_ramp_float(v: float, a: float, ramp: float, g: float) -> float:
    """:func:`_graded_ramp` of one float v (m/s), in plain float arithmetic (issue 19: numpy's
    scalar operations cost ~11 us per D_b, ~600 times per campaign episode): the same operations
    in the same order (numpy's scalar sqrt and power are libm's, as here), the branch np.where
    picks, so the same float (tests/safety/test_braking_scalar.py); a power past the float range
    raises OverflowError here (numpy: inf), which :func:`_db` answers with the numpy form."""
    if ramp <= 0.0:
        return v * v / (2.0 * (a - g))
    v1 = v + g * ramp - a * ramp / 2.0
    if v1 > 0.0:
        return v * ramp + g * ramp * ramp / 2.0 - a * ramp * ramp / 6.0 + max(v1, 0.0) ** 2 / (2.0 * (a - g))
    t = (g + math.sqrt(g * g + 2.0 * a * max(v, 0.0) / ramp)) * ramp / a
    return v * t + g * t * t / 2.0 - a * t ** 3 / (6.0 * ramp)


def stopping_reach(v: float, a: float, tau: float, oh: float, la: float, ramp: float = 0.0, g: float = 0.0) -> float:
    """D_b(v) + lookahead + overhang, m, on validated floats (v, a, τ, overhang, look-ahead,
    brake ramp, downhill pull g as braking_distance validates them; the same float as
    braking_distance); non-finite → inverse_adjust_distance's error. Ver's stopping horizon
    (:func:`stopping_horizon_m`)."""
    y = _db(v, a, tau, ramp, g) + la + oh
    if not math.isfinite(y):
        raise ValueError(f"y_m must be finite, got {y!r}")
    return y


def stopping_horizon_from_reach(y: float, oh: float, s: float, o: float) -> float:
    """:func:`stopping_horizon_m` from y = :func:`stopping_reach`: adjust⁻¹(y) − overhang, m."""
    return max(0.0, (y + o) / s - oh)


def speed_cap(
    spec: Any,
    h_min_m: float,
    a_brake_mps2: float = PS_BRAKE_DECEL_MPS2,
    latency_s: float = PS_CONTROL_LATENCY_S,
    *,
    front_overhang_m: float = 0.0,
    scale: float = PS_ADJUST_SCALE,
    offset_m: float = PS_ADJUST_OFFSET_M,
    include_period: bool = False,
    ramp_s: float = 0.0,
    latency_terms: dict | None = None,
    **kwargs: Any,
) -> Any:
    """v_max_safe of the sensor for obstacles of height ≥ ``h_min_m`` (m): a ``SafeSpeed`` with
    every term (docs/design.md "v_max_safe"; :func:`synsimplex.lidar.detectability.v_max_safe`): the
    largest v with D_b(v) ≤ adjust(d_det) − overhang for the brake profile (:func:`braking_distance`
    with ``ramp_s``, s; :func:`max_speed_within`).

    ``latency_s`` is the *total* latency τ (LiDAR period included), s, so that the safety layer's
    τ and the cap's τ are the same number — or, with ``include_period=True``, the processing +
    actuation part only and the spec's period is added. ``latency_terms`` (name → s, summing to τ)
    are added to the terms as ``latency_terms``; the terms also hold ``brake_ramp_s`` and the parts
    of D_b(v_max) (:func:`braking_terms`). ``kwargs`` (the detector ``config``, width, gap, the
    ``road`` model) go to ``v_max_safe`` and must match the detector's configuration. On a graded
    ``road`` (the default RoadModel; ``RoadModel.flat()`` = the flat analysis) d_det is the road's
    worst case and gravity on the steepest downhill, g = g₀·sin(atan(grade_max)), acts through the
    whole brake profile (issue 18; :func:`braking_distance` with ``downhill_mps2``): the terms'
    ``a_brake_mps2`` is the full deceleration a − g, ``a_brake_nominal_mps2`` the given a.
    """
    from synsimplex.lidar.detectability import SafeSpeed, v_max_safe

    check_number("h_min_m", h_min_m, lo_open=True)
    a = check_number("a_brake_mps2", a_brake_mps2, lo_open=True)
    ramp = check_number("ramp_s", ramp_s)
    base = v_max_safe(
        spec,
        h_min_m,
        a,
        check_number("latency_s", latency_s),
        (scale, offset_m),
        front_overhang_m=check_number("front_overhang_m", front_overhang_m),
        include_period=bool(include_period),
        **kwargs,
    )
    terms = dict(base.terms)
    tau = float(terms["tau_s"])
    g = float(terms.get("downhill_decel_loss_mps2", 0.0))  # gravity on the road model's steepest downhill
    # the ramp with gravity through it (net a·t/T − g, then a − g); without a ramp the lidar
    # analysis' v·τ + v²/(2(a − g)) is the same D_b
    v = max_speed_within(float(terms["available_m"]), a, tau, ramp, downhill_mps2=g) if ramp > 0.0 else base.v_max_mps
    terms.update(braking_terms(v, a, tau, ramp, downhill_mps2=g))
    terms["brake_ramp_s"] = ramp
    terms["v_max_kmh"] = v * 3.6
    if latency_terms is not None:
        parts = {k: float(x) for k, x in latency_terms.items()}
        terms["latency_terms"] = parts
        if not include_period:  # the LiDAR-period term is the frame age of the chain
            terms["lidar_period_s"] = parts.get("frame_age_s", 0.0)
            terms["latency_s"] = tau - terms["lidar_period_s"]
    return SafeSpeed(v_max_mps=v, terms=terms)
