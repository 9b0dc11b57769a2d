"""The flat-plane analysis for test modules that state its numbers (issue 18 made the graded road
the detectability analysis' default; ``RoadModel.flat()`` keeps the flat numbers exactly). A module
imports :func:`flat_road` to have it autouse: analysis calls without ``road=`` are then about the
plane z = −H."""

from __future__ import annotations

import pytest

from synsimplex.lidar import detectability as D


@pytest.fixture(autouse=True)
def flat_road(monkeypatch):
    import synsimplex.lidar.detectability.curve as curve

    monkeypatch.setattr(curve, "DEFAULT_ROAD", D.RoadModel.flat())
