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
    cached = _SCALARS.get(text, _MISSING)
    if cached is not _MISSING:
        return cached
    # the hardened reader (synsimplex.safe_load): no aliases, bounded depth and integers, one line
    source = f"override value {text[:40]!r}" + ("…" if len(text) > 40 else "")
    value = load_yaml(text, source, error=ScenarioError)
    if isinstance(value, (str, int, float, bool, type(None))) and len(_SCALARS) < _SCALARS_MAX:
        _SCALARS[text] = value  # immutable: safe to share (a campaign parses the same values ~40x per draw)
    return value


#: parsed scalar override values by their text (a refused text raises before it is stored)
_SCALARS: dict[str, Any] = {}
_SCALARS_MAX = 65536
_MISSING = object()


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


def _check_key(model: type[BaseModel], parts: list[str], full: str) -> Any:
    """Raise ScenarioError if the dotted key does not name a field (free-form dicts accept anything).
    Returns the annotation of the field it names (None: a free-form dict's key or a list entry)."""
    import typing

    if not parts:
        return None
    head, rest = parts[0], parts[1:]
    fields_ = model.model_fields
    if head not in fields_:
        raise ScenarioError(f"--set {full}: unknown key {head!r}; known here: {', '.join(sorted(fields_))}")
    ann = fields_[head].annotation
    if not rest:
        return ann
    origin = typing.get_origin(ann)
    if ann is dict or origin is dict or (origin is Union and dict in [typing.get_origin(a) or a for a in typing.get_args(ann)]):
        return None
    sub = _model_for(ann)
    if typing.get_origin(ann) is tuple or any(typing.get_origin(a) is tuple for a in typing.get_args(ann)):
        if not rest[0].isdigit():
            raise ScenarioError(f"--set {full}: {head} is a list; index it with a number (e.g. {head}.0.…)")
        rest = rest[1:]
        if not rest:
            return None
    if not sub:
        raise ScenarioError(f"--set {full}: {head} is a value, it has no sub-key {rest[0]!r}")
    errors = []
    for m in sub:
        try:
            return _check_key(m, rest, full)
        except ScenarioError as exc:
            errors.append(str(exc))
    raise ScenarioError(errors[0])


_ADAPTERS: dict[int, Any] = {}
#: the field annotation each valid dotted key names (the model is fixed: a pure function of the key)
_KEY_ANNOTATIONS: dict[str, Any] = {}
#: (annotation, value type, value) of scalar values that passed _check_value
_VALID_SCALARS: set[tuple[int, type, Any]] = set()


def _check_value_once(annotation: Any, key: str, text: Any, value: Any) -> None:
    """:func:`_check_value`, remembered for scalar values that passed (a campaign checks the same
    few values of the same fields on every draw; a type check of an immutable value is pure)."""
    scalar = isinstance(value, (str, int, float, bool, type(None)))
    memo = (id(annotation), type(value), value) if scalar else None
    if memo is not None and memo in _VALID_SCALARS:
        return
    _check_value(annotation, key, text, value)
    if memo is not None and len(_VALID_SCALARS) < _SCALARS_MAX:
        _VALID_SCALARS.add(memo)


def _check_value(annotation: Any, key: str, text: Any, value: Any) -> None:
    """Refuse a value of the wrong type for the field ``key`` names in one plain line naming the
    key, the value and what is expected (issue 21: pydantic's own message listed the union's
    internals, ``tagged-union[function-after[_order(), Uniform],…]``). Only the type is checked
    here; ranges and cross-field rules stay with the scenario's validation."""
    from pydantic import TypeAdapter, ValidationError

    adapter = _ADAPTERS.get(id(annotation))
    if adapter is None:
        adapter = _ADAPTERS.setdefault(id(annotation), TypeAdapter(annotation))
    try:
        adapter.validate_python(value)
    except ValidationError as exc:
        detail = ""
        if isinstance(value, dict):  # a mapping of the right kind with a wrong part: say which part
            inside = [(".".join(str(p) for p in e["loc"] if "[" not in str(p)), e["msg"]) for e in exc.errors()]
            # pydantic's union labels dropped; not the scalar branches' "not a number"
            inside = [(where, msg) for where, msg in inside if where not in ("", "float", "int", "bool", "str", "none")]
            if inside:
                detail = f" ({inside[0][0]}: {inside[0][1].removeprefix('Value error, ')})"
        expected = describe_type(annotation)
        raise ScenarioError(f"--set {key}={text}: expected {expected}, got {value!r}{detail}") from None


def describe_type(annotation: Any) -> str:
    """What a field of type ``annotation`` takes, in words: "a number", "true or false", "one of
    'replay', 'drop'", "a number or a distribution {dist: uniform, low, high} | …"."""
    import typing

    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is Annotated:
        return describe_type(args[0])
    if origin is Union or type(annotation).__name__ == "UnionType":
        members = [a for a in args if a is not type(None)]
        models = [a for a in members if isinstance(a, type) and issubclass(a, BaseModel)]
        if models and len(models) == len(members) and all("dist" in m.model_fields for m in models):
            return "a distribution " + " | ".join(_mapping_text(m) for m in models)
        text = " or ".join(describe_type(a) for a in members)
        return text + (" or null" if len(members) < len(args) else "")
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (tuple, list):
        return "a list"
    if origin is dict or annotation is dict:
        return "a mapping"
    names = {float: "a number", int: "an integer", bool: "true or false", str: "a text", type(None): "null"}
    if annotation in names:
        return names[annotation]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return _mapping_text(annotation)
    return str(annotation)


def _mapping_text(model: type[BaseModel]) -> str:
    fields_ = model.model_fields
    dist = fields_.get("dist")
    head = []
    if dist is not None:
        import typing

        head = [f"dist: {', '.join(str(a) for a in typing.get_args(dist.annotation))}"]
    return "{" + ", ".join(head + [k for k in fields_ if k != "dist"]) + "}"


def apply_overrides(raw: dict, overrides: Mapping[str, Any] | None) -> dict:
    """Apply ``{dotted.key: value}`` overrides to a raw scenario mapping (values parsed as YAML)."""
    data = dict(raw)
    for key, text in (overrides or {}).items():
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise ScenarioError(f"--set: malformed key {key!r}")
        parts = key.split(".")
        annotation = _KEY_ANNOTATIONS.get(key, _MISSING)
        if annotation is _MISSING:
            annotation = _check_key(ScenarioConfig, parts, key)
            if len(_KEY_ANNOTATIONS) < _SCALARS_MAX:
                _KEY_ANNOTATIONS[key] = annotation  # a valid key (a refused one raised)
        value = _parse_value(text)
        if annotation is not None:
            _check_value_once(annotation, key, text, value)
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
