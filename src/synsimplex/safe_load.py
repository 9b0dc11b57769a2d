"""One hardened reader for every user text file: JSON, JSON Lines and YAML (docs/design.md
"Errors" / "Hostile input"; issue 21).

Every limit is checked *before* the expensive step it protects, and every failure is one
:class:`LoadError` (or the caller's :class:`~synsimplex.Error` subclass, ``error=``) whose
message is a single line naming the source, the problem and where:

* size: a document (a file, a JSON line, a message) above :data:`MAX_DOCUMENT_BYTES` is refused
  before it is parsed;
* nesting: deeper than :data:`MAX_DEPTH` mappings/lists is refused — for YAML from the parser's
  event stream, before any object is built; for JSON the C decoder's recursion guard and an
  iterative walk (never a ``RecursionError``);
* YAML anchors and aliases are refused outright (no shipped file uses them; a 600-byte "billion
  laughs" document expands to gigabytes once its aliases are walked);
* duplicate mapping keys are refused in JSON and YAML alike (both parsers keep the last silently);
* integers: more than :data:`MAX_INT_DIGITS` digits (beyond int64: no count, index, time stamp
  in ns or size is that large) are refused naming their key path (JSON: before Python converts them) — a 400-digit ``t`` made
  ``float()`` raise ``OverflowError`` downstream; floats beyond ±1.8e308 parse as ±inf, which the
  field checks refuse as not finite;
* text: a file must be UTF-8; a control character (NUL) in YAML is one line naming its position;
* outputs (:func:`check_output_path`): a user-named output that is an input, lies inside an input
  folder, or exists and is not a regular file (``/dev/full``) is refused before anything is written.

This module imports no AV code (``core/`` uses it for graph files).
"""

from __future__ import annotations

import errno
import json
import os
import re
from pathlib import Path
from typing import Any, Iterator

import yaml

from synsimplex.errors import Error

#: deepest nesting of mappings/lists in any user file (the shipped ones use at most 6)
MAX_DEPTH = 32
#: largest document read whole: a config file, one JSON line, one ML message (bytes)
MAX_DOCUMENT_BYTES = 64 * 2**20
#: longest integer literal accepted: int64 has 19 digits (time stamps in ns are 19 digits)
MAX_INT_DIGITS = 19

#: libyaml when the wheel has it (the same YAML 1.1 resolution, ~10x faster)
_CLOADER = getattr(yaml, "CSafeLoader", None)
_BASE_LOADER = _CLOADER or yaml.SafeLoader


class LoadError(Error, ValueError):
    """An unreadable or hostile user file; the message (one line) names the source and the problem."""


class _Refused(Exception):
    """Raised inside a parser hook; becomes the caller's error with the source prefixed."""


def one_line(text: str, limit: int = 300) -> str:
    """``text`` on one line (a parser's multi-line message collapsed), cut at ``limit`` characters."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def _raise(error: type[Exception], source: str, problem: str) -> None:
    raise error(one_line(f"{source}: {problem}" if source else problem)) from None


# --- JSON -------------------------------------------------------------------------------------
def _unique_object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"duplicate key {key!r}")
        out[key] = value
    return out


class _LongInt(str):
    """An integer literal longer than :data:`MAX_INT_DIGITS`, kept as text (never converted)."""


def _bounded_int(text: str) -> int | _LongInt:
    return _LongInt(text) if len(text.lstrip("-")) > MAX_INT_DIGITS else int(text)


def _long_int_problem(path: str, digits: str) -> str:
    return (f"{path or 'value'}: an integer of {len(digits.lstrip('-+'))} digits ({digits[:12]}…); more than "
            f"{MAX_INT_DIGITS} digits is no physical value")


def depth_exceeds(obj: Any, limit: int = MAX_DEPTH) -> bool:
    """True when ``obj`` nests mappings/lists deeper than ``limit`` (iterative: never recurses)."""
    stack = [(obj, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, (dict, list, tuple)):
            if d > limit:
                return True
            stack.extend((v, d + 1) for v in (node.values() if isinstance(node, dict) else node))
    return False


_INT_LIMIT = 10**MAX_INT_DIGITS


def _too_long(value: Any) -> bool:
    return isinstance(value, _LongInt) or (isinstance(value, int) and not isinstance(value, bool)
                                           and abs(value) >= _INT_LIMIT)


def _find_long_int(obj: Any) -> tuple[str, str] | None:
    """(dotted path, digits) of the first over-long integer (key or value) in ``obj``, else None
    (YAML spells integers in ways a literal check misses: 0x…, 1_000, 1:20:30)."""
    stack: list[tuple[Any, str]] = [(obj, "")]
    while stack:
        node, path = stack.pop()
        if isinstance(node, dict):
            for k, v in node.items():
                sub = f"{path}.{k}" if path else str(k)
                if _too_long(k):
                    return path or "key", str(k)
                stack.append((v, sub))
        elif isinstance(node, (list, tuple)):
            stack.extend((v, f"{path}.{i}" if path else str(i)) for i, v in enumerate(node))
        elif _too_long(node):
            return path, str(node)
    return None


def _check_size(text: str | bytes, source: str, error: type[Exception]) -> None:
    if len(text) > MAX_DOCUMENT_BYTES:
        _raise(error, source, f"{len(text)} bytes, more than the {MAX_DOCUMENT_BYTES // 2**20} MiB a document may have")


def _as_text(text: str | bytes, source: str, error: type[Exception]) -> str:
    """The document as text: size checked first, bytes decoded as UTF-8 (else ``error``)."""
    _check_size(text, source, error)
    if isinstance(text, (bytes, bytearray)):
        try:
            return bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            _raise(error, source, f"not UTF-8 text ({exc.reason} at byte {exc.start})")
    return text  # type: ignore[return-value]


def load_json(text: str | bytes, source: str = "", *, error: type[Exception] = LoadError) -> Any:
    """JSON text (or UTF-8 bytes) → Python data under this module's limits; else ``error``."""
    text = _as_text(text, source, error)
    try:
        data = json.loads(text, object_pairs_hook=_unique_object, parse_int=_bounded_int)
    except _Refused as exc:
        _raise(error, source, str(exc))
    except json.JSONDecodeError as exc:
        _raise(error, source, f"malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}")
    except RecursionError:
        _raise(error, source, f"nested more than {MAX_DEPTH} levels deep")
    except ValueError as exc:  # e.g. an integer literal past Python's digit limit
        _raise(error, source, f"malformed JSON ({exc})")
    if depth_exceeds(data):
        _raise(error, source, f"nested more than {MAX_DEPTH} levels deep")
    found = _find_long_int(data)
    if found is not None:
        _raise(error, source, _long_int_problem(*found))
    return data


# --- YAML -------------------------------------------------------------------------------------
class _UniqueKeyLoader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """Safe loader that refuses duplicate mapping keys (PyYAML keeps the last silently)."""


def _construct_unique_mapping(loader: Any, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    out: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        at = f"line {key_node.start_mark.line + 1}, column {key_node.start_mark.column + 1}"
        try:
            duplicate = key in out
        except TypeError:
            raise _Refused(f"unhashable mapping key {key!r} at {at}") from None
        if duplicate:
            raise _Refused(f"duplicate key {key!r} at {at}")
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)

_COLLECTION_START = (yaml.MappingStartEvent, yaml.SequenceStartEvent)
_COLLECTION_END = (yaml.MappingEndEvent, yaml.SequenceEndEvent)
_PLAIN_INT = re.compile(r"[-+]?[0-9_]+")
#: a plain integer this long is refused from the event stream; shorter over-long ones after the
#: build, with their key path
_PLAIN_INT_MAX_CHARS = 4 * MAX_INT_DIGITS


def _where(mark: Any) -> str:
    return f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


def _check_events(text: str) -> None:
    """One pass over the parser's events (linear in the text, nothing built): refuse anchors,
    aliases, nesting past :data:`MAX_DEPTH` and over-long integer literals."""
    depth = 0
    for event in yaml.parse(text, Loader=_BASE_LOADER):
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise _Refused(f"YAML anchors and aliases are not accepted{_where(event.start_mark)} "
                           "(write the value out; an alias can expand a small file into gigabytes)")
        if isinstance(event, _COLLECTION_START):
            depth += 1
            if depth > MAX_DEPTH:
                raise _Refused(f"nested more than {MAX_DEPTH} levels deep{_where(event.start_mark)}")
        elif isinstance(event, _COLLECTION_END):
            depth -= 1
        elif (isinstance(event, yaml.ScalarEvent) and not event.style and event.tag is None
              and len(event.value) > _PLAIN_INT_MAX_CHARS and _PLAIN_INT.fullmatch(event.value)):
            # far past any bound: refuse before the resolver converts it (quadratic in the digits)
            raise _Refused(f"an integer of {len(event.value)} digits{_where(event.start_mark)}; more than "
                           f"{MAX_INT_DIGITS} digits is no physical value")


def _yaml_problem(exc: yaml.YAMLError) -> str:
    if isinstance(exc, yaml.reader.ReaderError):
        return f"not valid YAML text (character #x{exc.character:04x} at position {exc.position}: {exc.reason})" \
            if isinstance(exc.character, int) else f"not valid YAML text ({exc.reason} at position {exc.position})"
    if "maximum nesting depth" in str(exc):  # libyaml's scanner, which runs ahead of the events
        return f"nested more than {MAX_DEPTH} levels deep{_where(getattr(exc, 'problem_mark', None))}"
    if isinstance(exc, yaml.MarkedYAMLError):
        return f"malformed YAML{_where(exc.problem_mark)}: {exc.problem or exc.context or exc}"
    return f"malformed YAML: {exc}"


def load_yaml(text: str | bytes, source: str = "", *, error: type[Exception] = LoadError) -> Any:
    """YAML text → Python data under this module's limits (safe tags only); else ``error``."""
    text = _as_text(text, source, error)
    try:
        _check_events(text)
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except _Refused as exc:
        _raise(error, source, str(exc))
    except yaml.YAMLError as exc:
        _raise(error, source, _yaml_problem(exc))
    except (RecursionError, ValueError, OverflowError) as exc:  # a date or number the resolver cannot build
        _raise(error, source, f"malformed YAML ({type(exc).__name__}: {exc})")
    found = _find_long_int(data)
    if found is not None:
        _raise(error, source, _long_int_problem(*found))
    return data


# --- files ------------------------------------------------------------------------------------
def read_text(path: str | os.PathLike[str], what: str = "file", *, error: type[Exception] = LoadError) -> str:
    """A user file's UTF-8 text (size checked before it is read); ``error`` naming the file and why not."""
    p = Path(path)
    try:
        if p.is_dir():
            _raise(error, f"{what} {str(p)!r}", "is a folder, not a file")
        size = p.stat().st_size
        if size > MAX_DOCUMENT_BYTES:
            _raise(error, f"{what} {str(p)!r}", f"{size} bytes, more than the {MAX_DOCUMENT_BYTES // 2**20} MiB a "
                   "document may have")
        return p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        _raise(error, "", f"{what} not found: {str(p)!r}")
    except UnicodeDecodeError as exc:
        _raise(error, f"{what} {str(p)!r}", f"not UTF-8 text ({exc.reason} at byte {exc.start})")
    except OSError as exc:
        _raise(error, f"{what} {str(p)!r}", f"cannot be read: {exc.strerror or exc}")
    return ""  # unreachable


def load_file(path: str | os.PathLike[str], what: str = "file", *, error: type[Exception] = LoadError) -> Any:
    """A ``.json`` file as JSON, anything else as YAML (YAML 1.1 reads JSON too), name in every error."""
    p = Path(path)
    text = read_text(p, what, error=error)
    loader = load_json if p.suffix.lower() == ".json" else load_yaml
    return loader(text, f"{what} {str(p)!r}", error=error)


def iter_json_lines(path: str | os.PathLike[str], what: str = "file", *,
                    error: type[Exception] = LoadError) -> Iterator[tuple[int, str]]:
    """(line number, text) of every non-blank line of a JSON Lines file, each line checked for
    size and UTF-8 before it is handed on (parse each with :func:`load_json`)."""
    p = Path(path)
    name = p.name
    try:
        with p.open("rb") as fh:
            for no, raw in enumerate(iter(lambda: fh.readline(MAX_DOCUMENT_BYTES + 1), b""), start=1):
                if len(raw) > MAX_DOCUMENT_BYTES:  # read no further than the limit: a 1 GB line is refused
                    _raise(error, f"{name} line {no}", f"{len(raw)} bytes, more than the "
                           f"{MAX_DOCUMENT_BYTES // 2**20} MiB a line may have")
                try:
                    line = raw.decode("utf-8")
                except UnicodeDecodeError as exc:
                    _raise(error, f"{name} line {no}", f"not UTF-8 text ({exc.reason} at byte {exc.start})")
                if line.strip():
                    yield no, line
    except FileNotFoundError:
        _raise(error, "", f"{what} not found: {str(p)!r}")
    except IsADirectoryError:
        _raise(error, f"{what} {str(p)!r}", "is a folder, not a file")
    except OSError as exc:
        _raise(error, f"{what} {str(p)!r}", f"cannot be read: {exc.strerror or exc}")


# --- output paths -----------------------------------------------------------------------------
class OutputPathError(Error, OSError):
    """An output path that would replace an input or something that is not a regular file (a
    device node, a folder, a FIFO); an ``OSError``, so every command's "cannot write" path names it."""


def _inside(child: Path, folder: Path) -> bool:
    try:
        child.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def check_output_path(path: str | os.PathLike[str], inputs: Any = (), option: str = "output") -> Path:
    """``path`` as a :class:`~pathlib.Path` when it is safe to write (replace) a file there: it
    does not exist or is a regular file (never a device such as ``/dev/full``, a FIFO or a
    folder: a writer's temp-file-and-rename would replace the node itself), and it is none of
    ``inputs`` nor inside an input folder (``replay drive.mcap --foxglove drive.mcap`` would
    overwrite the recorded drive). Else :class:`OutputPathError` naming the option."""
    p = Path(path)
    if (p.exists() or p.is_symlink()) and not p.is_file():
        raise OutputPathError(errno.EEXIST, f"{option} exists and is not a regular file (refusing to replace it)", str(p))
    for src in inputs:
        if src is None:
            continue
        s = Path(src)
        same = p.exists() and s.exists() and os.path.samefile(p, s)
        if same or p.resolve() == s.resolve():
            raise OutputPathError(errno.EEXIST, f"{option} is the input {str(s)!r}: refusing to overwrite it", str(p))
        if s.is_dir() and _inside(p, s):
            raise OutputPathError(errno.EEXIST, f"{option} lies inside the input folder {str(s)!r}", str(p))
    return p


__all__ = [
    "MAX_DEPTH", "MAX_DOCUMENT_BYTES", "MAX_INT_DIGITS", "LoadError", "OutputPathError", "check_output_path",
    "depth_exceeds", "iter_json_lines",
    "load_file", "load_json", "load_yaml", "one_line", "read_text",
]
