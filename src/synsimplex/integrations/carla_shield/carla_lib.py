"""The optional CARLA client library (extra ``carla``; docs/integrations.md "CARLA agent"): the
``carla`` module, or None where it is not installed, for the config (``lidar_transform``) and the
controls alike. On its own so that neither of those has to import the other for it.
"""

from __future__ import annotations

try:  # the CARLA client library is an optional extra
    import carla as _carla  # type: ignore[import-not-found]
except ImportError:  # pragma: no cover - exercised when the extra is absent
    _carla = None

HAVE_CARLA = _carla is not None
"""Whether the ``carla`` client package is importable (extra ``carla``)."""

__all__ = ["HAVE_CARLA"]
