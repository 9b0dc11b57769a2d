"""Distributions of the scenario files (docs/simulator.md "Scenario files"): a randomized
quantity is a plain number (constant) or one of ``{dist: uniform, low, high}``,
``{dist: normal, mean, std, low, high}`` (truncated by resampling; bounds default to mean ± 3 std)
and ``{dist: choice, values, weights}``. :func:`support` gives the range a distribution can
produce (validation checks it), :func:`draw` one sample.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator


class FrozenModel(BaseModel):
    """Base of every scenario-file model: immutable, unknown keys rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid")


_Model = FrozenModel  # the name before the split


class Uniform(FrozenModel):
    """Uniform on [low, high]."""

    dist: Literal["uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _order(self) -> "Uniform":
        if not (math.isfinite(self.low) and math.isfinite(self.high)) or self.low > self.high:
            raise ValueError(f"uniform needs finite low <= high, got low={self.low!r}, high={self.high!r}")
        return self


class Normal(FrozenModel):
    """Normal(mean, std) truncated to [low, high] (default mean ± 3 std) by resampling."""

    dist: Literal["normal"]
    mean: float
    std: float = Field(ge=0.0)
    low: float | None = None
    high: float | None = None

    @model_validator(mode="after")
    def _bounds(self) -> "Normal":
        lo, hi = self.bounds()
        if not (math.isfinite(self.mean) and math.isfinite(self.std)) or not lo <= self.mean <= hi:
            raise ValueError(f"normal needs finite mean within [low, high], got mean={self.mean!r}, bounds=({lo}, {hi})")
        return self

    def bounds(self) -> tuple[float, float]:
        lo = self.mean - 3 * self.std if self.low is None else self.low
        hi = self.mean + 3 * self.std if self.high is None else self.high
        return float(lo), float(hi)


class Choice(FrozenModel):
    """One of ``values`` (optionally weighted)."""

    dist: Literal["choice"]
    values: tuple[Any, ...] = Field(min_length=1)
    weights: tuple[float, ...] | None = None

    @model_validator(mode="after")
    def _weights(self) -> "Choice":
        if self.weights is not None:
            if len(self.weights) != len(self.values) or any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
                raise ValueError(f"choice weights must be {len(self.values)} non-negative numbers with a positive sum, got {self.weights!r}")
        return self


Dist = Annotated[Union[Uniform, Normal, Choice], Field(discriminator="dist")]
Number = Union[float, Dist]


def support(d: Any) -> tuple[float, float]:
    """(min, max) a distribution can produce."""
    if isinstance(d, Uniform):
        return d.low, d.high
    if isinstance(d, Normal):
        return d.bounds()
    if isinstance(d, Choice):
        vals = [float(v) for v in d.values]
        return min(vals), max(vals)
    return float(d), float(d)


def draw(d: Any, rng: np.random.Generator) -> Any:
    """One sample of a distribution (a constant is returned as is)."""
    if isinstance(d, Uniform):
        return float(rng.uniform(d.low, d.high))
    if isinstance(d, Normal):
        lo, hi = d.bounds()
        if d.std == 0:
            return float(d.mean)
        for _ in range(10000):
            x = float(rng.normal(d.mean, d.std))
            if lo <= x <= hi:
                return x
        return float(min(max(d.mean, lo), hi))
    if isinstance(d, Choice):
        p = None if d.weights is None else np.asarray(d.weights, float) / sum(d.weights)
        return d.values[int(rng.choice(len(d.values), p=p))]
    return d


def check_support(name: str, d: Any, *, lo: float | None = None, lo_open: bool = False, hi: float | None = None) -> None:
    """ValueError naming ``name`` unless every value ``d`` can produce is a finite number in the
    bounds (``lo`` closed unless ``lo_open``, ``hi`` closed)."""
    try:
        a, b = support(d)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {d!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{name} must be finite, got {d!r}")
    if lo is not None and (a <= lo if lo_open else a < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo} for every value, but it can be {a!r}")
    if hi is not None and b > hi:
        raise ValueError(f"{name} must be <= {hi} for every value, but it can be {b!r}")



#: the name before the split
_check_support = check_support


def support_validator(field_name: str, label: str | None = None, **bounds: Any) -> Any:
    """A pydantic field validator of ``field_name`` that runs :func:`check_support` with
    ``bounds`` (``lo``, ``lo_open``, ``hi``) and names the field ``label`` (default
    ``field_name``) in its message; None passes (the field's type says whether None is allowed)."""
    name = label or field_name

    def check(cls: Any, v: Any) -> Any:
        if v is not None:
            check_support(name, v, **bounds)
        return v

    return field_validator(field_name)(check)
