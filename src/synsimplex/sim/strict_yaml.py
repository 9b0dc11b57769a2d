"""The YAML reader of scenario and campaign files: duplicate keys are an error (plain PyYAML keeps
the last silently) and so is nesting deeper than :data:`MAX_YAML_DEPTH`."""

from __future__ import annotations

from typing import Any

import yaml


#: libyaml's safe loader when the wheel has it (the same YAML 1.1 resolution, ~10x faster: a
#: 10,000-draw campaign parses 100,000 override values up front)
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


#: deepest nesting of mappings/lists accepted in a scenario or campaign file (the shipped ones use 4)
MAX_YAML_DEPTH = 32


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (plain PyYAML keeps the last silently)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    out: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in out
        except TypeError:
            raise yaml.constructor.ConstructorError(None, None, f"unhashable mapping key {key!r}",
                                                    key_node.start_mark) from None
        if duplicate:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def _depth(obj: Any, limit: int) -> int:
    """Nesting depth of mappings/lists, counted up to ``limit + 1`` (iteratively: no recursion)."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, (dict, list, tuple)):
            deepest = max(deepest, d)
            if deepest > limit:
                return deepest
            stack.extend((v, d + 1) for v in (node.values() if isinstance(node, dict) else node))
    return deepest


def strict_yaml_load(text: str) -> Any:
    """Parse a scenario or campaign file: duplicate keys are an error (``yaml.YAMLError`` naming
    the key and line), and so is nesting deeper than :data:`MAX_YAML_DEPTH` (``ValueError``; a
    deeper document would exhaust the parser's recursion)."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except RecursionError:
        raise ValueError(f"nested more than {MAX_YAML_DEPTH} levels deep") from None
    if _depth(data, MAX_YAML_DEPTH) > MAX_YAML_DEPTH:
        raise ValueError(f"nested more than {MAX_YAML_DEPTH} levels deep")
    return data
