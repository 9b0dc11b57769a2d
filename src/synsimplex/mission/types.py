"""The value types of the ML / safety interface (frames, units and the types themselves:
:mod:`synsimplex.safety.interface`, where they moved so that the safety layer does not import
upwards). Re-exported here: every ``synsimplex.mission.types`` import keeps working."""

from __future__ import annotations

from synsimplex.safety.interface import *  # noqa: F401,F403
from synsimplex.safety.interface import __all__  # noqa: F401
from synsimplex.safety.interface import _check_unit  # noqa: F401
