"""Statistics of the fault-regions study: Wilson intervals, rate cells and the Theorem 4 ordering
check (paper Theorem 4; docs/beyond-the-paper.md), and the study's error type."""

from __future__ import annotations

import math
from typing import Any, Mapping

from synsimplex.errors import Error
from synsimplex.validation import is_integer


class StudyError(Error, ValueError):
    """Bad study input; the message names the field and the value."""


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (default 95 %, z = 1.96).

    Returns ``(low, high)`` in [0, 1]; ``(0.0, 1.0)`` when ``n == 0`` (nothing known).
    Raises :class:`StudyError` for k outside [0, n] or a non-positive z.
    """
    if not (is_integer(k) and is_integer(n)):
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


def _truthy(v: Any) -> bool:
    return v is True or (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0) or str(v).lower() == "true"
