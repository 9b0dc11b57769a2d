"""Number and name checks shared by every module (docs/design.md "Errors").

One place for the test written out across the code base as
``isinstance(v, bool) or not isinstance(v, (int, float, ...))``: booleans are not numbers here
(``True`` is an ``int`` to Python, never a speed or a probability to us), numpy scalars are.
Each checker returns the clean value or raises the caller's error class with a message naming
the field and the value.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from synsimplex.errors import Error

REAL_TYPES = (int, float, np.integer, np.floating)
INTEGER_TYPES = (int, np.integer)
BOOL_TYPES = (bool, np.bool_)


def is_real(value: Any) -> bool:
    """True for an int, float or numpy real scalar that is not a boolean."""
    return isinstance(value, REAL_TYPES) and not isinstance(value, BOOL_TYPES)


def is_integer(value: Any) -> bool:
    """True for an int or numpy integer scalar that is not a boolean."""
    return isinstance(value, INTEGER_TYPES) and not isinstance(value, BOOL_TYPES)


def is_finite_real(value: Any) -> bool:
    """True for a real number (:func:`is_real`) that is neither NaN nor ±inf."""
    return is_real(value) and math.isfinite(float(value))


def check_positive_fields(
    obj: Any, label: str, *, zero_ok: tuple[str, ...] = (), skip: tuple[str, ...] = (),
    error: type[Exception] = ValueError,
) -> None:
    """Every field of the dataclass ``obj`` (but ``skip``) is a finite number > 0 (≥ 0 for the
    names in ``zero_ok``); else ``error`` with ``"{label}.{name} must be a finite number, got …"``
    or ``"{label}.{name} must be > 0, got …"``. For configs whose numbers are all sizes, gains
    and durations (``control.*``, ``planner.*``)."""
    for f in dataclasses.fields(obj):
        if f.name in skip:
            continue
        value = getattr(obj, f.name)
        if not is_finite_real(value):
            raise error(f"{label}.{f.name} must be a finite number, got {value!r}")
        if value < 0 or (value == 0 and f.name not in zero_ok):
            raise error(f"{label}.{f.name} must be > 0, got {value!r}")


def _kind(value: Any) -> str:
    return "a string" if isinstance(value, str) else f"a {type(value).__name__}"


def check_real(
    name: str,
    value: Any,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    hi_open: bool = False,
    allow_inf: bool = False,
    error: type[Exception] = Error,
) -> float:
    """``value`` as a float in the interval [lo, hi] (open ends by flag); NaN is always refused,
    ±inf only with ``allow_inf``. Raises ``error`` naming ``name`` and the value."""
    if not is_real(value):
        raise error(f"{name} must be a number, got {value!r} ({_kind(value)})")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise error(f"{name} must be a finite number, got {value!r}")
    below = v <= lo if lo_open else v < lo
    above = v >= hi if hi_open else v > hi
    if below or above:
        raise error(f"{name} must be {_bounds(lo, hi, lo_open, hi_open)}, got {value!r}")
    return v


def _bounds(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    """'> 0', '<= 1' or 'in [0, 1)' for an error message."""
    if math.isinf(hi):
        return f"{'>' if lo_open else '>='} {lo:g}"
    if math.isinf(lo):
        return f"{'<' if hi_open else '<='} {hi:g}"
    return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def check_probability(name: str, value: Any, *, error: type[Exception] = Error) -> float:
    """``value`` as a float in [0, 1] (a probability)."""
    if not is_real(value):
        raise error(f"{name} must be a number in [0, 1], got {value!r} ({_kind(value)})")
    v = float(value)
    if not math.isfinite(v) or not 0.0 <= v <= 1.0:
        raise error(f"{name} must be a number in [0, 1], got {value!r}")
    return v


def check_integer(
    name: str, value: Any, *, lo: int | None = None, hi: int | None = None, error: type[Exception] = Error
) -> int:
    """``value`` as an int in [lo, hi] (booleans and integral floats refused)."""
    if not is_integer(value):
        raise error(f"{name} must be an integer, got {value!r} ({_kind(value)})")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        bounds = f">= {lo}" if hi is None else (f"<= {hi}" if lo is None else f"in [{lo}, {hi}]")
        raise error(f"{name} must be an integer {bounds}, got {value!r}")
    return v


def check_bool(name: str, value: Any, *, error: type[Exception] = Error) -> bool:
    """``value`` as a bool; only ``True``/``False`` (and numpy booleans) are accepted, not 0/1."""
    if not isinstance(value, BOOL_TYPES):
        raise error(f"{name} must be true or false, got {value!r} ({_kind(value)})")
    return bool(value)


def read_mapping_file(path: Any, what: str, *, error: type[Exception] = Error) -> Any:
    """The parsed content of a YAML or JSON file (JSON by the ``.json`` suffix, else YAML); ``error``
    naming the file when it cannot be read (``cannot read <what> 'path': reason``) or parsed or
    refused by :mod:`synsimplex.safe_load` (``path: malformed JSON|YAML at line …`` / ``path: nested
    more than 32 levels deep`` / ``path: duplicate key …``). The caller validates the mapping."""
    from pathlib import Path

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"cannot read {what} {str(p)!r}: {exc.strerror}") from None
    # the hardened reader (issue 21): depth, aliases, duplicate keys, long integers; one line
    from synsimplex.safe_load import load_json, load_yaml

    loader = load_json if p.suffix.lower() == ".json" else load_yaml
    return loader(text, str(p), error=error)


def dataclass_kwargs(
    cls: type, data: Mapping[str, Any], *, error: type[Exception] = Error, label: str = "", prefix: str = ""
) -> dict[str, Any]:
    """``data`` as keyword arguments of the dataclass ``cls``; unknown keys raise ``error`` naming
    them and the known ones (``f"{prefix}unknown {label}field(s) [...]; known: [...]"``)."""
    known = sorted(f.name for f in dataclasses.fields(cls))
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise error(f"{prefix}unknown {label}field(s) {unknown}; known: {known}")
    return dict(data)
