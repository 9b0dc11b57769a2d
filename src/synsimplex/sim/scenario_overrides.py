"""``--set key=value`` overrides of a scenario (docs/simulator.md "Scenario files"): dotted keys,
list indices as numbers, values parsed as YAML; a key that names no field of
:class:`~synsimplex.sim.scenario_config.ScenarioConfig` is refused with the known ones."""

from __future__ import annotations

from typing import Annotated, Any, Mapping, Union

from pydantic import BaseModel

from synsimplex.sim.scenario_config import ScenarioConfig, ScenarioError
from synsimplex.safe_load import load_yaml


def _parse_value(text: Any) -> Any:
    if not isinstance(text, str):
        return text
    if not text.strip():
        return ""
    # the hardened reader (synsimplex.safe_load): no aliases, bounded depth and integers, one line
    source = f"override value {text[:40]!r}" + ("…" if len(text) > 40 else "")
    return load_yaml(text, source, error=ScenarioError)


def _model_for(annotation: Any) -> list[Any]:
    """BaseModel classes reachable from a field annotation (through Optional/Union/Annotated/tuple)."""
    import typing

    out: list[Any] = []
    origin = typing.get_origin(annotation)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    for arg in typing.get_args(annotation):
        out.extend(_model_for(arg))
    if origin is Annotated:
        out.extend(_model_for(typing.get_args(annotation)[0]))
    return out


def _check_key(model: type[BaseModel], parts: list[str], full: str) -> None:
    """Raise ScenarioError if the dotted key does not name a field (free-form dicts accept anything)."""
    import typing

    if not parts:
        return
    head, rest = parts[0], parts[1:]
    fields_ = model.model_fields
    if head not in fields_:
        raise ScenarioError(f"--set {full}: unknown key {head!r}; known here: {', '.join(sorted(fields_))}")
    ann = fields_[head].annotation
    if not rest:
        return
    origin = typing.get_origin(ann)
    if ann is dict or origin is dict or (origin is Union and dict in [typing.get_origin(a) or a for a in typing.get_args(ann)]):
        return
    sub = _model_for(ann)
    if typing.get_origin(ann) is tuple or any(typing.get_origin(a) is tuple for a in typing.get_args(ann)):
        if not rest[0].isdigit():
            raise ScenarioError(f"--set {full}: {head} is a list; index it with a number (e.g. {head}.0.…)")
        rest = rest[1:]
        if not rest:
            return
    if not sub:
        raise ScenarioError(f"--set {full}: {head} is a value, it has no sub-key {rest[0]!r}")
    errors = []
    for m in sub:
        try:
            _check_key(m, rest, full)
            return
        except ScenarioError as exc:
            errors.append(str(exc))
    raise ScenarioError(errors[0])


def apply_overrides(raw: dict, overrides: Mapping[str, Any] | None) -> dict:
    """Apply ``{dotted.key: value}`` overrides to a raw scenario mapping (values parsed as YAML)."""
    data = dict(raw)
    for key, text in (overrides or {}).items():
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise ScenarioError(f"--set: malformed key {key!r}")
        parts = key.split(".")
        _check_key(ScenarioConfig, parts, key)
        value = _parse_value(text)
        node: Any = data
        for j, part in enumerate(parts[:-1]):
            where = ".".join(parts[: j + 1])
            if isinstance(node, list):
                idx = int(part)
                if not 0 <= idx < len(node):
                    raise ScenarioError(f"--set {key}: index {idx} out of range ({where} has {len(node)} entries)")
                node[idx] = dict(node[idx]) if isinstance(node[idx], dict) else node[idx]
                nxt = node[idx]
            elif isinstance(node, dict):
                cur = node.get(part)
                if cur is None:
                    cur = {}
                elif isinstance(cur, dict):
                    cur = dict(cur)
                elif isinstance(cur, (list, tuple)):
                    cur = list(cur)
                else:
                    raise ScenarioError(
                        f"--set {key}: {where} is {cur!r}, not a mapping; set {where} itself "
                        "(e.g. {dist: uniform, low: ..., high: ...})"
                    )
                node[part] = cur
                nxt = cur
            else:
                raise ScenarioError(f"--set {key}: {'.'.join(parts[:j])} is not a mapping")
            node = nxt
        last = parts[-1]
        if isinstance(node, list):
            idx = int(last)
            if not 0 <= idx < len(node):
                raise ScenarioError(f"--set {key}: index {idx} out of range")
            node[idx] = value
        else:
            node[last] = value
    return data
