"""What numpy knows of this CPU (its private ``_multiarray_umath`` attributes, read in one place
for the determinism tests: tests/test_libm.py, tests/test_planar.py)."""

from __future__ import annotations

import numpy as np


def cpu_features() -> dict[str, bool]:
    """numpy's ``__cpu_features__`` (feature name → present), empty where this numpy's layout
    does not have it (cannot tell)."""
    try:
        return dict(np._core._multiarray_umath.__cpu_features__)
    except AttributeError:
        return {}


def cpu_dispatch() -> list[str]:
    """numpy's ``__cpu_dispatch__`` (the targets its loops were built for), empty where unknown."""
    try:
        return list(np._core._multiarray_umath.__cpu_dispatch__)
    except AttributeError:
        return []
