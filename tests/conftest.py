"""Shared test fixtures.

The real nuScenes sweep and sensor tables live in ``../shared/data`` beside the checkout
(CI lays a copy there too).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.exists():
        pytest.fail(f"shared data folder not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def nuscenes_sweep(shared_data: Path) -> Path:
    return shared_data / "nuscenes-demo" / "LIDAR_TOP.pcd.bin"


@pytest.fixture(scope="session")
def nuscenes_annotations(shared_data: Path) -> Path:
    return shared_data / "nuscenes-demo" / "annotations.json"
