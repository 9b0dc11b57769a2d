"""Overhead clearance: is an obstacle part provably above the ego's swept volume? (docs/lidar.md,
"Overhead clearance"; issue 12 item 2; paper §Application: only obstacles the ego can hit are
critical.)

Derivation (flat ground z = −H in the sensor frame, H = mount height; one azimuth column):
the part's lowest return in the column comes from beam ``b`` at horizontal distance ρ_low. What
lies *below* that return is unseen — the underside may hang lower than z_min anywhere between
beam ``b`` and the next beam down, ``b + 1`` (inclination β₊ < β_b). The only measurement that bounds
it is beam ``b + 1`` itself: if its return in the same column lies **beyond** the part's far end
ρ_far (it passed under the whole part), the segment of that ray over [ρ_near, ρ_far] is free, so
every point of the part in this column lies above the ray, whose height above the ground at ρ is
``H + ρ·tan β₊``. Over the part's depth the ray is lowest at ρ_far when β₊ < 0 (at ρ_near when
β₊ ≥ 0), hence the guaranteed underside height above ground

    u = min(z_low + H, H + ρ_worst·tan β₊),   ρ_worst = ρ_far if β₊ < 0 else ρ_near,

and the part is outside the ego's swept volume when u ≥ ego height + clearance. Without that
evidence (no lower beam, the lower beam empty — a dropout is not a pass — or its return nearer
than ρ_far: it hit something, maybe this part's lower half) nothing bounds the underside and the
part is **not** overhead. The naive test ``z_low + H ≥ ego height + clearance`` is unsound: a
part whose underside hangs between two beams has its lowest return up to ρ·(tan β_b − tan β₊)
above the underside (``tests/lidar/test_overhead.py`` builds one and shows the naive rule
calling it overhead).

What is not claimed: sloped ground (heights are above the plane z = −H), the part beyond ρ_far
(re-evaluated each frame as the ego approaches), matter between two columns (no LiDAR claim
covers that), moving obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from synsimplex.errors import Error
from synsimplex.lidar.overhead_kernels import part_pixels, worst_columns
from synsimplex.lidar.sensors import LidarSpec
from synsimplex.validation import is_real


SAME_PART_M = 0.5  # a return below within this horizontal distance of the part's depth is the part


class OverheadError(Error, ValueError):
    """Invalid overhead-clearance input; the message names the field and the value."""


@dataclass(frozen=True)
class OverheadVerdict:
    """Outcome of :func:`overhead_clearance`.

    Attributes:
        overhead: True only when the underside is proven ≥ ``required_m`` above the ground.
        underside_bound_m: guaranteed lowest height of the part above the ground (m); −inf when
            nothing bounds it.
        required_m: ego height + clearance (m).
        reason: why (for the safety layer's log).
    """

    overhead: bool
    underside_bound_m: float
    required_m: float
    reason: str


def _finite(name: str, value: object, *, min_value: float | None = None) -> float:
    if not is_real(value):
        raise OverheadError(f"overhead_clearance {name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (min_value is not None and v < min_value):
        bound = "" if min_value is None else f" and >= {min_value}"
        raise OverheadError(f"overhead_clearance {name} must be finite{bound}, got {value!r}")
    return v


def underside_bound_m(
    lowest_return_height_m: float,
    near_distance_m: float,
    far_distance_m: float,
    beam_below_rad: float,
    mount_height_m: float,
) -> float:
    """Guaranteed underside height above ground of a part whose next lower beam passed under it
    (module docstring): ``min(z_low, H + ρ_worst·tan β₊)``; m. Inputs as in :func:`overhead_clearance`."""
    rho = far_distance_m if beam_below_rad < 0.0 else near_distance_m
    return min(lowest_return_height_m, mount_height_m + rho * math.tan(beam_below_rad))


def overhead_clearance(
    lowest_return_height_m: float,
    near_distance_m: float,
    far_distance_m: float,
    beam_below_rad: float | None,
    beam_below_range_m: float | None,
    mount_height_m: float,
    ego_height_m: float,
    clearance_m: float,
) -> OverheadVerdict:
    """Decide whether one column of an obstacle part is provably above ego height + clearance.

    Args:
        lowest_return_height_m: the part's lowest return in the column, height above the ground
            plane (m; z + H in the sensor frame).
        near_distance_m, far_distance_m: horizontal distance from the sensor of the part's
            nearest and farthest return in the column (m, 0 < near ≤ far).
        beam_below_rad: inclination of the next beam below the lowest return's beam (rad), None
            when the lowest return came from the sensor's bottom beam.
        beam_below_range_m: horizontal distance of that beam's return in the same column (m),
            None when it has none (a dropout is not evidence of free space).
        mount_height_m: sensor height above the ground H (m, > 0).
        ego_height_m: the ego's height above the ground (m, > 0), incl. roof load / sensor.
        clearance_m: the stated safety clearance above the ego (m, ≥ 0).
    """
    z_low = _finite("lowest_return_height_m", lowest_return_height_m)
    near = _finite("near_distance_m", near_distance_m, min_value=0.0)
    far = _finite("far_distance_m", far_distance_m, min_value=near)
    h = _finite("mount_height_m", mount_height_m, min_value=0.0)
    required = _finite("ego_height_m", ego_height_m, min_value=0.0) + _finite("clearance_m", clearance_m, min_value=0.0)
    if beam_below_rad is not None:
        beta = _finite("beam_below_rad", beam_below_rad)
        if not (-0.5 * math.pi < beta < 0.5 * math.pi):
            raise OverheadError(f"overhead_clearance beam_below_rad must be in (-pi/2, pi/2), got {beam_below_rad!r}")
    if beam_below_rad is not None and beam_below_range_m is not None:
        _finite("beam_below_range_m", beam_below_range_m, min_value=0.0)
    return _verdict(z_low, near, far, None if beam_below_rad is None else beta,
                    None if beam_below_range_m is None else float(beam_below_range_m), h, required)


def _verdict(z_low: float, near: float, far: float, beta: float | None, below: float | None, h: float,
             required: float) -> OverheadVerdict:
    """:func:`overhead_clearance` of inputs it has checked (floats, m and rad; ``required`` = ego
    height + clearance)."""
    if beta is None:
        return OverheadVerdict(False, -math.inf, required, "lowest return on the bottom beam: nothing bounds the underside")
    if below is None:
        return OverheadVerdict(False, -math.inf, required, "the beam below has no return: no proof it passed under")
    if below <= far:
        return OverheadVerdict(
            False, -math.inf, required, f"the beam below returned at {below:.2f} m, not beyond the part ({far:.2f} m)"
        )
    u = underside_bound_m(z_low, near, far, beta, h)
    ok = u >= required
    return OverheadVerdict(ok, u, required, f"underside >= {u:.2f} m {'>=' if ok else '<'} {required:.2f} m required")


def obstacle_overhead(
    range_image, labels: np.ndarray, label: int, ego_height_m: float, clearance_m: float
) -> OverheadVerdict:
    """:func:`overhead_clearance` for every column of cluster ``label`` of a detection (its range
    image and labels); the part is overhead only when **every** column is, and the verdict
    reported is the worst column's (lowest underside bound). Flat ground at −``spec.mount_height_m``."""
    verdict = obstacles_overhead(range_image, labels, [label], ego_height_m, clearance_m)[label]
    if isinstance(verdict, OverheadError):
        raise verdict
    return verdict


def obstacles_overhead(range_image, labels: np.ndarray, wanted: list[int], ego_height_m: float,
                       clearance_m: float) -> dict[int, OverheadVerdict | OverheadError]:
    """:func:`obstacle_overhead`'s verdict for each label in ``wanted``; a label with no pixel, or
    whose verdict raises an :class:`OverheadError`, maps to that error. Every part's pixels and
    columns are searched in two kernel calls (overhead_kernels.py) where the image is the
    documented float32 one with integer labels and the scalar inputs are valid; else, and for a
    part holding a non-finite value, one part at a time by :func:`_part_overhead` (the plain
    form)."""
    fast = _batched_verdicts(range_image, labels, wanted, ego_height_m, clearance_m)
    out: dict[int, OverheadVerdict | OverheadError] = {}
    for label in wanted:
        verdict = fast.get(label) if fast is not None else None
        if verdict is None:  # (the plain form)
            rows, cols = np.nonzero(np.asarray(labels) == label)
            if len(rows) == 0:
                verdict = OverheadError(f"obstacle_overhead: no pixel carries label {label!r}")
            else:
                try:
                    verdict = _part_overhead(range_image, rows, cols, ego_height_m, clearance_m)
                except OverheadError as exc:
                    verdict = exc
        out[label] = verdict
    return out


def _batched_verdicts(range_image, labels: Any, wanted: list[int], ego_height_m: float,
                      clearance_m: float) -> dict[int, OverheadVerdict | None] | None:
    """:func:`_part_overhead` of the parts labelled ``wanted`` by
    :func:`~synsimplex.lidar.overhead_kernels.part_pixels`,
    :func:`~synsimplex.lidar.overhead_kernels.worst_columns` and the verdict of the column it names
    (None for a part the kernel leaves to the plain form, or without a pixel); None when the
    inputs are not the kernel's (then every part takes the plain form)."""
    spec: LidarSpec = range_image.spec
    xyz, range_m = range_image.xyz, range_image.range_m
    h = float(spec.mount_height_m)
    incl = np.asarray(spec.beam_inclinations_rad, dtype=np.float64)
    keys = np.asarray(wanted)
    if not (keys.ndim == 1 and keys.size and keys.dtype.kind in "iu" and isinstance(labels, np.ndarray)
            and labels.ndim == 2 and labels.dtype.kind in "iu"):
        return None
    shape = labels.shape
    lo, hi = int(keys.min()), int(keys.max())
    if (hi - lo > 4 * labels.size + 1024  # (a sparse label range: not worth a table)
            or not all(type(x) is float and 0.0 <= x < math.inf for x in (h, ego_height_m, clearance_m))
            or not (isinstance(xyz, np.ndarray) and xyz.dtype == np.float32 and xyz.shape == (*shape, 3))
            or not (isinstance(range_m, np.ndarray) and range_m.shape == shape and len(incl) == shape[0])
            or not bool(np.all(np.abs(incl) < 0.5 * math.pi))):
        return None
    parts = list(dict.fromkeys(keys.tolist()))  # (each label once)
    table = np.full(hi - lo + 1, -1, dtype=np.int64)
    table[np.asarray(parts) - lo] = np.arange(len(parts))
    rows, cols, first, last = part_pixels(labels, table, lo)
    tan_incl = np.array([math.tan(b) for b in incl.tolist()])
    required = ego_height_m + clearance_m
    plain, fl, ix = worst_columns(first, last, rows, cols, np.ascontiguousarray(xyz), range_m, incl, tan_incl, h,
                                  required, SAME_PART_M)
    out: dict[int, OverheadVerdict | None] = {}
    for p, (label, (z_low, near, far, below_rho)) in enumerate(zip(parts, fl.tolist())):
        if first[p] == last[p] or plain[p]:  # (no pixel: the plain search's error names the label as given)
            out[label] = None
        else:
            below, has_rho = int(ix[p, 1]), bool(ix[p, 2])
            # (overhead_clearance's checks hold by construction: finite, 0 <= near <= far, |beta| < pi/2)
            out[label] = _verdict(z_low, near, far, None if below < 0 else float(incl[below]),
                                  below_rho if has_rho else None, h, required)
    return out


def _part_overhead(range_image, rows: np.ndarray, cols: np.ndarray, ego_height_m: float,
                   clearance_m: float) -> OverheadVerdict:
    """:func:`obstacle_overhead` of the part whose pixels are (rows, cols), row-major."""
    spec: LidarSpec = range_image.spec
    h = float(spec.mount_height_m)
    incl = spec.beam_inclinations_rad
    xyz = range_image.xyz

    def rho_at(r: int, c: int) -> Any:  # horizontal range of one cell (the image's float type)
        return np.hypot(xyz[r, c, 0], xyz[r, c, 1])

    # horizontal ranges of the part's pixels only (was: of the whole image, once per obstacle)
    rho_pix = np.hypot(xyz[rows, cols, 0], xyz[rows, cols, 1])
    worst: OverheadVerdict | None = None
    for c in np.unique(cols):
        here = cols == c
        in_col = rows[here]
        r_low = int(in_col.max())  # rows run top-down: the largest row is the lowest beam
        rho = rho_pix[here]
        near, far = float(rho.min()), float(rho.max())
        z_low = float(xyz[in_col, c, 2].min()) + h
        # returns right below at the part's depth are the part too, whatever ground removal
        # made of them (the verified scan calls a hanging part's lowest return "flat" to the far
        # ground below it); absorbing them only lowers z_low
        while r_low + 1 < spec.n_beams and range_image.range_m[r_low + 1, c] > 0.0 and (
            near - SAME_PART_M <= rho_at(r_low + 1, c) <= far + SAME_PART_M
        ):
            r_low += 1
            near, far = min(near, float(rho_at(r_low, c))), max(far, float(rho_at(r_low, c)))
            z_low = min(z_low, float(xyz[r_low, c, 2]) + h)
        below = r_low + 1 if r_low + 1 < spec.n_beams else None
        below_range = None
        if below is not None and range_image.range_m[below, c] > 0.0:
            below_range = float(rho_at(below, c))
        v = overhead_clearance(
            z_low, near, far, None if below is None else float(incl[below]),
            below_range, h, ego_height_m, clearance_m,
        )
        if worst is None or v.underside_bound_m < worst.underside_bound_m or not v.overhead:
            worst = v
        if not v.overhead:
            break
    return worst


__all__ = ["SAME_PART_M", "OverheadError", "OverheadVerdict", "obstacle_overhead", "obstacles_overhead", "overhead_clearance",
           "underside_bound_m"]
