"""The one-column model behind h_req(x) (docs/detectability.md, "Derivation (one column)",
"Exactness", "The `noise_aware` ground remover"): the beam table and thresholds of one analysis,
the non-ground run a column holds at a face range ρ, and its exact supremum over a window of ρ.
Split from ``detectability.py`` (issue 14); private to the analysis, which re-exports the names
its tests use.

**A road of constant relative slope** (issue 18; docs/detectability.md "Road model"): the road
z = −H + s·ρ (sensor frame, s = tan of its slope relative to the sensor's horizontal plane, a
grade or a pitch) is the flat model under the shear (ρ, z) → (ρ, z − s·ρ): heights above the road
under the face are H + ρ·(tan β − s), ground returns at ρ_g = H / (s − tan β), while the ground
rule still reads the sensor frame — the ground → face test compares |z' + s·(ρ − ρ_g)| with
tanθ·|ρ − ρ_g|, the noise slacks use the sensor-frame heights, and the ``noise_aware`` restart
references move: the last ground return (z' ≤ tol − s·(ρ − ρ_g)) and, when the lowest pixel is not
within the tolerance of the plane z = −H (it is not "anchored", ``ground.py``), the plane itself:
face returns within the tolerance of −H restart, a band around z' = −s·ρ. ``slope=0`` is the
flat analysis exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from synsimplex import libm
from synsimplex.lidar.ground import ANGLE_NOISE_BOUND_RAD, range_noise_bound_m
from synsimplex.lidar.ground_methods import ground_method as registered_ground_method
from synsimplex.lidar.sensors import LidarSpec, horizontal_range_limits

#: ``noise_aware``: the lowest-pixel / restart tolerance the analysis assumes (DetectorConfig default)
NOISE_AWARE_TOL_M = 0.2
#: windows are widened by this much (m) so that float32 rounding of a return at a breakpoint
#: cannot flip a decision outside the analysed interval
ROUNDING_M = 1e-3


# --------------------------------------------------------------------------------------------
# one-column geometry
@dataclass(frozen=True, eq=False)
class _Geometry:
    """Beam table and thresholds of one analysis (rows = spec order, top beam first)."""

    height_m: float
    gap_m: float
    tan_thr: float
    tanb: np.ndarray  # (R,) tan of the inclinations
    cosb: np.ndarray  # (R,)
    min_range_m: float
    max_range_m: float
    ground_valid: np.ndarray  # (R,) the beam's ground return exists within the range limits
    rho_ground: np.ndarray  # (R,) horizontal distance of that ground return, m (inf if none)
    breakpoints: np.ndarray  # sorted ρ where the one-column structure may change, m
    extra_rows: int  # 1 for the smoothed method (one beam higher)
    noise_m: float = 0.0  # noise_aware: the range-error bound σ (m); 0 = noise-free verified rule
    angle_noise_rad: float = 0.0  # noise_aware: the inclination-error bound σ_a (rad)
    sinb: np.ndarray | None = None  # (R,) |sin| of the inclinations (noise slacks)
    restart_tol_m: float = -1.0  # noise_aware: face returns at most this high may restart as ground
    slope: float = 0.0  # the road's slope relative to the sensor, Δz/Δρ (tanb is relative to the road)
    plane_band: bool = False  # noise_aware, s < 0: the lowest pixel may be unanchored (plane restarts)
    # a grade change (crest / sag) at ``knot_m`` before the face (:func:`_knot_geometry`); None = a
    # constant slope. ``height_m`` is then the height H' of the sensor above the face's road line
    # z = −H' + s·ρ continued back to ρ = 0, ``sensor_height_m`` the true H (the plane z = −H of
    # the walk's restart test), ``ground_offset_m`` each beam's ground return above that line (m;
    # 0 past the knot) and ``rho_hit`` its first ground hit (a beam stopped by the road before the
    # face returns no face point, even where the continued line lies below it)
    knot_m: float | None = None
    sensor_height_m: float = 0.0
    ground_offset_m: np.ndarray | None = None
    rho_hit: np.ndarray | None = None
    # (R,) the horizontal ranges whose slant range ρ / cos β lies within the range limits, exactly
    # (sensors.horizontal_range_limits): the face test compares ρ with them instead of dividing every probe
    rho_slant_lo: np.ndarray | None = None
    rho_slant_hi: np.ndarray | None = None


def _pair_slack(sigma, sigma_a, tan_thr, sin_a, cos_a, rho_a, z_a, sin_b, cos_b, rho_b, z_b):
    """Worst-case slack (m) of the noise-aware pair test for returns on beams a, b (|sin|, cos of
    the inclinations; horizontal ranges ρ and |z| in the sensor frame, m) with range errors
    |e| ≤ σ and inclination errors |δ| ≤ σ_a: each return's height is off by at most
    ε_z = σ|sin| + σ_a·ρ and its range by ε_ρ = σ·cos + σ_a·|z| (``ground._noise_slack``); the test
    ``|Δz| − Σε_z < tanθ·(|Δρ| + Σε_ρ)`` can then pass for a true segment with
    |Δz| < tanθ·|Δρ| + slack, slack = 2·Σε_z + 2·tanθ·Σε_ρ (the errors move Δz and Δρ by up to
    Σε_z, Σε_ρ, and the test grants them again). 0 when σ = σ_a = 0."""
    ez = sigma * (sin_a + sin_b) + sigma_a * (rho_a + rho_b)
    er = sigma * (cos_a + cos_b) + sigma_a * (z_a + z_b)
    return 2.0 * ez + 2.0 * tan_thr * er


def _noise_breakpoints(H, tan_thr, sigma, sig_a, tanb, sinb, cosb) -> list[np.ndarray]:
    """``noise_aware`` only: ρ where a face return reaches the restart height (tol + 2σ + 2σ_a·ρ
    above the reference: the ground, or a swallowed face return f) and where a pair of adjacent
    face rows reaches its slack (all linear in ρ)."""
    atan_b = np.abs(tanb)
    base = NOISE_AWARE_TOL_M + 2.0 * sigma
    with np.errstate(divide="ignore", invalid="ignore"):
        dtan = tanb[:, None] - tanb[None, :] - 2.0 * sig_a
        pa = _pair_slack(sigma, 0.0, tan_thr, sinb[:-1], cosb[:-1], 0.0, 0.0, sinb[1:], cosb[1:], 0.0, 0.0)
        pb = _pair_slack(0.0, sig_a, tan_thr, 0.0, 0.0, 1.0, atan_b[:-1], 0.0, 0.0, 1.0, atan_b[1:])
        return [(base - H) / (tanb - 2.0 * sig_a), (base / np.where(dtan > 0, dtan, np.nan)).ravel(),
                pa / (tanb[:-1] - tanb[1:] - pb)]


@dataclass(frozen=True, eq=False)
class _Rule:
    """The detector's thresholds one analysis reads (shared by every geometry of it)."""

    tan_thr: float  # tan of the ground angle θ
    noisy: bool  # the method's flat test allows the sensor's stated error bounds
    sigma: float  # range-error bound σ, m (0 when not noisy)
    sig_a: float  # inclination-error bound σ_a, rad (0 when not noisy)
    sinb: np.ndarray  # (R,) |sin| of the inclinations (noise slacks)
    extra_rows: int  # 1 for the smoothed method


def _rule(spec: LidarSpec, ground_angle_deg: float, ground_method: str) -> _Rule:
    method = registered_ground_method(ground_method)
    noisy = bool(method.noise_bounds)
    return _Rule(tan_thr=math.tan(math.radians(ground_angle_deg)), noisy=noisy,
                 sigma=range_noise_bound_m(spec) if noisy else 0.0, sig_a=ANGLE_NOISE_BOUND_RAD if noisy else 0.0,
                 sinb=np.abs(np.sin(spec.inclinations)), extra_rows=method.face_rows_lost)


def _rule_fields(spec: LidarSpec, rule: _Rule, gap_m: float) -> dict:
    """The :class:`_Geometry` fields every geometry of one analysis shares."""
    lo, hi = horizontal_range_limits(spec)
    return dict(gap_m=float(gap_m), tan_thr=rule.tan_thr, min_range_m=float(spec.min_range_m), rho_slant_lo=lo,
                rho_slant_hi=hi, max_range_m=float(spec.max_range_m), extra_rows=rule.extra_rows, noise_m=rule.sigma,
                angle_noise_rad=rule.sig_a, sinb=rule.sinb,
                restart_tol_m=NOISE_AWARE_TOL_M + 2.0 * rule.sigma if rule.noisy else -1.0)


@lru_cache(maxsize=256)
def _geometry(spec: LidarSpec, ground_angle_deg: float, gap_m: float, ground_method: str,
              slope: float = 0.0) -> _Geometry:
    """The beam table and thresholds of one analysis on a road of constant relative slope
    ``slope`` (Δz/Δρ, sensor frame; 0 = the flat plane z = −H), see the module docstring."""
    beta = spec.inclinations
    tan_s, cosb = libm.tan(beta), np.cos(beta)
    s = float(slope)
    tanb = tan_s - s  # relative to the road: face heights H + ρ·tanb above the road under the face
    H = float(spec.mount_height_m)
    down = tanb < 0
    with np.errstate(divide="ignore"):
        rho_g = np.where(down, H / np.where(down, -tanb, 1.0), np.inf)
        slant_g = rho_g / cosb
    ground_valid = down & (slant_g >= spec.min_range_m) & (slant_g <= spec.max_range_m)
    rule = _rule(spec, ground_angle_deg, ground_method)
    tan_thr, noisy, sigma, sig_a, sinb = rule.tan_thr, rule.noisy, rule.sigma, rule.sig_a, rule.sinb
    atan_b = np.abs(tan_s)
    bps: list[np.ndarray] = []
    with np.errstate(divide="ignore", invalid="ignore"):
        # a beam enters / leaves the face: z_i(ρ) = gap
        bps.append((gap_m - H) / tanb)
        # a face return enters / leaves the range limits (slant = ρ / cos β)
        bps.append(spec.min_range_m * cosb)
        bps.append(spec.max_range_m * cosb)
        # the kink of |ρ − ρ_g| of every ground return
        bps.append(rho_g)
        # α(ground return of beam g → face return of beam f) = θ, both branches of |ρ − ρ_g|:
        # H + ρ·tan β_f = tanθ·(ρ − ρ_g)  and  H + ρ·tan β_f = tanθ·(ρ_g − ρ)
        rg = rho_g[ground_valid][:, None]
        tf = tan_s[None, :]
        # sensor-frame Δz = (H − s·ρ_g) + ρ·tan β_f (flat: H + ρ·tan β_f); the test's both signs of
        # Δz and of ρ − ρ_g: a·Δz − slack(ρ) = b·tanθ·(ρ − ρ_g), slack = A + B·ρ (_pair_slack)
        sg, cg = sinb[ground_valid][:, None], cosb[ground_valid][:, None]
        zg = np.abs(H - s * rg)  # |z| of the ground return in the sensor frame
        slack_a = _pair_slack(sigma, sig_a, tan_thr, sg, cg, rg, zg, sinb[None, :], cosb[None, :], 0.0, 0.0)
        slack_b = _pair_slack(0.0, sig_a, tan_thr, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, atan_b[None, :])
        # (flat: Δz > 0 always, the a = +1 branches, in the flat analysis' own float operations)
        bps.append(((H - slack_a + tan_thr * rg) / (tan_thr - tf + slack_b)).ravel())
        bps.append(((tan_thr * rg - H + slack_a) / (tan_thr + tf - slack_b)).ravel())
        if s != 0.0:
            for b in (1.0, -1.0):
                bps.append(((slack_a - b * tan_thr * rg - (H - s * rg)) / (tf - slack_b - b * tan_thr)).ravel())
                bps.append(((slack_a - b * tan_thr * rg + (H - s * rg)) / (-tf - slack_b - b * tan_thr)).ravel())
            bps.append(((s * rg - H) / tf).ravel())  # Δz = 0
        if noisy:
            bps.extend(_noise_breakpoints(H, tan_thr, sigma, sig_a, tanb, sinb, cosb))
            if s != 0.0:
                bps.extend(_slope_restart_breakpoints(H, s, sigma, sig_a, tanb, rho_g[ground_valid]))
    allb = np.concatenate(bps)
    allb = np.unique(allb[np.isfinite(allb) & (allb > 0)])
    return _Geometry(
        height_m=H, tanb=tanb, cosb=cosb, ground_valid=ground_valid, rho_ground=rho_g, breakpoints=allb,
        slope=s, plane_band=bool(noisy and s < 0.0 and _maybe_unanchored(H, s, sigma, rho_g[ground_valid])),
        **_rule_fields(spec, rule, gap_m),
    )


def _knot_hits(tan_s: np.ndarray, H: float, s0: float, s1: float, knot_m: float):
    """Each beam's first ground hit on the two-segment road through (0, −H): slope ``s0`` up to
    ``knot_m``, ``s1`` beyond (sensor frame). Returns (ρ_hit, offset): the hit's horizontal range
    (m, inf where the beam never meets the road) and its height above the far segment's line
    continued back, (s0 − s1)·(ρ − knot) before the knot, 0 past it."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d0 = s0 - tan_s
        rho0 = np.where(d0 > 0.0, H / np.where(d0 > 0.0, d0, 1.0), np.inf)
        before = rho0 <= knot_m
        lead = H + knot_m * (tan_s - s0)  # the beam's height above the road at the knot (> 0 if not before)
        d1 = s1 - tan_s
        rho1 = np.where(d1 > 0.0, knot_m + lead / np.where(d1 > 0.0, d1, 1.0), np.inf)
    rho_hit = np.where(before, rho0, rho1)
    offset = (s0 - s1) * (np.where(before, rho0, knot_m) - knot_m)
    return rho_hit, offset


@lru_cache(maxsize=512)
def _knot_geometry(spec: LidarSpec, ground_angle_deg: float, gap_m: float, ground_method: str,
                   slope_before: float, slope_after: float, knot_m: float) -> _Geometry:
    """The one-column geometry of a face *past* a grade change (docs/detectability.md "Road model",
    "Grade changes ahead"): the road rises at ``slope_before`` from the ego's ground contact to
    ``knot_m`` (m), then at ``slope_after`` (relative slopes Δz/Δρ, sensor frame; a crest when it
    falls). The face stands on the far segment, so heights above the road under it are those of a
    sensor at H' = H − (s0 − s1)·knot above that segment's line; the ground returns lie on the
    actual road: before the knot they sit (s0 − s1)·(ρ_g − knot) off the line (``ground_offset_m``)
    and a beam stopped there returns no face point. Every equation of :func:`_geometry` in its
    general form (the ground return's sensor-frame depth −z_g instead of H − s·ρ_g); valid for
    face ranges ρ ≥ knot only (the caller restricts the windows)."""
    beta = spec.inclinations
    tan_s, cosb = libm.tan(beta), np.cos(beta)
    s0, s1, k = float(slope_before), float(slope_after), float(knot_m)
    H = float(spec.mount_height_m)
    Hp = H - (s0 - s1) * k
    tanb = tan_s - s1
    rho_g, e = _knot_hits(tan_s, H, s0, s1, k)
    slant_g = rho_g / cosb
    ground_valid = np.isfinite(rho_g) & (slant_g >= spec.min_range_m) & (slant_g <= spec.max_range_m)
    rule = _rule(spec, ground_angle_deg, ground_method)
    tan_thr, noisy, sigma, sig_a, sinb = rule.tan_thr, rule.noisy, rule.sigma, rule.sig_a, rule.sinb
    atan_b = np.abs(tan_s)
    rg, ev = rho_g[ground_valid][:, None], e[ground_valid][:, None]
    depth = Hp - s1 * rg - ev  # −z_g: the ground return's depth below the sensor, m
    tf = tan_s[None, :]
    sg, cg = sinb[ground_valid][:, None], cosb[ground_valid][:, None]
    base = NOISE_AWARE_TOL_M + 2.0 * sigma
    bps: list[np.ndarray] = []
    with np.errstate(divide="ignore", invalid="ignore"):
        bps += [(gap_m - Hp) / tanb, spec.min_range_m * cosb, spec.max_range_m * cosb, rho_g]
        slack_a = _pair_slack(sigma, sig_a, tan_thr, sg, cg, rg, np.abs(depth), sinb[None, :], cosb[None, :], 0.0, 0.0)
        slack_b = _pair_slack(0.0, sig_a, tan_thr, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, atan_b[None, :])
        for b in (1.0, -1.0):  # ± Δz (= depth + ρ·tan β_f) − slack = b·tanθ·(ρ − ρ_g)
            bps.append(((slack_a - b * tan_thr * rg - depth) / (tf - slack_b - b * tan_thr)).ravel())
            bps.append(((slack_a - b * tan_thr * rg + depth) / (-tf - slack_b - b * tan_thr)).ravel())
        bps.append((-depth / tf).ravel())  # Δz = 0
        if noisy:
            bps.extend(_noise_breakpoints(Hp, tan_thr, sigma, sig_a, tanb, sinb, cosb))
            # restart edges: the ground-return reference e − s1·(ρ − ρ_g) and the plane z = −H
            t = tanb[None, :]
            bps.append(((base + s1 * rg + ev - Hp) / (t - 2.0 * sig_a + s1)).ravel())
            for sign in (1.0, -1.0):
                bps.append((sign * base - H) / (tan_s - sign * 2.0 * sig_a))
    allb = np.concatenate([np.ravel(b) for b in bps])
    allb = np.unique(allb[np.isfinite(allb) & (allb > 0)])
    low = np.flatnonzero(ground_valid)
    # the lowest pixel: the lowest beam's ground return; unanchored if it can miss the plane test
    unanchored = bool(low.size and abs(H + rho_g[low[-1]] * tan_s[low[-1]]) >= NOISE_AWARE_TOL_M - 2.0 * sigma)
    return _Geometry(
        height_m=Hp, tanb=tanb, cosb=cosb, ground_valid=ground_valid, rho_ground=rho_g, breakpoints=allb,
        slope=s1, plane_band=bool(noisy and unanchored),
        knot_m=k, sensor_height_m=H, ground_offset_m=e, rho_hit=rho_g,
        **_rule_fields(spec, rule, gap_m),
    )


def _maybe_unanchored(H: float, s: float, sigma: float, rho_valid: np.ndarray) -> bool:
    """Can the lowest pixel of a column (the lowest beam's ground return, at the largest valid
    ground-return row) miss the ``noise_aware`` plane test |z + H| ≤ tol (then the walk's restart
    reference stays the plane z = −H)? Its height is −H + s·ρ_low, ± 2σ for noise."""
    if rho_valid.size == 0:
        return False
    return abs(s) * float(np.min(rho_valid)) >= NOISE_AWARE_TOL_M - 2.0 * sigma


def _slope_restart_breakpoints(H, s, sigma, sig_a, tanb, rho_valid) -> list[np.ndarray]:
    """``noise_aware`` on a slope: ρ where a face return (H + ρ·tanb above the road) reaches a
    restart edge — the ground-return reference's tol' + 2σ_a·ρ − s·(ρ − ρ_g), the plane's
    ±tol' ± 2σ_a·ρ − s·ρ (tol' = tol + 2σ); all linear in ρ."""
    base = NOISE_AWARE_TOL_M + 2.0 * sigma
    t = tanb[None, :]
    rg = rho_valid[:, None]
    out = [((base + s * rg - H) / (t - 2.0 * sig_a + s)).ravel()]
    for sign in (1.0, -1.0):
        out.append((sign * base - H) / (tanb + s - sign * 2.0 * sig_a))
    return out


def _structure(geo: _Geometry, rho: np.ndarray, plane: str = "") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one-column state at horizontal face ranges ``rho`` (n,).

    Returns (covered (n,) bool, start_row (n,) int, top_valid_row (n,) int): the row where the
    non-ground face run starts (after the method's extra row) and the highest valid face row.
    Rows are spec rows (0 = top beam); ``covered`` is False when there is no valid ground return
    below the face or no valid face return. ``plane`` (``noise_aware`` on a falling road, module
    docstring): "" = the lowest pixel is anchored (the restart references are the ground returns
    and a swallowed f1); "below" / "above" = it is not (the reference is the plane z = −H): no
    restart below its band (the caller checks the run stays below it) / every face return up to
    the band's top restarts.
    """
    n_rows = geo.tanb.shape[0]
    z = geo.height_m + rho[:, None] * geo.tanb[None, :]  # face height of every beam, m
    face = z >= geo.gap_m
    if geo.rho_hit is not None:  # past a grade change: a beam the road stopped before ρ hits no face
        face &= rho[:, None] <= geo.rho_hit[None, :]
    r = rho[:, None]
    if geo.rho_slant_lo is not None:  # min_range ≤ ρ / cos β ≤ max_range, without the divisions
        face_valid = face & (r >= geo.rho_slant_lo[None, :]) & (r <= geo.rho_slant_hi[None, :])
    else:
        slant = r / geo.cosb[None, :]
        face_valid = face & (slant >= geo.min_range_m) & (slant <= geo.max_range_m)
    below_valid = ~face & geo.ground_valid[None, :]
    g = _first_row(below_valid, n_rows)  # highest valid return below the face
    f1 = _last_row(face_valid)  # lowest valid face return
    top_valid = _first_row(face_valid, n_rows)
    covered = (g < n_rows) & (f1 >= 0)
    if geo.extra_rows:
        # smoothed: the lowest pixel takes the α of the segment above it, so with a single ground
        # return below the face that pixel can carry a face-like α and seed the BFS flood
        covered &= below_valid.sum(axis=1) >= 2
    gi = np.minimum(g, n_rows - 1)
    fi = np.maximum(f1, 0)
    dz = z[np.arange(rho.shape[0]), fi]  # height above the road under the face (ground return: 0)
    s = geo.slope
    run = rho - geo.rho_ground[gi]
    drho = np.abs(run)
    # exactly ground.py's test: ground while |Δz| < tanθ·|Δρ| (sensor frame: Δz = z' + s·Δρ);
    # noise_aware: while it could be for some errors within the bounds (_pair_slack)
    sinb, sig, sig_a = geo.sinb, geo.noise_m, geo.angle_noise_rad
    # the ground return's height above the face's road line (0 on a constant slope; a grade
    # change before the face moves it by (s0 − s1)·(ρ_g − knot))
    off = 0.0 if geo.ground_offset_m is None else geo.ground_offset_m[gi]
    slack = _pair_slack(sig, sig_a, geo.tan_thr, sinb[gi], geo.cosb[gi], geo.rho_ground[gi],
                        np.abs(geo.height_m - s * geo.rho_ground[gi] - off), sinb[fi], geo.cosb[fi], rho,
                        np.abs(rho * (geo.tanb[fi] + s)))
    swallowed = np.abs(dz + s * run - off) - slack < geo.tan_thr * drho
    start = np.where(swallowed, f1 - 1, f1) - geo.extra_rows
    if geo.restart_tol_m >= 0.0:
        # noise_aware restarts on face returns within the tolerance of the ground plane (their
        # noisy height included): the non-ground run starts at the lowest face row above it
        # the restart reference is the last ground pixel: a ground return (height 0) or the
        # swallowed first face return; heights compared with noise on both (restart_tol = tol + 2σ)
        # on a slope the ground-return reference sits s·(ρ − ρ_g) below / above the road under the
        # face (sensor-frame heights are compared); a swallowed f1 may be z_ref while z_low stays
        # at the ground return, so both count
        ground_ref = -s * run + off
        ref = np.where(swallowed, np.maximum(dz, ground_ref), ground_ref)
        if plane == "below":  # unanchored, the run below the plane band: no restart there
            ref = np.full(rho.shape, -np.inf)
        elif plane == "above":  # unanchored: the plane z = −H is the reference, −s·ρ above the road
            ref = -s * rho + _plane_offset(geo)
        cut_h = geo.restart_tol_m + 2.0 * sig_a * rho + ref
        cut = _last_row(face_valid & (z > cut_h[:, None]))
        start = np.minimum(start, cut)
        covered &= cut >= 0
        # the run's first row s is compared by the flat test with the face row below it when that
        # one was eaten (swallowed or restarted): that pair must fail the noisy test, else s is
        # ground, the walk's reference moves up to it and restarts could climb the face. (Above
        # s the walk is stopped: the flat test is not applied again, only the restart test.)
        n = rho.shape[0]
        s_row = np.clip(start, 0, n_rows - 2)
        below = s_row + 1
        eaten_face = (below <= f1) & face_valid[np.arange(n), below]
        spacing = z[np.arange(n), s_row] - z[np.arange(n), below]
        pair_slack = _pair_slack(sig, sig_a, geo.tan_thr, sinb[s_row], geo.cosb[s_row], rho,
                                 np.abs(rho * geo.tanb[s_row]), sinb[below], geo.cosb[below], rho,
                                 np.abs(rho * geo.tanb[below]))
        covered &= ~eaten_face | (spacing > pair_slack)
    covered &= start >= top_valid
    return covered, start, top_valid


# _structure's beam reductions on (n, R) masks: the integers of a min / max over an int64 copy
# (np.where(mask, rows, …)) at a fraction of the memory traffic (the cold analysis is mostly these)
def _first_row(mask: np.ndarray, none: int) -> np.ndarray:
    """Per row of ``mask`` (n, R): the first True column, ``none`` where there is none (int64)."""
    i = mask.argmax(axis=1)
    return np.where(mask[np.arange(mask.shape[0]), i], i, none)


def _last_row(mask: np.ndarray) -> np.ndarray:
    """Per row of ``mask`` (n, R): the last True column, −1 where there is none (int64)."""
    n_cols = mask.shape[1]
    if n_cols < 255:  # column numbers 1 … R fit a uint8
        return (mask * _column_numbers(n_cols)).max(axis=1, initial=0).astype(np.int64) - 1
    return np.where(mask, np.arange(n_cols), -1).max(axis=1, initial=-1)


@lru_cache(maxsize=8)
def _column_numbers(n_cols: int) -> np.ndarray:
    return np.arange(1, n_cols + 1, dtype=np.uint8)


def _plane_offset(geo: _Geometry) -> float:
    """Height (m) of the plane z = −H above the face's road line at ρ = 0: H' − H past a grade
    change, 0 on a constant slope."""
    return 0.0 if geo.knot_m is None else geo.height_m - geo.sensor_height_m


def _z(geo: _Geometry, row: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Face height (m above ground) of beam ``row`` at horizontal range ``rho``."""
    return geo.height_m + rho * geo.tanb[np.clip(row, 0, geo.tanb.shape[0] - 1)]


def _window_sup(
    geo: _Geometry,
    lo: np.ndarray,
    hi: np.ndarray,
    rows_needed: np.ndarray,
    connect: np.ndarray,
) -> np.ndarray:
    """Exact sup over ρ ∈ [lo, hi] of the face-top height that gives every column at ρ at least
    ``rows_needed`` non-ground face rows (and, where ``connect``, a row shared by all columns).

    All arguments are (W,) arrays; returns (W,) heights, m (inf where no guarantee).

    Where the lowest pixel may be unanchored (``geo.plane_band``: a road falling away, the plane
    z = −H the restart reference, a band z' ∈ −s·ρ ± tol'), the worst of both cases: anchored, or
    unanchored with the run wholly below the band — valid where it is below the band's lower edge
    at the window's near end (the edge rises with ρ) — else above it (every face return up to the
    band's top eaten).
    """
    lo = np.maximum(lo - ROUNDING_M, 1e-6)
    hi = hi + ROUNDING_M
    anchored = _window_sup_at(geo, lo, hi, rows_needed, connect, "")
    if not geo.plane_band:
        return anchored
    below = _window_sup_at(geo, lo, hi, rows_needed, connect, "below")
    band_low = -geo.slope * lo + _plane_offset(geo) - geo.restart_tol_m - 2.0 * geo.angle_noise_rad * lo
    above = _window_sup_at(geo, lo, hi, rows_needed, connect, "above")
    return np.maximum(anchored, np.where(below < band_low, below, above))


def _window_sup_at(geo: _Geometry, lo: np.ndarray, hi: np.ndarray, rows_needed: np.ndarray,
                   connect: np.ndarray, plane: str) -> np.ndarray:
    """:func:`_window_sup` on the widened window [lo, hi] for one plane-band case."""
    bp = geo.breakpoints
    i0 = np.searchsorted(bp, lo, side="right")
    i1 = np.searchsorted(bp, hi, side="left")
    n_in = np.maximum(i1 - i0, 0)
    n_pts = n_in + 2
    w = lo.shape[0]
    win = np.repeat(np.arange(w), n_pts)
    offsets = np.concatenate(([0], np.cumsum(n_pts)))
    k = np.arange(win.shape[0]) - offsets[win]
    inner = np.clip(i0[win] + k - 1, 0, max(bp.shape[0] - 1, 0))
    pts = np.where(k == 0, lo[win], np.where(k == n_pts[win] - 1, hi[win], bp[inner] if bp.size else 0.0))
    # sub-intervals between consecutive points of the same window, probed at their midpoints;
    # the points themselves are probed too (the state exactly at a breakpoint)
    has_next = (k < n_pts[win] - 1)[:-1]
    a, b = pts[:-1][has_next], pts[1:][has_next]
    sub_win = win[:-1][has_next]
    mids = 0.5 * (a + b)
    probe_rho = np.concatenate((mids, pts))
    probe_win = np.concatenate((sub_win, win))
    left = np.concatenate((a, pts))
    right = np.concatenate((b, pts))
    # neighbouring cells' windows overlap and share most probes: evaluate each distinct ρ once
    uniq, inv = np.unique(probe_rho, return_inverse=True)
    covered, start, top_valid = (a[inv] for a in _structure(geo, uniq, plane))
    m = rows_needed[probe_win]
    def_row = start - (m - 1)
    ok = covered & (def_row >= top_valid)
    h = np.maximum(_z(geo, def_row, left), _z(geo, def_row, right))
    h = np.where(ok, h, np.inf)
    order = np.argsort(probe_win, kind="stable")
    pw = probe_win[order]
    seg = np.searchsorted(pw, np.arange(w))
    out = np.maximum.reduceat(h[order], seg)
    # connectivity: every column must contain the highest start row of the window
    s_min = np.minimum.reduceat(np.where(ok, start, np.iinfo(np.int64).max)[order], seg)
    need = connect & np.isfinite(out)
    if np.any(need):
        bad_top = np.maximum.reduceat((top_valid > s_min[probe_win])[order].astype(np.int8), seg).astype(bool)
        h_conn = np.maximum(_z(geo, s_min, lo), _z(geo, s_min, hi))
        out = np.where(need & bad_top, np.inf, out)
        out = np.where(need, np.maximum(out, h_conn), out)
    return out
