"""The YAML reader of scenario and campaign files: :func:`synsimplex.safe_load.load_yaml` (duplicate
keys, anchors/aliases, nesting deeper than :data:`MAX_YAML_DEPTH` and over-long integers refused
before anything is built; one-line errors). The names below stay importable for older callers."""

from __future__ import annotations

from typing import Any

import yaml

from synsimplex.safe_load import MAX_DEPTH, LoadError, depth_exceeds, load_yaml
from synsimplex.safe_load import _construct_unique_mapping as _construct_unique_mapping  # noqa: F401 - re-export
from synsimplex.safe_load import _UniqueKeyLoader as _UniqueKeyLoader  # noqa: F401 - re-export

#: libyaml's safe loader when the wheel has it (kept for callers that parse trusted snippets)
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

#: deepest nesting of mappings/lists accepted in a scenario or campaign file (the shipped ones use 4)
MAX_YAML_DEPTH = MAX_DEPTH


def _depth(obj: Any, limit: int) -> int:
    """``limit + 1`` when ``obj`` nests deeper than ``limit``, else a value <= ``limit`` (iterative)."""
    return limit + 1 if depth_exceeds(obj, limit) else limit


def strict_yaml_load(text: str, source: str = "") -> Any:
    """Parse a scenario or campaign file under :mod:`synsimplex.safe_load`'s limits; a refusal is a
    :class:`~synsimplex.safe_load.LoadError` (a ``ValueError``) with a one-line message naming the
    problem and line (and ``source`` when given)."""
    return load_yaml(text, source, error=LoadError)
