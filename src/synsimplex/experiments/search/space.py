"""The search space of a campaign spec: every random value a draw takes (docs/experiments.md
"Falsification by search").

A campaign draw takes its values from a numpy generator in a fixed order: the plain ranges
(``rng.uniform(lo, hi)``), the choices (``rng.integers(n)``), then the ``boundary`` section
(experiments/boundary.py: speed ratio, height margin, lateral overlap and side, reveal lag, …).
:class:`UnitRng` stands in for that generator and places each value from one coordinate of a point
``u`` in the unit cube: ``uniform(lo, hi) = lo + u_k (hi - lo)``, ``integers(n) = floor(u_k n)``.
So every numeric range and every choice of a spec is a search dimension, whatever section declares
it, without the spec code knowing about the search; :func:`search_space` finds the dimensions by
recording one draw. A uniform ``u`` gives exactly the campaign's distribution.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from synsimplex.experiments.campaign_store import CampaignError


class SearchError(CampaignError):
    """A search cannot start or go on (bad method, budget, or a spec the search cannot steer)."""


@dataclass(frozen=True)
class Dimension:
    """One random value of a draw: ``kind`` ``uniform`` (``low``, ``high``: its range) or
    ``integers`` (``high`` options: a choice or a side); ``label``: the ``--set`` keys it moves."""

    kind: str
    low: float
    high: float
    label: str = ""

    @property
    def options(self) -> int | None:
        """The number of options of an ``integers`` dimension (None for a range)."""
        return int(self.high - self.low) if self.kind == "integers" else None


class UnitRng:
    """A generator that draws value ``k`` from coordinate ``k`` of ``point`` (all 0.5 when None,
    which records the calls: :attr:`calls`). Only ``uniform`` and ``integers`` exist: a spec that
    draws otherwise cannot be searched (SearchError naming the method)."""

    def __init__(self, point: Sequence[float] | None = None) -> None:
        self.point = None if point is None else [float(x) for x in point]
        self.calls: list[Dimension] = []

    def _next(self, kind: str, low: float, high: float) -> float:
        k = len(self.calls)
        self.calls.append(Dimension(kind, float(low), float(high)))
        if self.point is None:
            return 0.5
        if k >= len(self.point):
            raise SearchError(f"the draw takes more than the {len(self.point)} values of the search space "
                              f"(value {k + 1}: {kind}({low}, {high}))")
        return min(max(self.point[k], 0.0), 1.0)

    def uniform(self, low: float = 0.0, high: float = 1.0, size: Any = None) -> float:
        if size is not None:
            raise SearchError("search cannot steer rng.uniform(size=...) (one value per call)")
        return low + self._next("uniform", low, high) * (high - low)

    def integers(self, low: int, high: int | None = None, size: Any = None) -> int:
        if size is not None:
            raise SearchError("search cannot steer rng.integers(size=...) (one value per call)")
        low, high = (0, low) if high is None else (low, high)
        n = int(high) - int(low)
        return int(low) + min(int(self._next("integers", low, high) * n), n - 1)

    def __getattr__(self, name: str) -> Any:
        raise SearchError(f"search cannot steer rng.{name} (a spec draw may use only uniform and integers)")


def search_space(spec: Any, probe: bool = True) -> list[Dimension]:
    """The dimensions of ``spec`` (a CampaignSpec): one per random value of a draw, in draw order,
    each labelled with the ``--set`` keys it moves (``probe``: one draw per dimension with that
    coordinate moved, to find them; SearchError when the spec draws nothing)."""
    base = UnitRng()
    pairs, _ = spec.draw_with_context(0, base)
    dims = base.calls
    if not dims:
        raise SearchError(f"spec {spec.name!r} draws nothing: give it ranges, choices or a boundary section to search")
    if not probe:
        return dims
    ref = dict(pairs)
    moved = []
    for k in range(len(dims)):
        point = [0.5] * len(dims)
        point[k] = 0.0
        moved.append([key for key, v in spec.draw_with_context(0, UnitRng(point))[0] if ref.get(key) != v])
    # a key every coordinate moves (the start distance that places the reveal) names none of them
    everywhere = set.intersection(*(set(m) for m in moved)) if len(moved) > 1 else set()
    out = []
    for dim, keys in zip(dims, moved):
        own = list(dict.fromkeys(k for k in keys if k not in everywhere)) or list(dict.fromkeys(keys))
        out.append(Dimension(dim.kind, dim.low, dim.high, ", ".join(own) or "(no key moves)"))
    return out


def point_values(dims: Sequence[Dimension], point: Sequence[float]) -> list[float]:
    """The value each coordinate of ``point`` places (range value, or option index)."""
    out = []
    for d, u in zip(dims, point):
        u = min(max(float(u), 0.0), 1.0)
        out.append(d.low + u * (d.high - d.low) if d.kind == "uniform" else float(min(int(u * d.options), d.options - 1)))
    return out


def is_unit_point(point: Sequence[float], n: int) -> bool:
    """``point`` has ``n`` finite coordinates in [0, 1]."""
    return len(point) == n and all(isinstance(x, (int, float)) and math.isfinite(x) and 0.0 <= x <= 1.0 for x in point)
