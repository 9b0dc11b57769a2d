"""The per-frame hook: during ``env.step`` the ego's class is swapped for a subclass whose
``step()`` asks the shield first, so the safety layer filters every *simulation* frame, not only
the policy's. A weak registry maps vehicles to shields, so copies of the ego (highway-env's
planners deep-copy vehicles) drive unshielded instead of dragging the wrapper along.
"""

from __future__ import annotations

import weakref
from typing import Any

_HOOKED: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()  # vehicle -> shield
_SHIELDED_CLASSES: dict[type, type] = {}


def _shielded_step(self: Any, dt: float) -> None:
    base = type(self).__mro__[1]
    shield = _HOOKED.get(self)
    if shield is None:
        return base.step(self, dt)
    return shield._filtered_step(self, base, float(dt))


def _shielded_class(base: type) -> type:
    if base not in _SHIELDED_CLASSES:
        _SHIELDED_CLASSES[base] = type(
            f"Shielded{base.__name__}", (base,), {"step": _shielded_step, "__module__": __name__, "_synsimplex_base": base}
        )
    return _SHIELDED_CLASSES[base]


def unshielded_class(cls: type) -> type:
    """The vehicle class under a shielded subclass (``cls`` itself when not shielded)."""
    return cls._synsimplex_base if cls in _SHIELDED_CLASSES.values() else cls  # type: ignore[attr-defined]
