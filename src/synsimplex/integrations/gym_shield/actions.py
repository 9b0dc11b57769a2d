"""Validation of the policy's actions before anything moves (docs/integrations.md "Gymnasium
shield", "Bad actions"). A bad action is refused with a :class:`ShieldError` naming the action and
the expected space — never coerced (2.5 → 2, ``True`` → 1) and never left to fail deep inside
highway-env with a ``TypeError`` or ``IndexError``. The env is not stepped when an action is refused.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from synsimplex.integrations.gym_shield.config import ShieldError
from synsimplex.validation import BOOL_TYPES, is_integer


def _kind(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of dtype {value.dtype} and shape {value.shape}"
    return f"a {type(value).__name__}"


def discrete_action(action: Any, actions: Mapping[int, str], *, where: str = "action") -> int:
    """The meta-action index of ``action`` as a Python int.

    Accepted: an int, a numpy integer, or an integer array holding one element (what a vectorised
    policy returns, e.g. ``np.array([1])``). Refused: booleans, floats (also 2.0: an integral
    float is a policy bug, not an index), strings, and indices outside the space.
    """
    n = len(actions)
    expected = (
        f"expected an integer in 0..{n - 1} of the env's action space Discrete({n}): "
        + ", ".join(f"{i}={name}" for i, name in sorted(actions.items()))
    )
    value = action
    if isinstance(action, np.ndarray):
        if action.size != 1 or action.dtype.kind not in "iu":
            raise ShieldError(f"{where} {action!r} ({_kind(action)}) is not a meta-action: {expected}")
        value = action.reshape(()).item()
    if isinstance(value, BOOL_TYPES) or not is_integer(value):
        raise ShieldError(f"{where} {action!r} ({_kind(action)}) is not a meta-action: {expected}")
    index = int(value)
    if index not in actions:
        raise ShieldError(f"{where} {action!r} is out of range: {expected}")
    return index


def continuous_action(action: Any, shape: tuple[int, ...], names: tuple[str, ...], *, where: str = "action") -> np.ndarray:
    """``action`` as a float64 array of the Box's ``shape`` with finite entries (highway-env clips
    them to its ranges). Refused: another shape, non-numeric or boolean entries, NaN or ±inf."""
    expected = f"expected {shape[0]} finite number(s) ({', '.join(names)}) of shape {shape}"
    try:
        arr = np.asarray(action)
    except (TypeError, ValueError):
        raise ShieldError(f"{where} {action!r} is not an array of numbers: {expected}") from None
    if arr.dtype.kind not in "iuf":
        raise ShieldError(f"{where} {action!r} ({_kind(arr)}) is not an array of numbers: {expected}")
    if arr.shape != tuple(shape):
        raise ShieldError(f"{where} {action!r} has shape {arr.shape}: {expected}")
    out = arr.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise ShieldError(f"{where} {action!r} has a non-finite entry: {expected}")
    return out
